"""CAN frames of the machine, encoded and decoded through ``teleforce.dbc`` (the single source of truth).

Pure: bytes in, typed values out, or ``FrameError`` with a short reason for counting. The valve
command carries a 4-bit alive counter and a CRC-8 (SAE J1850) over its first seven bytes, so a
valve driver can tell a fresh, intact command from a stale or corrupted one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cantools

from common.axes import AXES

DBC_PATH = Path(__file__).with_name("teleforce.dbc")
DRIVER_STATES = ("active", "neutral_timeout", "neutral_alive", "neutral_crc", "neutral_range")


class FrameError(ValueError):
    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def _crc8_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table


_CRC_TABLE = _crc8_table()


def crc8_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850: polynomial 0x1D, initial value 0xFF, final XOR 0xFF."""
    crc = 0xFF
    for b in data:
        crc = _CRC_TABLE[crc ^ b]
    return crc ^ 0xFF


@dataclass(frozen=True, slots=True)
class ValveCommand:
    spools: tuple[float, ...]
    alive: int


@dataclass(frozen=True, slots=True)
class ValveStatus:
    spools_actual: tuple[float, ...]
    driver_state: str
    alive: int
    rejected_frames: int


class FrameLayout:
    """One frame's signals packed and unpacked in a few integer operations per signal.

    The layout (start bit, length, sign) comes from the DBC and the scaling is cantools' own
    conversion of each signal, so the bytes are cantools' bytes (a test checks it on random
    values); what is skipped is cantools' generic per-call work, which at the loops' rates cost
    more than the rest of the frame handling. Little-endian integer signals only, as in
    ``teleforce.dbc``; the codec clips every value before encoding.
    """

    def __init__(self, msg) -> None:
        odd = [s.name for s in msg.signals if s.byte_order != "little_endian" or s.is_float or s.is_multiplexer]
        if odd:
            raise ValueError(f"{msg.name}: only little-endian integer signals are supported, not {odd}")
        self.length = msg.length
        self._fields = [(s.name, s.start, (1 << s.length) - 1, s.length if s.is_signed else 0, s.conversion)
                        for s in msg.signals]

    def encode(self, values: dict[str, float]) -> bytes:
        raw = 0
        for name, start, mask, _, conversion in self._fields:
            raw |= (conversion.numeric_scaled_to_raw(values[name]) & mask) << start  # & mask: two's complement
        return raw.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, float]:
        raw = int.from_bytes(data, "little")
        out = {}
        for name, start, mask, signed_bits, conversion in self._fields:
            value = (raw >> start) & mask
            if signed_bits and value >> (signed_bits - 1):
                value -= 1 << signed_bits
            out[name] = conversion.raw_to_scaled(value, False)
        return out


