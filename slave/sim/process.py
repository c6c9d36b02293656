"""``teleforce sim``: the simulated machine as its own process, playing the machine's CAN devices.

It is the valve drivers (command frames in, with their own timeout, alive and CRC checks where
the frame has them; status frames out) and the sensor modules (stroke and pressure frames out
every cycle), with the physics stepped in real time between; which frames, with which signals,
the machine profile says (``slave.profile``; teleforce's own by default: VALVE_CMD, VALVE_STATUS,
STROKE, PRESSURE_CAP, PRESSURE_ROD). The object between the forks is chosen
by flag, or placed on request over Zenoh (``teleforce/<machine>/sim/object``) when the glove is
open enough to take it.

Two device failures can be injected into the running process (``DeviceFaults``; ``teleforce
sim`` toggles them on SIGUSR1 and SIGUSR2): the sensor modules fall silent (no STROKE or
PRESSURE frames), or the valve drivers lose power (spools spring to neutral, frames ignored,
no VALVE_STATUS). A fault campaign uses them; the slave must notice either on the bus alone.
"""

from __future__ import annotations

import functools
import logging
import threading
import time

from common.keys import Keys
from common.messages import DecodeError, SimObject
from common.rate import Rate
from common.transport import ZenohConfig, open_session
from slave.can_bus import CanConfig, CanPort
from slave.devices import ProfileDevices, devices_for
from slave.sim.machine import ObjectDoesNotFit, SimulatedMachine
from slave.sim.plant import MachineConfig
from slave.sim.valve_driver import DriverConfig, ValveDriver

log = logging.getLogger("teleforce.sim")
STATUS_EVERY = 1  # cycles between status frames: every cycle, so a stop shows at once


class DeviceFaults:
    """Injected device failures, toggled from outside the loop (signal handlers)."""

    def __init__(self) -> None:
        self.sensors_silent = False
        self.drivers_unpowered = False

    def toggle_sensors(self) -> None:
        self.sensors_silent = not self.sensors_silent
        log.warning("sensor modules %s", "silent" if self.sensors_silent else "sending again")

    def toggle_drivers(self) -> None:
        self.drivers_unpowered = not self.drivers_unpowered
        log.warning("valve drivers %s", "without power" if self.drivers_unpowered else "powered again")


def run_sim(can_cfg: CanConfig, zenoh_cfg: ZenohConfig | None, keys: Keys, stop: threading.Event,
            rate_hz: float = 200.0, initial_object: str = "", seed: int = 0,
            faults: DeviceFaults | None = None, plant: MachineConfig | None = None,
            devices: ProfileDevices | None = None) -> dict:
    devices = devices or devices_for(None)
    machine = SimulatedMachine(plant, seed=seed)
    drivers = ValveDrivers(devices)
    faults = faults or DeviceFaults()
    objects = machine.cfg.objects()
    if initial_object:
        machine.place_object(objects[initial_object])
    session = open_session(zenoh_cfg) if zenoh_cfg is not None else None
    try:
        requests = session.inbox(keys.sim_object) if session else None
        with CanPort(can_cfg) as port:
            rate = Rate(1.0 / rate_hz)
            last = time.monotonic()
            log.info("simulated machine on CAN %s %s:%d, machine profile %s", can_cfg.interface, can_cfg.channel,
                     can_cfg.port, devices.profile.name)
            while not stop.is_set():
                now = rate.wait()
                unpowered = faults.drivers_unpowered
                for frame_id, data, _ in port.drain():
                    if not unpowered:
                        drivers.on_frame(now, frame_id, data)
                was = drivers.active
                spools = drivers.tick(now)
                machine.command([0.0] * len(spools) if unpowered else spools)
                if was and not drivers.active:  # (the soak reads when, on the shared monotonic clock)
                    log.info("valve drivers neutral (%s) at monotonic %.4f s", drivers.state, now)
                machine.advance(min(max(now - last, machine.cfg.step_s), 0.05))
                last = now
                if not faults.sensors_silent:
                    for frame in devices.sensor_frames(*machine.sense(), now_s=now):
                        port.send(*frame)
                if rate.cycles % STATUS_EVERY == 0 and not unpowered:
                    for frame in devices.status_frames(drivers.states, tuple(machine.spool_positions),
                                                       drivers.rejected, now):
                        port.send(*frame)
                for payload, _ in requests.take_all() if requests else ():
                    _place(machine, objects, payload)
            return {"loop": rate.summary(time.monotonic()), "bus_load": port.bus_load(),
                    "rejected_valve_frames": drivers.rejected}
    finally:
        if session is not None:
            session.close()


class ValveDrivers:
    """The machine's valve drivers as the profile has them: one per command frame, each driving the
    spools that frame carries, each with its own timeout."""

    def __init__(self, devices: ProfileDevices) -> None:
        cfg = DriverConfig(timeout_s=devices.profile.dbc.driver_timeout_s)
        self.n = len(devices.spool_full)
        self._drivers = {}  # frame id → (driver, its axes)
        for frame_id in devices.commands:
            axes = devices.command_axes(frame_id)
            decode = functools.partial(devices.decode_command, frame_id)
            self._drivers[frame_id] = (ValveDriver(decode, len(axes), cfg), axes)

    def on_frame(self, now_s: float, frame_id: int, data: bytes) -> None:
        entry = self._drivers.get(frame_id)
        if entry is not None:
            entry[0].on_frame(now_s, data)

    def tick(self, now_s: float) -> list[float]:
        spools = [0.0] * self.n
        for driver, axes in self._drivers.values():
            for axis, u in zip(axes, driver.tick(now_s)):
                spools[axis] = u
        return spools

    @property
    def states(self) -> list[str]:
        """Each axis's driver state."""
        out = ["neutral_timeout"] * self.n
        for driver, axes in self._drivers.values():
            for axis in axes:
                out[axis] = driver.state
        return out

    @property
    def active(self) -> bool:
        return all(d.state == "active" for d, _ in self._drivers.values())

    @property
    def state(self) -> str:
        """The first driver state that is not active ("active" when all are)."""
        return next((d.state for d, _ in self._drivers.values() if d.state != "active"), "active")

    @property
    def rejected(self) -> int:
        return sum(d.rejected for d, _ in self._drivers.values())


def _place(machine: SimulatedMachine, objects: dict, payload: bytes) -> None:
    try:
        name = SimObject.decode(payload).object
    except DecodeError as exc:
        log.warning("bad object request: %s", exc)
        return
    current = machine.object.name if machine.object else ""
    if name == current:
        return
    if name and name not in objects:
        log.warning("unknown object %r (known: %s)", name, ", ".join(objects))
        return
    try:
        machine.place_object(objects[name] if name else None)
        log.info("object between the forks: %s", name or "none")
    except ObjectDoesNotFit as exc:
        log.warning("%s", exc)
