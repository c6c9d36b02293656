"""The machine's CAN devices as a profile describes them: frames in, per-axis readings out; spools in,
frames out (``slave.profile``; the DBC is the single source of truth for every bit).

Pure: bytes in, typed values out, or ``FrameError`` with a short reason for counting. The same
object serves both ends of the bus: the slave (``decode``, ``command_frames``) and the simulated
machine that plays the devices (``decode_command``, ``sensor_frames``, ``status_frames``), so the
two cannot disagree about a profile. Each sender steps the alive counters of the frames it sends
and fills their CRC-8 (SAE J1850) where the profile names one. A message with a cycle time in the
DBC (``GenMsgCycleTime``) is sent at that period when the sender passes its clock (``now_s``);
the others with every call, once per cycle.
"""

from __future__ import annotations

import math
from pathlib import Path

import cantools

from common.axes import AXES
from common.config import ConfigError
from slave.can_codec import FrameError, FrameLayout, ValveCommand, crc8_j1850
from slave.profile import MachineProfile, load_profile, resolve_profile
from slave.readings import SENSORS, Frame, MachineDevices, Reading


class _CantoolsLayout:
    """cantools' own packing, for frames ``FrameLayout`` does not handle (big-endian, floats)."""

    def __init__(self, msg) -> None:
        self._msg, self.length = msg, msg.length

    def encode(self, values: dict[str, float]) -> bytes:
        return self._msg.encode(values, scaling=True, strict=False)

    def decode(self, data: bytes) -> dict[str, float]:
        return self._msg.decode(data, decode_choices=False, scaling=True)


def _layout(msg):
    try:
        return FrameLayout(msg)
    except ValueError:
        return _CantoolsLayout(msg)


class _Message:
    """One message of the profile: its layout and which axis's value each mapped signal carries."""

    def __init__(self, msg) -> None:
        self.msg = msg
        self.layout = _layout(msg)
        self.fields: list[tuple[str, str, int]] = []  # (signal, kind, axis)
        self.alive: str | None = None
        self.crc: str | None = None
        self.rejected: str | None = None
        self.signals = {s.name: s for s in msg.signals}
        self.period_s = (msg.cycle_time or 0) * 1e-3  # 0: every cycle
        self._next_s = -math.inf
        # every signal at rest: zero, or its minimum where zero lies outside its range
        self.rest = {s.name: max(s.minimum or 0.0, min(s.maximum if s.maximum is not None else 0.0, 0.0))
                     for s in msg.signals}
        self.counter = 0

    def due(self, now_s: float | None) -> bool:
        """Whether this message is sent now (always without a clock, or without a cycle time)."""
        if now_s is None or not self.period_s:
            return True
        if now_s < self._next_s - 1e-4:  # a tenth of a millisecond early is on time
            return False
        # on the period's grid, or from now when more than a period behind (after a stall)
        self._next_s = max(self._next_s + self.period_s, now_s) if now_s - self._next_s < self.period_s \
            else now_s + self.period_s
        return True

    def frame(self, values: dict[str, float]) -> Frame:
        if self.alive is not None:
            self.counter = (self.counter + 1) % (int(self.signals[self.alive].maximum) + 1)
            values[self.alive] = self.counter
        if self.crc is not None:
            values[self.crc] = 0
        data = bytearray(self.layout.encode(values))
        if self.crc is not None:
            data[-1] = crc8_j1850(bytes(data[:-1]))
        return Frame(self.msg.frame_id, bytes(data), self.msg.is_extended_frame)

    def clip(self, name: str, value: float) -> float:
        s = self.signals[name]
        lo = s.minimum if s.minimum is not None else -math.inf
        hi = s.maximum if s.maximum is not None else math.inf
        return round(min(max(value, lo), hi) / s.scale) * s.scale


