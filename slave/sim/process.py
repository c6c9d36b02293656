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

import logging
import threading
import time

from common.keys import Keys
from common.messages import DecodeError, SimObject, SimWorld
from common.rate import Rate, settle
from common.transport import ZenohConfig, open_session
from slave.can_bus import CanConfig, CanPort
from slave.devices import devices_for
from slave.readings import MachineDevices
from slave.sim.machine import ObjectDoesNotFit, SimulatedMachine
from slave.sim.plant import MachineConfig
from slave.sim.devices import DeviceFaults, machine_side

log = logging.getLogger("teleforce.sim")


WORLD_PERIOD_S = 0.05  # between the world's reports (20 Hz: the display polls at 10)


def run_sim(can_cfg: CanConfig, zenoh_cfg: ZenohConfig | None, keys: Keys, stop: threading.Event,
            rate_hz: float = 200.0, initial_object: str = "", seed: int = 0,
            faults: DeviceFaults | None = None, plant: MachineConfig | None = None,
            devices: MachineDevices | None = None, reversed_strokes: tuple[int, ...] = (),
            reversed_valves: tuple[int, ...] = ()) -> dict:
    """``reversed_strokes``: axes whose stroke sensor is wired backwards (it counts from the other
    end of the stroke); ``reversed_valves``: axes whose valve is plumbed the other way round: what
    bring-up's direction check must find."""
    devices = devices or devices_for(None)
    machine = SimulatedMachine(plant, seed=seed)
    side = machine_side(devices)  # the profile's devices, as the machine carries them
    faults = faults or DeviceFaults()
    objects = machine.cfg.objects()
    if initial_object:
        machine.place_object(objects[initial_object])
    session = open_session(zenoh_cfg) if zenoh_cfg is not None else None
    try:
        requests = session.inbox(keys.sim_object) if session else None
        world = session.publisher(keys.sim_world, real_time=False) if session else None
        cycle, world_every = 0, max(1, round(WORLD_PERIOD_S * rate_hz))
        with CanPort(can_cfg) as port:
            rate = Rate(1.0 / rate_hz)
            last = time.monotonic()
            log.info("simulated machine on CAN %s %s:%d, machine profile %s", can_cfg.interface, can_cfg.channel,
                     can_cfg.port, devices.profile.name)
            settle()
            while not stop.is_set():
                now = rate.wait()
                side.apply(faults)
                for frame_id, data, _ in port.drain():
                    side.on_frame(now, frame_id, data)
                was = side.active
                spools = side.spools(now)
                for axis in reversed_valves:
                    spools[axis] = -spools[axis]
                machine.command(spools)
                if was and not side.active:  # (the soak reads when, on the shared monotonic clock)
                    log.info("valve drivers neutral (%s) at monotonic %.4f s", side.state, now)
                machine.advance(min(max(now - last, machine.cfg.step_s), 0.05))
                last = now
                stroke, p_c, p_r = machine.sense()
                for axis in reversed_strokes:
                    stroke[axis] = machine.cfg.cylinders[axis].geometry.stroke_m - stroke[axis]
                port.send_all(side.frames(now, stroke, p_c, p_r, tuple(machine.spool_positions)))
                for payload, _ in requests.take_all() if requests else ():
                    _place(machine, objects, payload)
                cycle += 1
                if world is not None and cycle % world_every == 0 and world.matching:  # a display watches
                    world.put(SimWorld(machine.object.name if machine.object else "",
                                       machine.object_compression_m()).encode())
            return {"loop": rate.summary(time.monotonic()), "bus_load": port.bus_load(),
                    "rejected_valve_frames": side.rejected}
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
