"""``teleforce sim``: the simulated machine as its own process, playing the machine's CAN devices.

It is the valve drivers (VALVE_CMD in, with their own 50 ms timeout, alive and CRC checks; a
VALVE_STATUS frame out) and the sensor modules (STROKE, PRESSURE_CAP, PRESSURE_ROD out every
cycle), with the physics stepped in real time between. The object between the forks is chosen
by flag, or placed on request over Zenoh (``teleforce/<machine>/sim/object``) when the glove is
open enough to take it.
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
from slave.sim.machine import SimulatedMachine
from slave.sim.objects import paper_objects
from slave.sim.valve_driver import ValveDriver

log = logging.getLogger("teleforce.sim")
STATUS_EVERY = 1  # cycles between VALVE_STATUS frames: every cycle, so a stop shows at once


def run_sim(can_cfg: CanConfig, zenoh_cfg: ZenohConfig | None, keys: Keys, stop: threading.Event,
            rate_hz: float = 200.0, initial_object: str = "", seed: int = 0) -> dict:
    codec = CanCodec()
    machine = SimulatedMachine(seed=seed)
    driver = ValveDriver(codec)
    objects = paper_objects()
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
                for frame_id, data, _ in port.drain():
                    if frame_id == codec.VALVE_CMD:
                        driver.on_frame(now, data)
                machine.command(list(driver.tick(now)))
                machine.advance(min(max(now - last, machine.cfg.step_s), 0.05))
                last = now
                for frame_id, data in codec.encode_sensors(*machine.sense()):
                    port.send(frame_id, data)
                if rate.cycles % STATUS_EVERY == 0:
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
    except ValueError as exc:
        log.warning("%s", exc)