class DbcDevices:
    """The devices of a DBC profile (``slave.readings.MachineDevices``): built from it, refusing
    (ConfigError) a message or signal the DBC lacks, naming it."""

    def __init__(self, profile: MachineProfile) -> None:
        self.profile = profile
        self.names: dict[int, str] = {}
        path = profile.file(profile.dbc.file)
        try:
            self.db = cantools.database.load_file(str(path))
        except FileNotFoundError:
            raise ConfigError(f"{profile.path or profile.name}: dbc.file: no such file {path}") from None
        except Exception as exc:  # cantools raises many kinds on a malformed file
            raise ConfigError(f"{profile.path or profile.name}: dbc.file: {path} does not parse: {exc}") from None
        self.dbc_path = path
        self._messages: dict[str, _Message] = {}
        self.commands: dict[int, _Message] = {}  # frame id → command message
        self.inputs: dict[int, _Message] = {}  # frame id → sensor or status message (the slave reads)
        self.spool_full: list[float] = [a.command_full for a in profile.axes]
        self._axis_io = profile.axes
        for axis, io in enumerate(profile.axes):
            where = AXES[axis]
            self._map(io.command, "command", axis, f"{where}.command", self.commands)
            if io.command_direction:
                self._map(io.command_direction, "direction", axis, f"{where}.command_direction", self.commands)
            for kind in SENSORS:
                self._map(getattr(io, kind), kind, axis, f"{where}.{kind}", self.inputs)
            self._map(io.status, "status", axis, f"{where}.status", self.inputs)
            if io.spool_actual:
                self._map(io.spool_actual, "spool_actual", axis, f"{where}.spool_actual", self.inputs)
        dbc = profile.dbc
        for ref in dbc.alive:
            m, s = self._resolve(ref, "dbc.alive")
            m.alive = s.name
        for ref in dbc.crc:
            m, s = self._resolve(ref, "dbc.crc")
            if s.start != 8 * (m.msg.length - 1) or s.length != 8 or s.byte_order != "little_endian":
                raise ConfigError(f"{self._where}: dbc.crc: {ref} must be the frame's last byte")
            m.crc = s.name
        if dbc.rejected:
            m, s = self._resolve(dbc.rejected, "dbc.rejected")
            m.rejected = s.name

    @property
    def _where(self) -> str:
        return self.profile.path or self.profile.name

    def _resolve(self, ref: str, where: str):
        name, signal = ref.split(".")
        try:
            msg = self.db.get_message_by_name(name)
        except KeyError:
            raise ConfigError(f"{self._where}: {where}: the DBC {self.dbc_path.name} has no message {name!r}") from None
        try:
            sig = msg.get_signal_by_name(signal)
        except KeyError:
            raise ConfigError(f"{self._where}: {where}: message {name} of {self.dbc_path.name} has no signal "
                              f"{signal!r}") from None
        m = self._messages.setdefault(name, _Message(msg))
        return m, sig

    def _map(self, ref: str, kind: str, axis: int, where: str, table: dict[int, _Message]) -> None:
        m, sig = self._resolve(ref, where)
        m.fields.append((sig.name, kind, axis))
        other = self.inputs if table is self.commands else self.commands
        if m.msg.frame_id in other:
            raise ConfigError(f"{self._where}: {where}: message {m.msg.name} cannot carry both commands and readings")
        table[m.msg.frame_id] = m

    # -- the slave's side ----------------------------------------------------------------------
    def decode(self, frame_id: int, data: bytes, now_s: float = 0.0) -> list[Reading]:
        """The readings a frame carries ([] for a frame the slave does not read: its own commands,
        other traffic)."""
        m = self.inputs.get(frame_id)
        if m is None:
            return []
        if len(data) != m.layout.length:
            raise FrameError("bad length", f"{m.msg.name}: {len(data)} bytes")
        v = m.layout.decode(bytes(data))
        out = []
        for name, kind, axis in m.fields:
            io = self._axis_io[axis]
            x = v[name]
            if kind == "stroke":
                out.append(Reading(kind, axis, io.stroke_m_per_unit * x + io.stroke_offset_m))
            elif kind == "status":
                out.append(Reading(kind, axis, self._state_name(m, name, x)))
            elif kind == "spool_actual":
                out.append(Reading(kind, axis, x / io.command_full))
            else:
                out.append(Reading(kind, axis, io.pressure_pa_per_unit * x))
        return out

    def poll(self, now_s: float, running: bool) -> list[Reading]:
        return []  # a DBC's devices are watched through their frames alone

    @property
    def driver_timeout_s(self) -> float:
        """The valve drivers' own command timeout."""
        return self.profile.dbc.driver_timeout_s

    def _state_name(self, m: _Message, name: str, value: float) -> str:
        code = int(value)
        if code == self.profile.dbc.status_active:
            return "active"
        choices = m.signals[name].choices or {}
        return str(choices[code]) if code in choices else f"state_{code}"

    def command_frames(self, spools, now_s: float | None = None) -> list[Frame]:
        """The command frames due for the spools (−1..1 per axis, clipped), alive counters stepped."""
        frames = []
        for m in self.commands.values():
            if not m.due(now_s):
                continue
            values = dict(m.rest)
            for name, kind, axis in m.fields:
                u = spools[axis]
                if not math.isfinite(u):
                    raise FrameError("out of range", repr(u))
                u = max(-1.0, min(1.0, u))
                io = self._axis_io[axis]
                if kind == "direction":
                    values[name] = (io.direction_extend if u > 0.0 else io.direction_retract if u < 0.0
                                    else io.direction_neutral)
                else:
                    values[name] = m.clip(name, (abs(u) if io.command_direction else u) * self.spool_full[axis])
            frames.append(m.frame(values))
        return frames

    # -- the simulated devices' side -----------------------------------------------------------
    def command_axes(self, frame_id: int) -> tuple[int, ...]:
        return tuple(axis for _, kind, axis in self.commands[frame_id].fields if kind == "command")

    def decode_command(self, frame_id: int, data: bytes) -> ValveCommand:
        """A valve driver reading its command frame: spools of its axes (in ``command_axes`` order),
        the alive counter (None where the frame has none); FrameError on a bad length, CRC or range."""
        m = self.commands[frame_id]
        if len(data) != m.layout.length:
            raise FrameError("bad length", f"{len(data)} bytes")
        if m.crc is not None and crc8_j1850(bytes(data[:-1])) != data[-1]:
            raise FrameError("bad crc")
        v = m.layout.decode(bytes(data))
        sign = {axis: self._direction(axis, int(v[name])) for name, kind, axis in m.fields if kind == "direction"}
        spools = tuple(float(v[name]) / self.spool_full[axis] * sign.get(axis, 1.0)
                       for name, kind, axis in m.fields if kind == "command")
        if not all(-1.0 - 1e-9 <= u <= 1.0 + 1e-9 for u in spools):
            raise FrameError("out of range", repr(spools))
        return ValveCommand(tuple(max(-1.0, min(1.0, u)) for u in spools),
                            int(v[m.alive]) if m.alive is not None else None)

    def _direction(self, axis: int, code: int) -> float:
        io = self._axis_io[axis]
        signs = {io.direction_extend: 1.0, io.direction_retract: -1.0, io.direction_neutral: 0.0}
        if code not in signs:
            raise FrameError("bad direction", str(code))
        return signs[code]

    def sensor_frames(self, stroke_m, p_c_pa, p_r_pa, now_s: float | None = None) -> list[Frame]:
        """The sensor frames due for true strokes and pressures, each value clipped to its signal."""
        values_of = {"stroke": stroke_m, "p_cap": p_c_pa, "p_rod": p_r_pa}
        frames = []
        for m in self.inputs.values():
            if not any(kind in values_of for _, kind, _ in m.fields) or not m.due(now_s):
                continue
            values = dict(m.rest)
            for name, kind, axis in m.fields:
                if kind in values_of:
                    io = self._axis_io[axis]
                    x = float(values_of[kind][axis])
                    raw = ((x - io.stroke_offset_m) / io.stroke_m_per_unit if kind == "stroke"
                           else x / io.pressure_pa_per_unit)
                    values[name] = m.clip(name, raw)
            frames.append(m.frame(values))
        return frames

    def status_frames(self, states, spools_actual, rejected: int, now_s: float | None = None) -> list[Frame]:
        """The valve drivers' status frames due: each axis's driver state ("active" or a neutral
        reason), the spools they measure, their count of refused command frames."""
        frames = []
        for m in self.inputs.values():
            if not any(kind in ("status", "spool_actual") for _, kind, _ in m.fields) or not m.due(now_s):
                continue
            values = dict(m.rest)
            for name, kind, axis in m.fields:
                if kind == "status":
                    values[name] = self._state_code(m, name, states[axis])
                elif kind == "spool_actual":
                    values[name] = m.clip(name, spools_actual[axis] * self.spool_full[axis])
            if m.rejected is not None:
                values[m.rejected] = m.clip(m.rejected, rejected)
            frames.append(m.frame(values))
        return frames

    def _state_code(self, m: _Message, name: str, state: str) -> int:
        active = self.profile.dbc.status_active
        if state == "active":
            return active
        codes = {str(v): k for k, v in (m.signals[name].choices or {}).items()}
        return codes.get(state, active + 1)

    def message_names(self) -> dict[int, str]:
        return {m.msg.frame_id: m.msg.name for m in self._messages.values()}


def devices_for(profile: str | Path | None = None) -> MachineDevices:
    """The devices of a profile (a file, or a shipped profile's name; None: teleforce's own), every
    key checked, and every message and signal it names checked against its DBC, every object
    against its EDS (ConfigError naming the file and what is wrong), before anything runs."""
    loaded = load_profile(resolve_profile(profile))
    if loaded.canopen is not None:
        from slave.canopen_devices import CanopenDevices

        return CanopenDevices(loaded)
    return DbcDevices(loaded)
