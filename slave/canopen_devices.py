"""A CANopen machine through python-canopen, the slave's side: remote nodes on a network the loop
drives (``LoopNetwork``, shared with the simulated devices of ``slave.sim.canopen_machine``).

The slave brings every node to OPERATIONAL (NMT), consumes their heartbeats, sends SYNC and the
valve drivers' setpoints (RPDO) every cycle, and reads the TPDOs the EDS files map: strokes,
pressures, the valve drivers' status words. A node whose heartbeat is older than the profile's
``heartbeat_timeout_s`` is lost, a node out of OPERATIONAL is in the wrong state, an emergency
message is an emergency: each stops the machine (``fault`` readings; the core latches them).
While the machine is stopped the slave asks a node that has left OPERATIONAL to start again, so
that the operator's re-enable at centre finds the machine whole; it never does so while running.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import canopen

from common.axes import AXES
from common.config import ConfigError
from slave.can_codec import FrameError
from slave.readings import SENSORS, Frame, Reading
from slave.profile import MachineProfile, object_ref

log = logging.getLogger("teleforce.canopen")
START_RETRY_S = 0.5  # a stopped machine asks a node to start again at most this often


class _LoopTask:
    """python-canopen's periodic message (a heartbeat), sent by ``LoopNetwork.tick``."""

    def __init__(self, network: "LoopNetwork", can_id: int, data, period_s: float) -> None:
        self.network, self.can_id, self.data, self.period_s = network, can_id, bytes(data), period_s
        self.next_s = -math.inf

    def update(self, data) -> None:
        self.data = bytes(data)

    def stop(self) -> None:
        if self in self.network.tasks:
            self.network.tasks.remove(self)


class LoopNetwork(canopen.Network):
    """python-canopen's network without a thread: what it sends is queued for the loop to put on
    the bus (``take``), periodic messages go when ``tick`` finds them due, received frames come
    in through ``notify`` (the library's own custom-backend seam)."""

    def __init__(self) -> None:
        super().__init__(bus=None)
        self.outbox: list[Frame] = []
        self.tasks: list[_LoopTask] = []
        self.muted: set[int] = set()  # node ids whose frames are dropped (a device without power)

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        if (can_id & 0x7F) not in self.muted or can_id in (0, 0x80):
            self.outbox.append(Frame(can_id, bytes(data), can_id > 0x7FF))

    def send_periodic(self, can_id: int, data, period: float, remote: bool = False) -> _LoopTask:
        task = _LoopTask(self, can_id, data, period)
        self.tasks.append(task)
        return task

    def tick(self, now_s: float) -> None:
        for task in list(self.tasks):
            if now_s >= task.next_s:
                task.next_s = now_s + task.period_s if now_s - task.next_s > task.period_s else task.next_s + task.period_s
                self.send_message(task.can_id, task.data)

    def take(self) -> list[Frame]:
        out, self.outbox = self.outbox, []
        return out

    def check(self) -> None:
        pass


def _where(profile: MachineProfile) -> str:
    return profile.path or profile.name


def profile_nodes(profile: MachineProfile, local: bool) -> tuple[LoopNetwork, dict]:
    """The profile's nodes on a loop network, their PDO maps read from their EDS files."""
    net = LoopNetwork()
    nodes = {}
    for n in profile.canopen.nodes:
        eds = profile.file(n.eds)
        if not eds.is_file():
            raise ConfigError(f"{_where(profile)}: node {n.id}: no such EDS file {eds}")
        try:
            node = (canopen.LocalNode if local else canopen.RemoteNode)(n.id, str(eds))
        except Exception as exc:  # the EDS parser raises many kinds
            raise ConfigError(f"{_where(profile)}: node {n.id}: {eds.name} does not parse: {exc}") from None
        net.add_node(node)
        node.tpdo.read(from_od=True)
        node.rpdo.read(from_od=True)
        nodes[n.id] = node
    return net, nodes


def mapped(profile: MachineProfile, nodes: dict, ref: str, where: str, direction: str):
    """The PDO variable ``ref`` (NODE:INDEX:SUB) names in the node's ``direction`` ("tpdo" or
    "rpdo") maps, with its map (ConfigError naming what the EDS lacks)."""
    node_id, index, sub = object_ref(ref, where)
    node = nodes[node_id]
    eds = next(Path(n.eds).name for n in profile.canopen.nodes if n.id == node_id)
    try:
        obj = node.object_dictionary[index]
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            if sub:
                raise KeyError(sub)
        else:
            obj[sub]
    except KeyError:
        raise ConfigError(f"{_where(profile)}: {where}: the EDS of node {node_id} ({eds}) has no "
                          f"object 0x{index:04X}:{sub}") from None
    for pdo_map in getattr(node, direction).map.values():
        for var in pdo_map.map if pdo_map.enabled else ():
            if var.index == index and var.subindex == sub:
                return var, pdo_map
    raise ConfigError(f"{_where(profile)}: {where}: object 0x{index:04X}:{sub} of node {node_id} is "
                      f"not mapped to a{' T' if direction == 'tpdo' else 'n R'}PDO in its EDS")


