"""Wire messages: versioned msgpack maps, validated on decode (see docs/protocol.md).

Every message is a msgpack map with string keys and ``"v": 4``. Decoding checks the version, the
exact key set, every type (an int is not a bool), list lengths, that numbers are finite and within
range; anything else raises ``DecodeError`` with a short reason, which the receiving loop counts
and logs and then ignores. A bad payload never crashes a loop and never moves a valve.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import msgpack

VERSION = 6
N_AXES = 4
MAX_ID_LEN = 64
MAX_PAYLOAD = 4096
U63 = (1 << 63) - 1


class DecodeError(ValueError):
    """A payload that is not a valid message; ``reason`` is short and stable, for counting."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@functools.cache
def _late_key(name: str) -> bytes:
    return msgpack.packb(name)


def _u64s(value: int | tuple[int, ...]) -> bytes:
    """msgpack of an unsigned integer, or an array of them, each in the 9-byte uint64 form."""
    if type(value) is int:
        return b"\xcf" + value.to_bytes(8, "big")
    n = len(value)
    return (bytes([0x90 | n]) if n < 16 else b"\xdc" + n.to_bytes(2, "big")) + \
        b"".join(b"\xcf" + v.to_bytes(8, "big") for v in value)


# Field kinds: how each field is checked and converted.
def _int(lo: int, hi: int):
    def check(name: str, v: Any) -> int:
        if type(v) is not int or not lo <= v <= hi:
            raise DecodeError(f"bad {name}", f"expected an integer in [{lo}, {hi}], got {v!r}")
        return v
    return check


_NUMBER = (int, float)  # exact types: a bool is not a number here


def _float(lo: float, hi: float):
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("bounds must be finite: lo <= v <= hi then also rejects NaN and infinities")

    def check(name: str, v: Any) -> float:
        if type(v) not in _NUMBER or not lo <= v <= hi:
            raise DecodeError(f"bad {name}", f"expected a finite number in [{lo}, {hi}], got {v!r}")
        return float(v)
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
    return check


def _ints(lo: int, hi: int, max_items: int):
    def check(name: str, v: Any) -> tuple[int, ...]:
        if type(v) not in (list, tuple) or len(v) > max_items or \
                not all(type(x) is int and lo <= x <= hi for x in v):
            raise DecodeError(f"bad {name}", f"expected a list of at most {max_items} integers in [{lo}, {hi}]")
        return tuple(v)
    return check


def _bool(name: str, v: Any) -> bool:
    if type(v) is not bool:
        raise DecodeError(f"bad {name}", f"expected true or false, got {v!r}")
    return v


def _str(max_len: int = MAX_ID_LEN):
    def check(name: str, v: Any) -> str:
        if type(v) is not str or len(v) > max_len:
            raise DecodeError(f"bad {name}", f"expected a string of at most {max_len} characters")
        return v
    return check


def _strs(max_items: int = 16):
    one = _str()

    def check(name: str, v: Any) -> tuple[str, ...]:
        if type(v) not in (list, tuple) or len(v) > max_items:
            raise DecodeError(f"bad {name}", f"expected a list of at most {max_items} strings")
        return tuple(one(name, x) for x in v)
    return check


def _map(name: str, v: Any) -> dict:
    if type(v) is not dict or not all(type(k) is str for k in v):
        raise DecodeError(f"bad {name}", "expected a map with string keys")
    return v


