"""The bring-up's link to the machine: the profile's devices on the bus, one cycle at a time.

Not the slave: no operator, no servo. The technician's tool sends the valve drivers neutral
commands every cycle, or the small opening a jog step asks for, and keeps the newest reading of
every quantity with the time it came. Whatever ends it, the valves get neutral commands on the
way out, and the drivers' own timeouts stand behind that.
"""

from __future__ import annotations

import time

from common.axes import AXES
from common.rate import Rate
from slave.can_bus import CanConfig, CanPort
from slave.core import SlaveConfig
from slave.readings import MachineDevices

NEUTRAL = (0.0,) * len(AXES)


class MachineLink:
    def __init__(self, devices: MachineDevices, can_cfg: CanConfig, rate_hz: float = SlaveConfig().rate_hz) -> None:
        self.devices = devices
        self.port = CanPort(can_cfg)
        self.rate = Rate(1.0 / rate_hz)
        self.latest: dict[tuple[str, int], tuple[float | str, float]] = {}  # (kind, axis) → (value, when)
        self.frames_seen: dict[int, int] = {}
        self.faults: list = []  # the devices' faults at the last cycle (a lost node, one not OPERATIONAL)
        self.decode_errors = 0
        self.t_s = 0.0

    def cycle(self, spools=NEUTRAL, send: bool = True) -> None:
        """One period: the frames that came in, the devices polled, the commands out (``send``
        False: none, to see the drivers' own timeout act)."""
        self.t_s = self.rate.wait()
        for frame_id, data, _ in self.port.drain():
            self.frames_seen[frame_id] = self.frames_seen.get(frame_id, 0) + 1
            try:
                readings = self.devices.decode(frame_id, data, self.t_s)
            except Exception:
                self.decode_errors += 1
                continue
            for kind, axis, value in readings:
                self.latest[(kind, axis)] = (value, self.t_s)
        self.faults = self.devices.poll(self.t_s, running=False)  # CANopen: nodes brought to OPERATIONAL
        frames = self.devices.command_frames(spools if send else NEUTRAL, self.t_s)
        for frame in frames if send else [f for f in frames if f.frame_id in (0, 0x80)]:  # NMT and SYNC go on
            self.port.send(*frame)

    def run(self, seconds: float, spools=NEUTRAL, send: bool = True, until=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.cycle(spools, send)
            if until is not None and until():
                return

    def value(self, kind: str, axis: int, fresh_s: float = 0.1):
        """The newest reading of a quantity if it came within ``fresh_s``, else None."""
        entry = self.latest.get((kind, axis))
        return entry[0] if entry is not None and self.t_s - entry[1] <= fresh_s else None

    def mean(self, kind: str, axis: int, seconds: float = 0.2) -> float | None:
        """The mean of a quantity over ``seconds`` of neutral cycles."""
        values = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.cycle()
            v = self.value(kind, axis)
            if isinstance(v, float):
                values.append(v)
        return sum(values) / len(values) if values else None

    def close(self) -> None:
        try:
            for _ in range(3):
                self.cycle()
        finally:
            self.port.close()
