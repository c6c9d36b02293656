"""The wire messages' field kinds, and the msgpack bytes they are packed into.

Each kind is a Python check that names a bad field's reason, and carries (``.wire``) the msgspec
type that validates the same in C: a message decodes through msgspec, and only a payload msgspec
refuses goes through the Python checks, for its reason (``common.messages``; a property test
checks the two agree). At the loops' rates the Python checks alone cost more than the rest of a
cycle's message handling.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Any

import msgpack
from msgspec import Meta

N_AXES = 4
MAX_ID_LEN = 64
MAX_PAYLOAD = 4096
U63 = (1 << 63) - 1


class DecodeError(ValueError):
    """A payload that is not a valid message; ``reason`` is short and stable, for counting."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


# Field kinds: how each field is checked and converted.
def _int(lo: int, hi: int):
    def check(name: str, v: Any) -> int:
        if type(v) is not int or not lo <= v <= hi:
            raise DecodeError(f"bad {name}", f"expected an integer in [{lo}, {hi}], got {v!r}")
        return v
    check.wire = Annotated[int, Meta(ge=lo, le=hi)]
    return check


_NUMBER = (int, float)  # exact types: a bool is not a number here


def _float(lo: float, hi: float):
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("bounds must be finite: lo <= v <= hi then also rejects NaN and infinities")

    def check(name: str, v: Any) -> float:
        if type(v) not in _NUMBER or not lo <= v <= hi:
            raise DecodeError(f"bad {name}", f"expected a finite number in [{lo}, {hi}], got {v!r}")
        return float(v)
    check.wire = Annotated[float, Meta(ge=lo, le=hi)]  # NaN and infinities fail the bounds
    return check


def _floats(lo: float, hi: float, n: int = N_AXES):
    one = _float(lo, hi)

    def check(name: str, v: Any) -> tuple[float, ...]:
        if type(v) not in (list, tuple) or len(v) != n:
            raise DecodeError(f"bad {name}", f"expected a list of {n} numbers")
        for x in v:  # inline: this runs for every list of every state and command
            if type(x) not in _NUMBER or not lo <= x <= hi:
                one(name, x)  # raises, with the reason
        return tuple(map(float, v))
    check.wire = tuple[(one.wire,) * n]
    return check


def _ints(lo: int, hi: int, max_items: int):
    def check(name: str, v: Any) -> tuple[int, ...]:
        if type(v) not in (list, tuple) or len(v) > max_items or \
                not all(type(x) is int and lo <= x <= hi for x in v):
            raise DecodeError(f"bad {name}", f"expected a list of at most {max_items} integers in [{lo}, {hi}]")
        return tuple(v)
    check.wire = Annotated[tuple[Annotated[int, Meta(ge=lo, le=hi)], ...], Meta(max_length=max_items)]
    return check


def _bool(name: str, v: Any) -> bool:
    if type(v) is not bool:
        raise DecodeError(f"bad {name}", f"expected true or false, got {v!r}")
    return v


_bool.wire = bool


def _str(max_len: int = MAX_ID_LEN):
    def check(name: str, v: Any) -> str:
        if type(v) is not str or len(v) > max_len:
            raise DecodeError(f"bad {name}", f"expected a string of at most {max_len} characters")
        return v
    check.wire = Annotated[str, Meta(max_length=max_len)]
    return check


def _strs(max_items: int = 16):
    one = _str()

    def check(name: str, v: Any) -> tuple[str, ...]:
        if type(v) not in (list, tuple) or len(v) > max_items:
            raise DecodeError(f"bad {name}", f"expected a list of at most {max_items} strings")
        return tuple(one(name, x) for x in v)
    check.wire = Annotated[tuple[one.wire, ...], Meta(max_length=max_items)]
    return check


def _map(name: str, v: Any) -> dict:
    if type(v) is not dict or not all(type(k) is str for k in v):
        raise DecodeError(f"bad {name}", "expected a map with string keys")
    return v


_map.wire = dict[str, Any]


# -- packing ---------------------------------------------------------------------------------
@functools.cache
def key(name: str) -> bytes:
    return msgpack.packb(name)


def u64s(value: int | tuple[int, ...]) -> bytes:
    """msgpack of an unsigned integer, or an array of them, each in the 9-byte uint64 form."""
    if type(value) is int:
        return b"\xcf" + value.to_bytes(8, "big")
    n = len(value)
    return (bytes([0x90 | n]) if n < 16 else b"\xdc" + n.to_bytes(2, "big")) + \
        b"".join(b"\xcf" + v.to_bytes(8, "big") for v in value)


def map_of(fields: bytes, n_fields: int, first: bytes = b"", n_first: int = 0, last: bytes = b"",
           n_last: int = 0) -> bytes:
    """A msgpack map from packed entries: ``fields`` is a packed map of ``n_fields`` entries (its
    header is replaced), ``first`` and ``last`` packed key-value pairs put before and after them."""
    body = fields[1:] if fields[0] & 0xF0 == 0x80 else fields[3:]  # past fixmap's / map16's header
    n = n_first + n_fields + n_last
    return (bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big")) + first + body + last
