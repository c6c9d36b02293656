"""``teleforce canlog``: an independent listener that logs the machine's valve traffic on the CAN bus.

Every valve command (the slave's spool commands) and valve-driver report on the bus, decoded as
the machine profile describes them but not by the slave's own decoders: with cantools from the
profile's DBC, or with python-canopen from its EDS files (the setpoint RPDOs, the status TPDOs).
One JSON line per frame with its receive stamp (wall clock, s) and the axes it carries:
``{"t": ..., "frame": "cmd", "spools": {"0": 0.5}}`` or ``{"t": ..., "frame": "status",
"states": {"0": "active"}}``. The fault campaign measures the time to neutral from it.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

from slave.can_bus import CanConfig, CanPort
from slave.profile import MachineProfile, object_ref


class _DbcDecoder:
    def __init__(self, profile: MachineProfile) -> None:
        import cantools

        self.db = cantools.database.load_file(str(profile.file(profile.dbc.file)))
        self.cmd: dict[int, list] = {}  # frame id → [(axis, signal, full, direction signal, io)]
        self.status: dict[int, list] = {}  # frame id → [(axis, signal)]
        self.active = profile.dbc.status_active
        for axis, io in enumerate(profile.axes):
            msg, sig = io.command.split(".")
            direction = io.command_direction.split(".")[1] if io.command_direction else ""
            self.cmd.setdefault(self.db.get_message_by_name(msg).frame_id, []).append((axis, sig, direction, io))
            msg, sig = io.status.split(".")
            self.status.setdefault(self.db.get_message_by_name(msg).frame_id, []).append((axis, sig))

    def decode(self, frame_id: int, data: bytes) -> dict | None:
        if frame_id in self.cmd:
            v = self.db.decode_message(frame_id, data, decode_choices=False)
            spools = {}
            for axis, sig, direction, io in self.cmd[frame_id]:
                u = v[sig] / io.command_full
                if direction:
                    code = int(v[direction])
                    u *= 1.0 if code == io.direction_extend else -1.0 if code == io.direction_retract else 0.0
                spools[str(axis)] = u
            return {"frame": "cmd", "spools": spools}
        if frame_id in self.status:
            v = self.db.decode_message(frame_id, data, decode_choices=False)
            return {"frame": "status", "states": {str(axis): "active" if int(v[sig]) == self.active else f"state_{int(v[sig])}"
                                                  for axis, sig in self.status[frame_id]}}
        return None


class _CanopenDecoder:
    def __init__(self, profile: MachineProfile) -> None:
        import canopen

        self.net = canopen.Network()
        self.row: dict | None = None
        self.active = profile.canopen.status_active
        for n in profile.canopen.nodes:
            node = self.net.add_node(n.id, str(profile.file(n.eds)))
            node.tpdo.read(from_od=True)
            node.rpdo.read(from_od=True)
        for axis, io in enumerate(profile.axes):
            self._watch(axis, io.command, "rpdo", lambda x, io=io: ("spools", x / io.command_full))
            self._watch(axis, io.status, "tpdo",
                        lambda x: ("states", "active" if int(x) == self.active else f"state_{int(x)}"))

    def _watch(self, axis: int, ref: str, direction: str, value) -> None:
        node_id, index, sub = object_ref(ref)
        frame = "cmd" if direction == "rpdo" else "status"
        for pdo_map in getattr(self.net[node_id], direction).map.values():
            for var in pdo_map.map if pdo_map.enabled else ():
                if (var.index, var.subindex) == (index, sub):
                    def on_pdo(_map, var=var):
                        key, v = value(var.raw)
                        self.row = {"frame": frame, key: {str(axis): v}}
                    pdo_map.add_callback(on_pdo)

    def decode(self, frame_id: int, data: bytes) -> dict | None:
        self.row = None
        self.net.notify(frame_id, bytearray(data), 0.0)
        return self.row


def run_canlog(can_cfg: CanConfig, out: Path, stop: threading.Event, profile: MachineProfile) -> int:
    decoder = _CanopenDecoder(profile) if profile.canopen is not None else _DbcDecoder(profile)
    count = 0
    with CanPort(can_cfg) as port, out.open("w") as fh:
        while not stop.is_set():
            frame = port.recv(0.2)
            if frame is None:
                continue
            frame_id, data, stamp_s = frame
            try:
                row = decoder.decode(frame_id, data)
            except Exception as exc:  # a corrupt frame is logged, not fatal
                row = {"frame": "undecodable", "id": frame_id, "error": type(exc).__name__}
            if row is None:
                continue
            fh.write(json.dumps({"t": stamp_s, **row}) + "\n")
            fh.flush()
            count += 1
    return count
