"""``teleforce sim``: the simulated machine as its own process, playing the machine's CAN devices.

It is the valve drivers (VALVE_CMD in, with their own 50 ms timeout, alive and CRC checks; a
VALVE_STATUS frame out) and the sensor modules (STROKE, PRESSURE_CAP, PRESSURE_ROD out every
cycle), with the physics stepped in real time between. The object between the forks is chosen
by flag, or placed on request over Zenoh (``teleforce/<machine>/sim/object``) when the glove is
open enough to take it.

Two device failures can be injected into the running process (``DeviceFaults``; ``teleforce
sim`` toggles them on SIGUSR1 and SIGUSR2): the sensor modules fall silent (no STROKE or
PRESSURE frames), or the valve drivers lose power (spools spring to neutral, frames ignored,
no VALVE_STATUS). A fault campaign uses them; the slave must notice either on the bus alone.
"""

from __future__ import annotations

import logging
import threading
import time

from common.keys import Keys
from common.messages import DecodeError, SimObject
from common.rate import Rate
from common.transport import ZenohConfig, open_session
from slave.can_bus import CanConfig, CanPort
from slave.can_codec import CanCodec
from slave.sim.machine import ObjectDoesNotFit, SimulatedMachine
from slave.sim.plant import MachineConfig
from slave.sim.valve_driver import ValveDriver

log = logging.getLogger("teleforce.sim")
STATUS_EVERY = 1  # cycles between VALVE_STATUS frames: every cycle, so a stop shows at once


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
            faults: DeviceFaults | None = None, plant: MachineConfig | None = None) -> dict:
    codec = CanCodec()
    machine = SimulatedMachine(plant, seed=seed)
    driver = ValveDriver(codec)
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
            alive = 0
            log.info("simulated machine on CAN %s %s:%d", can_cfg.interface, can_cfg.channel, can_cfg.port)
            while not stop.is_set():
                now = rate.wait()
                unpowered = faults.drivers_unpowered
                for frame_id, data, _ in port.drain():
                    if frame_id == codec.VALVE_CMD and not unpowered:
                        driver.on_frame(now, data)
                was = driver.state
                machine.command([0.0] * len(driver.spools) if unpowered else list(driver.tick(now)))
                if was == "active" and driver.state != was:  # (the soak reads when, on the shared monotonic clock)
                    log.info("valve drivers neutral (%s) at monotonic %.4f s", driver.state, now)
                machine.advance(min(max(now - last, machine.cfg.step_s), 0.05))
                last = now
                if not faults.sensors_silent:
                    for frame_id, data in codec.encode_sensors(*machine.sense()):
                        port.send(frame_id, data)
                if rate.cycles % STATUS_EVERY == 0 and not unpowered:
                    alive = (alive + 1) & 0xF
                    port.send(codec.VALVE_STATUS, codec.encode_valve_status(
                        driver.status(tuple(machine.spool_positions), alive)))
                for payload, _ in requests.take_all() if requests else ():
                    _place(machine, objects, payload)
            return {"loop": rate.summary(time.monotonic()), "bus_load": port.bus_load(),
                    "rejected_valve_frames": driver.rejected}
    finally:
        if session is not None:
            session.close()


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