class Message:
    """Base: subclasses are frozen dataclasses with a ``SPEC`` of field checks."""

    SPEC: ClassVar[dict[str, Any]]

    def as_dict(self) -> dict:
        """The fields as plain values (tuples as lists): the wire body without its version."""
        # SPEC names the fields in their order (a test checks it): cheaper than fields() per call
        return {name: (list(v) if type(v := getattr(self, name)) is tuple else v) for name in self.SPEC}

    def encode(self) -> bytes:
        return msgpack.packb({"v": VERSION, **self.as_dict()}, use_bin_type=True)

    LATE: ClassVar[tuple[str, ...]] = ()  # fields of the send time: written last by ``encode_sent``

    def encode_sent(self, late: Callable[[int], dict[str, int | tuple[int, ...]]],
                    clock: Callable[[], int] = time.monotonic_ns) -> tuple[bytes, int]:
        """The payload, and the send time ``clock()`` read after everything else was packed: the
        ``LATE`` fields come from ``late(send time)`` (unsigned integers, or tuples of them) and go
        last, as fixed-width unsigned 64-bit integers, so packing them takes no measurable time.
        A round trip measured from such stamps is the link's and the receivers', not the time the
        sender spent building and packing."""
        body = {"v": VERSION, **self.as_dict()}
        for name in self.LATE:
            del body[name]
        head = msgpack.packb(body, use_bin_type=True)
        n = len(body) + len(self.LATE)
        fields = head[1:] if head[0] & 0xF0 == 0x80 else head[3:]  # past fixmap / map16's header
        header = bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big")
        sent_ns = clock()
        values = late(sent_ns)
        tail = b"".join(_late_key(name) + _u64s(values[name]) for name in self.LATE)
        return header + fields + tail, sent_ns

    @classmethod
    def try_decode(cls, payload: bytes):
        """The message, or None for a bad payload: for observers (status line, display) that
        drop bad input; a loop that must count rejections calls ``decode``."""
        try:
            return cls.decode(payload)
        except DecodeError:
            return None

    @classmethod
    def decode(cls, payload: bytes):
        if len(payload) > MAX_PAYLOAD:
            raise DecodeError("too large", f"{len(payload)} bytes")
        try:
            body = msgpack.unpackb(payload, raw=False, strict_map_key=True)
        except Exception as exc:  # msgpack raises several types for garbage
            raise DecodeError("not msgpack", type(exc).__name__) from None
        if type(body) is not dict:
            raise DecodeError("not a map")
        if type(body.get("v")) is not int or body["v"] != VERSION:  # 2.0 == 2 in Python: not on the wire
            raise DecodeError("bad version", repr(body.get("v")))
        keys = body.keys() - {"v"}
        if keys != cls.SPEC.keys():
            missing, extra = sorted(cls.SPEC.keys() - keys), sorted(map(str, keys - cls.SPEC.keys()))
            raise DecodeError("bad keys", f"missing {missing}, unexpected {extra}")
        return cls(**{name: check(name, body[name]) for name, check in cls.SPEC.items()})


@dataclass(frozen=True, slots=True)
class Command(Message):
    """master → slave, every second master cycle and on a change of the switches: the stick
    commands Y_m and the operator's switches."""

    seq: int
    master: str  # the sending master's id
    stamp_ns: int  # master's monotonic clock at send
    y_m: tuple[float, ...]  # non-dimensional stick command per axis, glove, swing, boom, arm
    enable: bool  # the deadman / enabling device
    estop: bool
    rtt_ms: float  # the round trip the master measured last (−1: not yet), for the slave's budget
    release: bool = False  # give up ownership of the machine (the valves stop)
    state_seq: int = -1  # the newest state the master had received when it sent this (−1: none)
    guard: bool = False  # ask the slave's grasp guard to hold closings the master has not seen

    LATE: ClassVar = ("stamp_ns",)
    SPEC: ClassVar = {"seq": _int(0, U63), "master": _str(), "stamp_ns": _int(0, U63),
                      "y_m": _floats(-1.0, 1.0), "enable": _bool, "estop": _bool, "rtt_ms": _float(-1.0, 1e7),
                      "release": _bool, "state_seq": _int(-1, U63), "guard": _bool}


@dataclass(frozen=True, slots=True)
class State(Message):
    """slave → master, every slave cycle: the machine as measured, and the echo of the command."""

    seq: int
    slave: str
    stamp_ns: int  # slave's monotonic clock at send
    cmd_seq: int  # the last applied command's seq (−1: none yet)
    cmd_stamp_ns: int  # its send stamp, echoed (0: none)
    cmd_rx_ns: int  # slave's monotonic clock when that command arrived (0: none)
    hold_ns: int  # how long the slave held it before this state: stamp_ns − cmd_rx_ns
    y_s_m: tuple[float, ...]  # piston displacement per axis
    ydot_s_mps: tuple[float, ...]  # piston velocity per axis (estimated)
    p_c_pa: tuple[float, ...]  # cap-side pressure per axis
    p_r_pa: tuple[float, ...]  # rod-side pressure per axis
    f_s_n: tuple[float, ...]  # driving force a_c·p_c − a_r·p_r per axis
    d_m: float  # fork-glove finger distance
    spool: tuple[float, ...]  # valve commands actually sent (0 = neutral)
    safety: str  # "running" or "stopped"
    faults: tuple[str, ...]  # why, when stopped
    owner: str = ""  # the master that owns the machine ("": none)
    cmd_master: str = ""  # the master whose command is echoed ("": none yet)
    guard_holding: bool = False  # the grasp guard holds the glove on a contact the master has not seen
    contact_d_m: float = -1.0  # d* of the contact the grasp guard has seen, from every cycle (−1: none)
    # The commands of ``cmd_master`` that arrived since the previous state (the newest RECENT,
    # oldest first, stale ones too) and how long before this state each arrived, µs: every
    # command's round trip, from the first state after it came (``common.latency.LinkMonitor``)
    recent_seqs: tuple[int, ...] = ()
    recent_holds_us: tuple[int, ...] = ()

    RECENT: ClassVar = 16
    LATE: ClassVar = ("stamp_ns", "hold_ns", "recent_holds_us")

    SPEC: ClassVar = {"seq": _int(0, U63), "slave": _str(), "stamp_ns": _int(0, U63),
                      "cmd_seq": _int(-1, U63), "cmd_stamp_ns": _int(0, U63), "cmd_rx_ns": _int(0, U63),
                      "hold_ns": _int(0, U63), "y_s_m": _floats(-10.0, 10.0), "ydot_s_mps": _floats(-100.0, 100.0),
                      "p_c_pa": _floats(0.0, 1e9), "p_r_pa": _floats(0.0, 1e9), "f_s_n": _floats(-1e7, 1e7),
                      "d_m": _float(-10.0, 10.0), "spool": _floats(-1.0, 1.0), "safety": _str(),
                      "faults": _strs(), "owner": _str(), "cmd_master": _str(),
                      "guard_holding": _bool, "contact_d_m": _float(-1.0, 10.0),
                      "recent_seqs": _ints(0, U63, RECENT), "recent_holds_us": _ints(0, U63, RECENT)}

    def __post_init__(self) -> None:
        if len(self.recent_seqs) != len(self.recent_holds_us):
            raise DecodeError("bad recent", "recent_seqs and recent_holds_us differ in length")


