"""The simulated machine's CAN devices as its profile has them, behind one small interface.

``MachineSide`` is what the simulated machine's loop needs of its devices: hear a frame, say the
spools its valve drivers drive now, and give the frames the devices send this cycle (sensor
readings, the drivers' state, and on a CANopen machine heartbeats and PDOs on SYNC). A DBC
profile is played by ``DbcMachine`` (a valve driver per command frame, sensor and status frames
every cycle or at the DBC's cycle times), a CANopen profile by python-canopen's local nodes
(``slave.sim.canopen_machine``). ``DeviceFaults`` are the failures a fault campaign
injects; each machine side plays them as its devices would fail.
"""

from __future__ import annotations

import functools
import logging
from typing import Protocol

from slave.devices import DbcDevices
from slave.readings import Frame, MachineDevices
from slave.sim.valve_driver import DriverConfig, DriverStates, ValveDriver

log = logging.getLogger("teleforce.sim")


class DeviceFaults:
    """Injected device failures, toggled from outside the loop (signal handlers)."""

    def __init__(self) -> None:
        self.sensors_silent = False
        self.drivers_unpowered = False
        self.leave_operational = False  # one shot: a valve driver drops out of OPERATIONAL (CANopen)
        self.emergency = False  # one shot: a valve driver sends an emergency message (CANopen)

    def toggle_sensors(self) -> None:
        self.sensors_silent = not self.sensors_silent
        log.warning("sensor modules %s", "silent" if self.sensors_silent else "sending again")

    def toggle_drivers(self) -> None:
        self.drivers_unpowered = not self.drivers_unpowered
        log.warning("valve drivers %s", "without power" if self.drivers_unpowered else "powered again")

    def request_leave_operational(self) -> None:
        self.leave_operational = True

    def request_emergency(self) -> None:
        self.emergency = True


class MachineSide(Protocol):
    def apply(self, faults: DeviceFaults) -> None:
        """The injected failures, once per cycle before anything else."""

    def on_frame(self, now_s: float, frame_id: int, data: bytes) -> None: ...

    def spools(self, now_s: float) -> list[float]: ...

    def frames(self, now_s: float, stroke_m, p_c_pa, p_r_pa, spools_actual) -> list[Frame]: ...

    @property
    def active(self) -> bool: ...

    @property
    def state(self) -> str: ...

    @property
    def rejected(self) -> int: ...


def machine_side(devices: MachineDevices) -> MachineSide:
    """The simulated devices of the profile whose slave-side devices are ``devices``."""
    if devices.profile.canopen is not None:
        from slave.sim.canopen_machine import SimulatedCanopen

        return SimulatedCanopen(devices.profile)
    return DbcMachine(devices)


class DbcMachine(DriverStates):
    """A DBC profile's devices: one valve driver per command frame, each driving the spools that
    frame carries with its own timeout; sensor modules and the drivers' status frames."""

    def __init__(self, devices: DbcDevices) -> None:
        self.devices = devices
        self.profile = devices.profile
        cfg = DriverConfig(timeout_s=devices.profile.dbc.driver_timeout_s)
        self.n = len(devices.spool_full)
        self._drivers = {}  # frame id → (driver, its axes)
        self._unpowered = self._silent = False
        for frame_id in devices.commands:
            axes = devices.command_axes(frame_id)
            decode = functools.partial(devices.decode_command, frame_id)
            self._drivers[frame_id] = (ValveDriver(decode, len(axes), cfg), axes)

    def apply(self, faults: DeviceFaults) -> None:
        self._unpowered, self._silent = faults.drivers_unpowered, faults.sensors_silent
        if faults.leave_operational or faults.emergency:
            faults.leave_operational = faults.emergency = False
            log.warning("a DBC machine's devices have no NMT state nor emergency messages: nothing injected")

    def on_frame(self, now_s: float, frame_id: int, data: bytes) -> None:
        entry = self._drivers.get(frame_id)
        if entry is not None and not self._unpowered:
            entry[0].on_frame(now_s, data)

    def spools(self, now_s: float) -> list[float]:
        spools = [0.0] * self.n
        for driver, axes in self._drivers.values():
            for axis, u in zip(axes, driver.tick(now_s)):
                spools[axis] = 0.0 if self._unpowered else u
        return spools

    def frames(self, now_s: float, stroke_m, p_c_pa, p_r_pa, spools_actual) -> list[Frame]:
        out = [] if self._silent else self.devices.sensor_frames(stroke_m, p_c_pa, p_r_pa, now_s)
        if not self._unpowered:
            out += self.devices.status_frames(self.states, spools_actual, self.rejected, now_s)
        return out

    @property
    def states(self) -> list[str]:
        """Each axis's driver state."""
        out = ["neutral_timeout"] * self.n
        for driver, axes in self._drivers.values():
            for axis in axes:
                out[axis] = driver.state
        return out

    @property
    def rejected(self) -> int:
        return sum(d.rejected for d, _ in self._drivers.values())
