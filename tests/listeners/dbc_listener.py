"""A CAN listener written against a shipped DBC file alone: python-can's udp_multicast framing and
cantools, no teleforce import. It joins python-can's multicast group on the loopback interface
(as teleforce's simulated buses do, so nothing leaves the host), decodes every frame the DBC
knows for ``seconds`` and prints, as one JSON object, each message's count and last values.

    python dbc_listener.py FILE.dbc PORT SECONDS
"""

import json
import socket
import struct
import sys
import time

import cantools
from can.interfaces.udp_multicast.utils import unpack_message

GROUP = "239.74.163.2"  # python-can's default IPv4 group


def main() -> None:
    dbc, port, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    db = cantools.database.load_file(dbc)
    by_id = {m.frame_id: m for m in db.messages}
    lo = socket.inet_aton("127.0.0.1")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind(("", port))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(GROUP) + lo)
    sock.settimeout(0.2)
    seen: dict[str, dict] = {}
    unknown = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data = sock.recv(4096)
        except socket.timeout:
            continue
        msg = unpack_message(data)
        m = by_id.get(msg.arbitration_id)
        if m is None or msg.is_extended_id != m.is_extended_frame:
            unknown += 1
            continue
        values = m.decode(bytes(msg.data), decode_choices=True)
        entry = seen.setdefault(m.name, {"count": 0})
        entry["count"] += 1
        entry["last"] = {k: (str(v) if not isinstance(v, (int, float)) else v) for k, v in values.items()}
    print(json.dumps({"messages": seen, "unknown": unknown}))


if __name__ == "__main__":
    main()
