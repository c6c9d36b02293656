"""A CAN listener written against a shipped DBC or EDS files alone: python-can's udp_multicast
framing (a datagram is python-can's message map, or an array of them: the frames a node sent
together) with cantools or python-canopen, no teleforce import. It joins python-can's multicast
group on the loopback interface (as teleforce's simulated buses do, so nothing leaves the host),
decodes every frame for ``seconds`` and prints one JSON object.

    python listener.py dbc FILE.dbc PORT SECONDS
        {"messages": {name: {"count", "last": {signal: value}}}, "unknown": n}
    python listener.py eds PORT SECONDS NODE=FILE.eds [NODE=FILE.eds ...]
        {"nodes": {node: {"state", "pdos", "last": {object: value}}}, "unknown": n}
"""

import json
import socket
import sys
import time

import can
import msgpack

GROUP = "239.74.163.2"  # python-can's default IPv4 group


def frames(port: int, seconds: float):
    """(arbitration id, data, extended) of every frame on the loopback bus for ``seconds``."""
    lo = socket.inet_aton("127.0.0.1")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind(("", port))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(GROUP) + lo)
    sock.settimeout(0.2)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data = sock.recv(4096)
        except socket.timeout:
            continue
        body = msgpack.unpackb(data, raw=False)
        for fields in body if isinstance(body, list) else [body]:
            msg = can.Message(check=True, **fields)
            yield msg.arbitration_id, bytes(msg.data), msg.is_extended_id


def with_dbc(path: str, port: int, seconds: float) -> dict:
    import cantools

    db = cantools.database.load_file(path)
    by_id = {m.frame_id: m for m in db.messages}
    seen, unknown = {}, 0
    for frame_id, data, extended in frames(port, seconds):
        m = by_id.get(frame_id)
        if m is None or extended != m.is_extended_frame:
            unknown += 1
            continue
        entry = seen.setdefault(m.name, {"count": 0})
        entry["count"] += 1
        entry["last"] = {k: (v if isinstance(v, (int, float)) else str(v))
                         for k, v in m.decode(data, decode_choices=True).items()}
    return {"messages": seen, "unknown": unknown}


def with_eds(port: int, seconds: float, nodes: list[str]) -> dict:
    import canopen

    network = canopen.Network()
    seen = {}
    for spec in nodes:
        node_id, eds = spec.split("=", 1)
        node = network.add_node(int(node_id), eds)
        node.tpdo.read(from_od=True)
        node.rpdo.read(from_od=True)
        entry = seen[node.id] = {"pdos": 0, "last": {}}

        def on_pdo(pdo_map, entry=entry):
            entry["pdos"] += 1
            entry["last"].update({f"0x{v.index:04X}:{v.subindex}": v.raw for v in pdo_map.map})

        for pdo_map in [*node.tpdo.map.values(), *node.rpdo.map.values()]:
            if pdo_map.enabled:
                pdo_map.add_callback(on_pdo)
    known = {0, 0x80} | {base + n for n in network.nodes for base in (0x80, 0x180, 0x200, 0x700)}
    unknown = 0
    for frame_id, data, _ in frames(port, seconds):
        unknown += frame_id not in known
        network.notify(frame_id, bytearray(data), time.time())
    for node_id, node in network.nodes.items():
        seen[node_id]["state"] = node.nmt.state
    return {"nodes": seen, "unknown": unknown}


def main() -> None:
    kind = sys.argv[1]
    if kind == "dbc":
        out = with_dbc(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
    else:
        out = with_eds(int(sys.argv[2]), float(sys.argv[3]), sys.argv[4:])
    print(json.dumps(out))


if __name__ == "__main__":
    main()
