"""A program the namespace tests start on a lab host: a plain zenoh-python client that puts
commands (a rogue, or a station with another role's certificate), written from
docs/protocol.md only, like any third-party client."""

import json
import sys
import time


def putter(endpoint: str, pki: str, role: str, master_id: str, seconds: float) -> None:
    """Connect (role "" = no certificate), then put enabled commands: centred, then glove 0.8."""
    import msgpack
    import zenoh

    zenoh.init_log_from_env_or("warn")
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    tls = {"root_ca_certificate": f"{pki}/ca.pem"}
    if role:
        tls.update(connect_certificate=f"{pki}/{role}.pem", connect_private_key=f"{pki}/{role}-key.pem",
                   enable_mtls=True)
    conf.insert_json5("transport/link/tls", json.dumps(tls))
    with zenoh.open(conf) as session:
        session.liveliness().declare_token(f"teleforce/ex5/alive/master/{master_id}")
        pub = session.declare_publisher("teleforce/ex5/cmd")
        time.sleep(1.0)
        peers = len(list(session.info.peers_zid()))
        seq, t_end = 10**9, time.monotonic() + seconds
        while time.monotonic() < t_end:
            seq += 1
            y = 0.0 if seq % 400 < 100 else 0.8  # centred (to be granted), then drive the glove
            pub.put(msgpack.packb({"v": 6, "state_seq": -1, "guard": False, "seq": seq, "master": master_id, "stamp_ns": time.monotonic_ns(),
                                   "y_m": [y, 0.0, 0.0, 0.0], "enable": True, "estop": False, "rtt_ms": 0.5,
                                   "release": False}))
            time.sleep(0.002)
        print(json.dumps({"peers": peers, "sent": seq - 10**9}), flush=True)


if __name__ == "__main__":
    putter(sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], float(sys.argv[6]))