class CanCodec:
    def __init__(self, dbc_path: Path = DBC_PATH) -> None:
        self.db = cantools.database.load_file(str(dbc_path))
        self._valve = self.db.get_message_by_name("VALVE_CMD")
        self._stroke = self.db.get_message_by_name("STROKE")
        self._p_cap = self.db.get_message_by_name("PRESSURE_CAP")
        self._p_rod = self.db.get_message_by_name("PRESSURE_ROD")
        self._status = self.db.get_message_by_name("VALVE_STATUS")
        self.layouts = {m.name: FrameLayout(m) for m in self.db.messages}
        self.VALVE_CMD = self._valve.frame_id
        self.STROKE = self._stroke.frame_id
        self.PRESSURE_CAP = self._p_cap.frame_id
        self.PRESSURE_ROD = self._p_rod.frame_id
        self.VALVE_STATUS = self._status.frame_id
        self._sensor = {self.STROKE: (self.layouts["STROKE"], "stroke"),
                        self.PRESSURE_CAP: (self.layouts["PRESSURE_CAP"], "p_cap"),
                        self.PRESSURE_ROD: (self.layouts["PRESSURE_ROD"], "p_rod")}
        self._spool_lsb = self._valve.get_signal_by_name("glove_spool").scale
        # (name, minimum, maximum) per axis of each sensor frame: clipped here, so cantools need
        # not check the ranges again on every frame (strict=False below)
        self._bounds = {suffix: [(s.name, s.minimum, s.maximum)
                                 for s in (msg.get_signal_by_name(f"{a}_{suffix}") for a in AXES)]
                        for msg, suffix in ((self._stroke, "stroke"), (self._p_cap, "p_cap"), (self._p_rod, "p_rod"))}

    # -- valve command -------------------------------------------------------------------------
    def encode_valve_cmd(self, spools: tuple[float, ...] | list[float], alive: int) -> bytes:
        values = {f"{a}_spool": self._spool(u) for a, u in zip(AXES, spools, strict=True)}
        values.update(alive=alive & 0xF, crc=0)
        data = bytearray(self.layouts["VALVE_CMD"].encode(values))  # every value in range: _spool clips
        data[7] = crc8_j1850(bytes(data[:7]))
        return bytes(data)

    def decode_valve_cmd(self, data: bytes) -> ValveCommand:
        if len(data) != 8:
            raise FrameError("bad length", f"{len(data)} bytes")
        if crc8_j1850(bytes(data[:7])) != data[7]:
            raise FrameError("bad crc")
        v = self.layouts["VALVE_CMD"].decode(bytes(data))
        spools = tuple(float(v[f"{a}_spool"]) for a in AXES)
        if not all(-1.0 - 1e-9 <= u <= 1.0 + 1e-9 for u in spools):
            raise FrameError("out of range", repr(spools))
        return ValveCommand(tuple(max(-1.0, min(1.0, u)) for u in spools), int(v["alive"]))

    def _spool(self, u: float) -> float:
        if not math.isfinite(u):
            raise FrameError("out of range", repr(u))
        u = max(-1.0, min(1.0, u))
        return round(u / self._spool_lsb) * self._spool_lsb

    # -- sensors -------------------------------------------------------------------------------
    def encode_sensors(self, stroke_m, p_c_pa, p_r_pa) -> list[tuple[int, bytes]]:
        """The three sensor frames (stroke, cap and rod pressures) with values clipped to the signals."""
        return [(self.STROKE, self._encode("STROKE", "stroke", stroke_m)),
                (self.PRESSURE_CAP, self._encode("PRESSURE_CAP", "p_cap", p_c_pa)),
                (self.PRESSURE_ROD, self._encode("PRESSURE_ROD", "p_rod", p_r_pa))]

    def _encode(self, frame: str, suffix: str, values) -> bytes:
        out = {name: min(max(float(value), lo), hi)
               for (name, lo, hi), value in zip(self._bounds[suffix], values, strict=True)}
        return self.layouts[frame].encode(out)

    def decode_sensor(self, frame_id: int, data: bytes) -> tuple[str, tuple[float, ...]]:
        """("stroke" | "p_cap" | "p_rod", one value per axis) for a sensor frame."""
        entry = self._sensor.get(frame_id)
        if entry is None:
            raise FrameError("unknown frame", hex(frame_id))
        if len(data) != 8:
            raise FrameError("bad length", f"{len(data)} bytes")
        layout, suffix = entry
        v = layout.decode(bytes(data))
        return suffix, tuple(float(v[f"{a}_{suffix}"]) for a in AXES)

    def is_sensor(self, frame_id: int) -> bool:
        return frame_id in self._sensor

    # -- valve-driver status -------------------------------------------------------------------
    def encode_valve_status(self, status: ValveStatus) -> bytes:
        values = {f"{a}_spool_actual": self._spool(u) for a, u in zip(AXES, status.spools_actual, strict=True)}
        values.update(driver_state=DRIVER_STATES.index(status.driver_state), alive=status.alive & 0xF,
                      rejected_frames=min(255, status.rejected_frames))
        return self.layouts["VALVE_STATUS"].encode(values)

    def decode_valve_status(self, data: bytes) -> ValveStatus:
        if len(data) != 8:
            raise FrameError("bad length", f"{len(data)} bytes")
        v = self.layouts["VALVE_STATUS"].decode(bytes(data))
        state = int(v["driver_state"])
        return ValveStatus(tuple(float(v[f"{a}_spool_actual"]) for a in AXES),
                           DRIVER_STATES[state] if state < len(DRIVER_STATES) else f"unknown_{state}",
                           int(v["alive"]), int(v["rejected_frames"]))


def frame_bits(dlc: int) -> int:
    """Bits on the wire of a standard-ID data frame, worst-case bit stuffing, with the interframe space."""
    unstuffed = 34 + 8 * dlc  # SOF, ID, control, data and CRC: the stuffed region
    return unstuffed + (unstuffed - 1) // 4 + 13  # + stuff bits + CRC delimiter, ACK, EOF, interframe