@dataclass(frozen=True, slots=True)
class Reaction(Message):
    """master → anyone, per state used: what the control law computed from it (display, replay)."""

    master: str
    mode: str  # the control law: conventional or improved
    state_seq: int  # the state this was computed from
    state_rx_ns: int  # master's monotonic clock when that state arrived (the law's time)
    y_m: float  # the glove stick command Y_m the law used
    gain: float  # T
    f_pre_n: float
    t_r: tuple[float, ...]  # reaction torque per axis, units of τ_0r
    k_tm: int
    object_class: str  # none, undetermined, soft, hard
    model_d_m: float = -1.0  # control mediated: the finger distance its local model predicts (−1: no model)

    SPEC: ClassVar = {"master": _str(), "mode": _str(), "state_seq": _int(0, U63), "state_rx_ns": _int(0, U63),
                      "y_m": _float(-1.0, 1.0), "gain": _float(0.0, 1.0), "f_pre_n": _float(-1e7, 1e7),
                      "t_r": _floats(-1.0, 1.0), "k_tm": _int(1, 1000), "object_class": _str(),
                      "model_d_m": _float(-1.0, 1.0)}


@dataclass(frozen=True, slots=True)
class Event(Message):
    """Either side, on every transition worth a log line: fail-safe trips, alarms, rejections."""

    source: str  # "<role>/<id>"
    stamp_ns: int
    kind: str  # e.g. "stopped", "running", "alarm", "rejected"
    reason: str
    cmd_seq: int
    rtt_ms: float  # the RTT at the time (−1: unknown)

    SPEC: ClassVar = {"source": _str(), "stamp_ns": _int(0, U63), "kind": _str(), "reason": _str(256),
                      "cmd_seq": _int(-1, U63), "rtt_ms": _float(-1.0, 1e7)}


@dataclass(frozen=True, slots=True)
class LatencyReport(Message):
    """Either side, twice a second: the link's statistics (fields in docs/protocol.md)."""

    side: str
    stamp_ns: int
    stats: dict

    SPEC: ClassVar = {"side": _str(), "stamp_ns": _int(0, U63), "stats": _map}


@dataclass(frozen=True, slots=True)
class EStop(Message):
    """Anyone → slave: an emergency stop from outside the master (a display's button)."""

    source: str
    stamp_ns: int
    engaged: bool  # true: stop and hold; false: released (the operator must still re-enable at centre)

    SPEC: ClassVar = {"source": _str(), "stamp_ns": _int(0, U63), "engaged": _bool}


@dataclass(frozen=True, slots=True)
class SimObject(Message):
    """To the simulated machine: the object to put between the open forks ("" takes it away)."""

    object: str

    SPEC: ClassVar = {"object": _str()}


@dataclass(frozen=True, slots=True)
class SimWorld(Message):
    """The simulated machine → anyone (the display): what is between the forks, and how far the
    object itself is squeezed (the forks' own give not included)."""

    object: str  # "" when nothing is
    compression_m: float

    SPEC: ClassVar = {"object": _str(), "compression_m": _float(0.0, 10.0)}


class RejectCounter:
    """Counts rejected payloads by reason; keeps the last detail for the log."""

    def __init__(self) -> None:
        self.by_reason: dict[str, int] = {}
        self.last: str = ""

    def count(self, error: DecodeError) -> None:
        self.by_reason[error.reason] = self.by_reason.get(error.reason, 0) + 1
        self.last = str(error)

    @property
    def total(self) -> int:
        return sum(self.by_reason.values())
