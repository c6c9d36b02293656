"""The simulated devices of a CANopen profile: python-canopen's local nodes with the profile's EDS
files, on the loop network of ``slave.canopen_devices``.

They boot to PRE-OPERATIONAL and send their heartbeat (0x1017), answer NMT and SDO, and while
OPERATIONAL send their synchronous TPDOs on every SYNC and their event-driven ones on a change
and at their event timer; each valve driver holds neutral when its RPDO misses the deadline of
its event timer (0x1400:5, CiA 301's RPDO deadline monitoring).
"""

from __future__ import annotations

import logging

from common.axes import AXES
from slave.can_codec import FrameError, ValveCommand
from slave.canopen_devices import clip, mapped, profile_nodes
from slave.readings import SENSORS, Frame
from slave.profile import MachineProfile, object_ref
from slave.sim.valve_driver import DriverConfig, DriverStates, ValveDriver

log = logging.getLogger("teleforce.sim")


class SimulatedCanopen(DriverStates):
    """The devices of a CANopen profile, for the simulated machine (``slave.sim.devices.MachineSide``)."""

    def __init__(self, profile: MachineProfile) -> None:
        self.profile = profile
        self.net, self.nodes = profile_nodes(profile, local=True)
        self.n = len(AXES)
        self._sync = False
        self._drivers = []  # (driver, node id, axis)
        self._outputs = []  # (variable, kind, axis, node id)
        for axis, io in enumerate(profile.axes):
            var, pdo_map = mapped(profile, self.nodes, io.command, f"{AXES[axis]}.command", "rpdo")
            node_id = object_ref(io.command)[0]
            timeout_s = (pdo_map.event_timer or 50) * 1e-3
            driver = ValveDriver(lambda data, var=var, axis=axis: self._setpoint(var, axis), 1,
                                 DriverConfig(timeout_s=timeout_s))
            pdo_map.add_callback(lambda _map, driver=driver: driver.on_frame(self._now_s, b""))
            self._drivers.append((driver, node_id, axis))
            for kind in (*SENSORS, "status", "spool_actual"):
                ref = getattr(io, kind)
                if ref:
                    out_var, _ = mapped(profile, self.nodes, ref, f"{AXES[axis]}.{kind}", "tpdo")
                    self._outputs.append((out_var, kind, axis, object_ref(ref)[0]))
        self._now_s = 0.0
        self._sent: dict[int, tuple[float, bytes]] = {}  # id(map) → when, and what, it last sent
        self.silent: set[int] = set()
        self.malformed = 0
        for node in self.nodes.values():
            node.nmt.send_command(0x80)  # boot: PRE-OPERATIONAL, its heartbeat started (0x1017)

    def _setpoint(self, var, axis: int) -> ValveCommand:
        try:
            u = var.raw / self.profile.axes[axis].command_full
        except Exception:  # a short or malformed RPDO: refused and counted by the driver
            raise FrameError("bad length") from None
        if not -1.0 - 1e-9 <= u <= 1.0 + 1e-9:
            raise FrameError("out of range", repr(u))
        return ValveCommand((max(-1.0, min(1.0, u)),), None)

    def operational(self, node_id: int) -> bool:
        return self.nodes[node_id].nmt.state == "OPERATIONAL" and node_id not in self.silent

    def on_frame(self, now_s: float, frame_id: int, data: bytes) -> None:
        self._now_s = now_s
        if frame_id == 0x80:
            self._sync = True
            return
        node_id = frame_id & 0x7F
        if 0x180 <= frame_id < 0x580 and node_id in self.nodes and not self.operational(node_id):
            return  # PDOs only in OPERATIONAL
        try:
            self.net.notify(frame_id, bytearray(data), now_s)
        except Exception as exc:  # a malformed NMT or SDO request: ignored, as a device would
            self.malformed += 1
            if self.malformed == 1:
                log.warning("malformed frame 0x%X: %s", frame_id, exc)

    def spools(self, now_s: float) -> list[float]:
        out = [0.0] * self.n
        for driver, node_id, axis in self._drivers:
            out[axis] = driver.tick(now_s)[0] if self.operational(node_id) else 0.0
        return out

    def frames(self, now_s: float, stroke_m, p_c_pa, p_r_pa, spools_actual) -> list[Frame]:
        """What the devices send this cycle: the TPDOs due (a synchronous one on SYNC, an
        event-driven one on a change or when its event timer runs out), heartbeats when due."""
        sync, self._sync = self._sync, False
        values = {"stroke": stroke_m, "p_cap": p_c_pa, "p_rod": p_r_pa}
        states = self.states
        for var, kind, axis, node_id in self._outputs:
            if not self.operational(node_id):
                continue
            io = self.profile.axes[axis]
            if kind == "status":
                names = self.profile.canopen.status_names
                raw = self.profile.canopen.status_active + (names.index(states[axis]) if states[axis] in names else 1)
            elif kind == "spool_actual":
                raw = spools_actual[axis] * io.command_full
            elif kind == "stroke":
                raw = (float(values[kind][axis]) - io.stroke_offset_m) / io.stroke_m_per_unit
            else:
                raw = float(values[kind][axis]) / io.pressure_pa_per_unit
            var.raw = clip(var, raw)
        for pdo_map in {var.pdo_parent for var, _, _, node_id in self._outputs if self.operational(node_id)}:
            if pdo_map.trans_type is not None and pdo_map.trans_type <= 240:
                due = sync
            else:  # event-driven: on a change, and at least every event timer
                last_s, last_data = self._sent.get(id(pdo_map), (-1.0, None))
                due = bytes(pdo_map.data) != last_data or now_s - last_s >= (pdo_map.event_timer or 0) * 1e-3
            if due:
                self._sent[id(pdo_map)] = (now_s, bytes(pdo_map.data))
                pdo_map.transmit()
        self.net.tick(now_s)
        return self.net.take()

    @property
    def states(self) -> list[str]:
        out = ["neutral_timeout"] * self.n
        for driver, node_id, axis in self._drivers:
            out[axis] = driver.state if self.operational(node_id) else "neutral_timeout"
        return out

    @property
    def rejected(self) -> int:
        return sum(d.rejected for d, _, _ in self._drivers)

    def apply(self, faults) -> None:
        """The injected failures (``slave.sim.devices.DeviceFaults``): sensor modules silent, valve
        drivers without power (booting again when it returns), the glove's valve driver leaving
        OPERATIONAL or sending an emergency message."""
        valves = {node_id for _, node_id, _ in self._drivers}
        sensors = set(self.nodes) - valves
        if faults.sensors_silent != bool(sensors & self.silent):
            self.mute(sensors, faults.sensors_silent)
        if faults.drivers_unpowered != bool(valves & self.silent):
            self.mute(valves, faults.drivers_unpowered)
            if not faults.drivers_unpowered:
                for node_id in valves:  # power back: boot-up, then PRE-OPERATIONAL
                    self.nodes[node_id].nmt.send_command(0x81)
                    self.nodes[node_id].nmt.send_command(0x80)
        glove_valve = self._drivers[0][1]
        if faults.leave_operational:
            faults.leave_operational = False
            self.leave_operational(glove_valve)
        if faults.emergency:
            faults.emergency = False
            self.emergency(glove_valve)

    def mute(self, node_ids, muted: bool) -> None:
        """Devices without power (or with): they send nothing and hear nothing."""
        for node_id in node_ids:
            (self.silent.add if muted else self.silent.discard)(node_id)
        self.net.muted = set(self.silent)

    def leave_operational(self, node_id: int) -> None:
        """A device drops to PRE-OPERATIONAL on its own (a reset, a local fault)."""
        self.nodes[node_id].nmt.send_command(0x80)

    def emergency(self, node_id: int, code: int = 0x5000) -> None:
        """A device reports an emergency (EMCY; 0x5000: device hardware)."""
        self.nodes[node_id].emcy.send(code, 0x01)
