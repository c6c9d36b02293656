"""Wire messages: versioned msgpack maps, validated on decode (see docs/protocol.md).

Every message is a msgpack map with string keys and ``"v": 6``. Decoding checks the version, the
exact key set, every type (an int is not a bool), list lengths, that numbers are finite and within
range; anything else raises ``DecodeError`` with a short reason, which the receiving loop counts
and logs and then ignores. A bad payload never crashes a loop and never moves a valve.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Annotated, Any, Callable, ClassVar

import msgpack
import msgspec

from common.wire import (MAX_ID_LEN, MAX_PAYLOAD, N_AXES, U63, DecodeError, _bool, _float, _floats, _int, _ints,
                         _map, _str, _strs, key, map_of, u64s)

VERSION = 6
_V = key("v") + msgpack.packb(VERSION)  # the version entry, first in every map
_ENCODER = msgspec.msgpack.Encoder()


class Message:
    """Base: subclasses are frozen dataclasses with a ``SPEC`` of field checks."""

    SPEC: ClassVar[dict[str, Any]]

    def as_dict(self) -> dict:
        """The fields as plain values (tuples as lists): the wire body without its version."""
        # SPEC names the fields in their order (a test checks it): cheaper than fields() per call
        return {name: (list(v) if type(v := getattr(self, name)) is tuple else v) for name in self.SPEC}

    def encode(self) -> bytes:
        return map_of(_ENCODER.encode(self), len(self.SPEC), _V, 1)  # msgspec packs the fields in their order

    LATE: ClassVar[tuple[str, ...]] = ()  # fields of the send time: written last by ``encode_sent``

    def encode_sent(self, late: Callable[[int], dict[str, int | tuple[int, ...]]],
                    clock: Callable[[], int] = time.monotonic_ns) -> tuple[bytes, int]:
        """The payload, and the send time ``clock()`` read after everything else was packed: the
        ``LATE`` fields come from ``late(send time)`` (unsigned integers, or tuples of them) and go
        last, as fixed-width unsigned 64-bit integers, so packing them takes no measurable time.
        A round trip measured from such stamps is the link's and the receivers', not the time the
        sender spent building and packing."""
        body = msgspec.to_builtins(self)
        for name in self.LATE:
            del body[name]
        fields = _ENCODER.encode(body)
        sent_ns = clock()
        values = late(sent_ns)
        tail = b"".join(key(name) + u64s(values[name]) for name in self.LATE)
        return map_of(fields, len(body), _V, 1, tail, len(self.LATE)), sent_ns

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
        """Through msgspec: the wire type checks every field and the exact key set, then the
        message is decoded into its own class; a payload refused goes to ``checked`` for its reason."""
        if len(payload) > MAX_PAYLOAD:
            raise DecodeError("too large", f"{len(payload)} bytes")
        strict, typed = _decoders(cls)
        try:
            strict.decode(payload)
            return typed.decode(payload)
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            cls.checked(payload)  # raises with the reason
            raise DecodeError("refused", str(exc)) from None  # (the two validators disagree: a bug)

    @classmethod
    def checked(cls, payload: bytes):
        """The Python checks: the message, or DecodeError naming what is wrong."""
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


@functools.cache
def _decoders(cls: type) -> tuple[msgspec.msgpack.Decoder, msgspec.msgpack.Decoder]:
    """A message class's two msgspec decoders: its wire type (every key required, none other, each
    field's kind), and the class itself (msgspec sets the fields and calls ``__post_init__``)."""
    fields = [("v", Annotated[int, msgspec.Meta(ge=VERSION, le=VERSION)]),
              *((name, kind.wire) for name, kind in cls.SPEC.items())]
    wire = msgspec.defstruct(f"{cls.__name__}Wire", fields, forbid_unknown_fields=True)
    return msgspec.msgpack.Decoder(wire), msgspec.msgpack.Decoder(cls)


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
