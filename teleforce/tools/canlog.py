"""``teleforce canlog``: an independent listener that logs the machine's valve traffic on the CAN bus.

Every VALVE_CMD (the slave's spool commands) and VALVE_STATUS (the valve drivers' report) frame,
decoded with the DBC through cantools alone (not the slave's codec), one JSON line each with the
frame's receive stamp (wall clock, s): ``{"t": ..., "frame": "VALVE_CMD", "spools": [...]}`` or
``{"t": ..., "frame": "VALVE_STATUS", "driver_state": 0}`` (0 = active). The fault campaign
measures the time to neutral from it.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import cantools

from common.axes import AXES
from slave.can_bus import CanConfig, CanPort
from slave.can_codec import DBC_PATH


def run_canlog(can_cfg: CanConfig, out: Path, stop: threading.Event) -> int:
    db = cantools.database.load_file(str(DBC_PATH))
    valve_cmd, status = db.get_message_by_name("VALVE_CMD"), db.get_message_by_name("VALVE_STATUS")
    count = 0
    with CanPort(can_cfg) as port, out.open("w") as fh:
        while not stop.is_set():
            frame = port.recv(0.2)
            if frame is None:
                continue
            frame_id, data, stamp_s = frame
            try:
                if frame_id == valve_cmd.frame_id:
                    v = valve_cmd.decode(data, decode_choices=False)
                    row = {"t": stamp_s, "frame": "VALVE_CMD", "spools": [v[f"{a}_spool"] for a in AXES]}
                elif frame_id == status.frame_id:
                    v = status.decode(data, decode_choices=False)
                    row = {"t": stamp_s, "frame": "VALVE_STATUS", "driver_state": v["driver_state"]}
                else:
                    continue
            except Exception as exc:  # a corrupt frame is logged, not fatal
                row = {"t": stamp_s, "frame": "undecodable", "id": frame_id, "error": type(exc).__name__}
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            count += 1
    return count