class CanopenDevices:
    """The slave's side of a CANopen profile (``slave.devices.MachineDevices``)."""

    def __init__(self, profile: MachineProfile) -> None:
        self.profile = profile
        cfg = profile.canopen
        self.net, self.nodes = profile_nodes(profile, local=False)
        self.names = {n.id: n.name or f"node {n.id}" for n in cfg.nodes}
        self._readings: list[Reading] = []
        self._setpoints = []  # (variable, its map, axis)
        fields: dict[int, list] = {}  # id(map) → [(variable, kind, axis)]
        for axis, io in enumerate(profile.axes):
            var, pdo_map = mapped(profile, self.nodes, io.command, f"{AXES[axis]}.command", "rpdo")
            self._setpoints.append((var, pdo_map, axis))
            for kind in (*SENSORS, "status", "spool_actual"):
                ref = getattr(io, kind)
                if ref:
                    var, pdo_map = mapped(profile, self.nodes, ref, f"{AXES[axis]}.{kind}", "tpdo")
                    if id(pdo_map) not in fields:
                        pdo_map.add_callback(self._on_tpdo)
                    fields.setdefault(id(pdo_map), []).append((var, kind, axis))
        self._fields = fields
        self._hb_state: dict[int, int] = {}  # each node's NMT state as its heartbeat says (0x05 OPERATIONAL)
        for node_id, node in self.nodes.items():
            node.emcy.add_callback(lambda err, node_id=node_id: self._on_emcy(node_id, err))
            node.nmt.add_heartbeat_callback(lambda state, node_id=node_id: self._hb_state.__setitem__(node_id, state))
        self._started = False
        self._start_asked: dict[int, float] = {}

    def _on_emcy(self, node_id: int, err) -> None:
        if err.code & 0xFF00:  # 0x00xx: the device's "error reset / no error"
            self._readings.append(Reading("fault", node_id, "emergency"))

    def _on_tpdo(self, pdo_map) -> None:
        for var, kind, axis in self._fields[id(pdo_map)]:
            io = self.profile.axes[axis]
            x = var.raw
            if kind == "stroke":
                self._readings.append(Reading(kind, axis, io.stroke_m_per_unit * x + io.stroke_offset_m))
            elif kind == "status":
                names = self.profile.canopen.status_names
                code = int(x) - self.profile.canopen.status_active
                self._readings.append(Reading(kind, axis, names[code] if 0 <= code < len(names) else f"state_{x}"))
            elif kind == "spool_actual":
                self._readings.append(Reading(kind, axis, x / io.command_full))
            else:
                self._readings.append(Reading(kind, axis, io.pressure_pa_per_unit * x))

    def decode(self, frame_id: int, data: bytes, now_s: float = 0.0) -> list[Reading]:
        self._readings = []
        try:
            self.net.notify(frame_id, bytearray(data), now_s)
        except Exception as exc:  # a malformed frame (short PDO, bad EMCY): refused, counted
            raise FrameError("bad frame", f"0x{frame_id:X}: {type(exc).__name__}") from None
        return self._readings

    def poll(self, now_s: float, running: bool) -> list[Reading]:
        """The nodes' states now: a ``fault`` reading for each lost node or node out of OPERATIONAL
        (level faults: they hold while they last)."""
        if not self._started:
            self.net.nmt.send_command(0x01)  # start remote node, every node
            self._started = True
        faults = []
        timeout_s = self.profile.canopen.heartbeat_timeout_s
        for node_id, node in self.nodes.items():
            heard = node.nmt.timestamp
            if heard is None or now_s - heard > timeout_s:
                faults.append(Reading("fault", node_id, "device_lost"))
            elif self._hb_state.get(node_id) != 0x05:  # OPERATIONAL (python-canopen's own state is optimistic)
                faults.append(Reading("fault", node_id, "device_state"))
                if not running and now_s - self._start_asked.get(node_id, -math.inf) >= START_RETRY_S:
                    self._start_asked[node_id] = now_s
                    node.nmt.send_command(0x01)
        return faults

    @property
    def driver_timeout_s(self) -> float:
        """The valve drivers' deadline: their setpoint RPDOs' event timers (CiA 301), the longest."""
        return max((pdo_map.event_timer or 0) for _, pdo_map, _ in self._setpoints) * 1e-3

    def command_frames(self, spools, now_s: float | None = None) -> list[Frame]:
        """SYNC, then every valve driver's setpoint (RPDO), and what NMT asked for since."""
        self.net.sync.transmit()
        for var, pdo_map, axis in self._setpoints:
            u = spools[axis]
            if not math.isfinite(u):
                raise FrameError("out of range", repr(u))
            var.raw = clip(var, max(-1.0, min(1.0, u)) * self.profile.axes[axis].command_full)
            pdo_map.transmit()
        return self.net.take()


def clip(var, raw: float) -> int:
    """``raw`` rounded into what the PDO variable may hold: its EDS limits and its data type."""
    od = var.od
    lo = od.min if od.min is not None else -(1 << 31)
    hi = od.max if od.max is not None else (1 << 32) - 1
    if od.data_type in (canopen.objectdictionary.UNSIGNED8, canopen.objectdictionary.UNSIGNED16,
                        canopen.objectdictionary.UNSIGNED32):
        lo = max(lo, 0)
        hi = min(hi, (1 << len(od)) - 1)
    else:
        lo = max(lo, -(1 << (len(od) - 1)))
        hi = min(hi, (1 << (len(od) - 1)) - 1)
    return int(round(min(max(raw, lo), hi)))
