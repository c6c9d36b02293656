"""Bad input on the command key, for the fault campaign (``python -m teleforce.lab.rogue MODE ...``).

``garbage ENDPOINT SECONDS``: malformed payloads at about 1 kHz, each asking to close the glove: bytes that are not msgpack, maps
with missing keys, a NaN stick, an out-of-range stick, a wrong version, an oversized payload.
``replay ENDPOINT CAPTURE_S PAUSE_S REPLAY_S``: record the master's own commands for CAPTURE_S,
wait PAUSE_S, then put the recorded ones back (old sequence numbers, each twice: stale and
duplicated) for REPLAY_S. Prints what it sent as one JSON line.
"""

from __future__ import annotations

import json
import sys
import time

import msgpack

from common.keys import Keys
from common.messages import VERSION
from common.transport import ZenohConfig, open_session


def _garbage(seq: int) -> bytes:
    good = {"v": VERSION, "seq": seq, "master": "master", "stamp_ns": time.monotonic_ns(), "state_seq": -1, "guard": False,
            "y_m": [-0.9, 0.0, 0.0, 0.0], "enable": True, "estop": False, "rtt_ms": 0.5, "release": False}
    variants = [
        b"\xc1\xff\x00not msgpack",
        msgpack.packb({"v": VERSION, "seq": seq}),
        msgpack.packb({**good, "y_m": [float("nan"), 0.0, 0.0, 0.0]}),
        msgpack.packb({**good, "y_m": [-7.0, 0.0, 0.0, 0.0]}),
        msgpack.packb({**good, "v": VERSION + 1}),
        msgpack.packb({**good, "enable": 1}),
        b"\x00" * 5000,
    ]
    return variants[seq % len(variants)]


def garbage(endpoint: str, seconds: float) -> dict:
    with open_session(ZenohConfig(connect=(endpoint,), listen=())) as session:
        pub = session.publisher(Keys().cmd)
        time.sleep(0.5)
        sent, t_end = 0, time.monotonic() + seconds
        while time.monotonic() < t_end:
            pub.put(_garbage(10**9 + sent))
            sent += 1
            time.sleep(0.001)
    return {"sent": sent}


def replay(endpoint: str, capture_s: float, pause_s: float, replay_s: float) -> dict:
    captured: list[bytes] = []
    with open_session(ZenohConfig(connect=(endpoint,), listen=())) as session:
        session.subscribe(Keys().cmd, lambda key, payload: captured.append(payload))
        time.sleep(capture_s)
        recorded = list(captured)
        time.sleep(pause_s)
        pub = session.publisher(Keys().cmd)
        sent, t_end = 0, time.monotonic() + replay_s
        while recorded and time.monotonic() < t_end:
            payload = recorded[sent % len(recorded)]
            pub.put(payload)
            pub.put(payload)
            sent += 2
            time.sleep(0.001)
    return {"captured": len(recorded), "sent": sent}


def main(argv: list[str]) -> int:
    if argv[:1] == ["garbage"] and len(argv) == 3:
        result = garbage(argv[1], float(argv[2]))
    elif argv[:1] == ["replay"] and len(argv) == 5:
        result = replay(argv[1], *map(float, argv[2:5]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
