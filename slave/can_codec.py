"""The pieces of CAN framing every machine profile shares (``slave.devices`` puts them together).

``FrameLayout`` packs a DBC message's signals in a few integer operations, ``crc8_j1850`` is the
CRC a profile's command frames may carry (teleforce's own VALVE_CMD: over its first seven bytes,
so a valve driver can tell an intact command from a corrupted one), ``FrameError`` the short
reason a frame is refused for counting, ``frame_bits`` a frame's worst-case time on the wire.
"""

from __future__ import annotations

from dataclasses import dataclass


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
    """What a valve driver reads from its command frame: its spools, the alive counter (None: the
    frame has none)."""

    spools: tuple[float, ...]
    alive: int | None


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


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Bits on the wire of a data frame, worst-case bit stuffing, with the interframe space."""
    unstuffed = (54 if extended else 34) + 8 * dlc  # SOF, ID (+ SRR, IDE, 18 more), control, data, CRC
    return unstuffed + (unstuffed - 1) // 4 + 13  # + stuff bits + CRC delimiter, ACK, EOF, interframe
