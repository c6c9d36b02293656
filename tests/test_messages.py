"""Wire messages: round trips, and every kind of bad payload rejected with a countable reason."""

import math

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.messages import VERSION, Command, DecodeError, Event, LatencyReport, RejectCounter, SimObject, State


def command(**kw):
    base = dict(seq=7, master="m1", stamp_ns=123, y_m=(0.5, -0.25, 0.0, 1.0), enable=True, estop=False, rtt_ms=0.4)
    base.update(kw)
    return Command(**base)


def state(**kw):
    four = (0.1, 0.2, 0.3, 0.4)
    base = dict(seq=1, slave="s", stamp_ns=10, cmd_seq=7, cmd_stamp_ns=123, cmd_rx_ns=9, hold_ns=1, y_s_m=four,
                ydot_s_mps=four, p_c_pa=(1e6,) * 4, p_r_pa=(2e6,) * 4, f_s_n=(-100.0,) * 4, d_m=0.5,
                spool=(0.0,) * 4, safety="running", faults=())
    base.update(kw)
    return State(**base)


def test_round_trips():
    for msg in (command(), state(), state(faults=("cmd_timeout", "sensor_timeout")), SimObject("foam"),
                Event("slave/s", 5, "stopped", "cmd_timeout", 7, 0.5), LatencyReport("master", 5, {"rtt_ms": {"n": 0}})):
        assert type(msg).decode(msg.encode()) == msg


def test_payload_is_a_plain_versioned_map():
    body = msgpack.unpackb(command().encode())
    assert body["v"] == VERSION and body["y_m"] == [0.5, -0.25, 0.0, 1.0] and body["master"] == "m1"


def _raw(**changes):
    body = msgpack.unpackb(command().encode())
    body.update(changes)
    return msgpack.packb(body)


@pytest.mark.parametrize("payload, reason", [
    (b"\xc1", "not msgpack"),
    (msgpack.packb([1, 2]), "not a map"),
    (_raw(v=1), "bad version"),
    (_raw(extra=1), "bad keys"),
    (msgpack.packb({"v": VERSION, "seq": 1}), "bad keys"),
    (_raw(v=2), "bad version"),  # version 2 had no state_seq or guard
    (_raw(state_seq=-2), "bad state_seq"),
    (_raw(guard=1), "bad guard"),
    (_raw(seq=-1), "bad seq"),
    (_raw(seq=True), "bad seq"),
    (_raw(seq=1.0), "bad seq"),
    (_raw(y_m=[0.0, 0.0, 0.0]), "bad y_m"),
    (_raw(y_m=[2.0, 0.0, 0.0, 0.0]), "bad y_m"),
    (_raw(y_m=[math.nan, 0.0, 0.0, 0.0]), "bad y_m"),
    (_raw(y_m=["0", 0.0, 0.0, 0.0]), "bad y_m"),
    (_raw(enable=1), "bad enable"),
    (_raw(master="x" * 65), "bad master"),
    (_raw(rtt_ms=math.inf), "bad rtt_ms"),
    (b"\x00" * 5000, "too large"),
])
def test_bad_payloads_are_rejected_with_a_reason(payload, reason):
    with pytest.raises(DecodeError) as info:
        Command.decode(payload)
    assert info.value.reason == reason


def test_reject_counter():
    counter = RejectCounter()
    for payload in (b"\xc1", b"\xc1", _raw(v=VERSION + 1)):
        try:
            Command.decode(payload)
        except DecodeError as exc:
            counter.count(exc)
    assert counter.by_reason == {"not msgpack": 2, "bad version": 1} and counter.total == 3


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_random_bytes_never_escape_as_another_error(data):
    for cls in (Command, State, Event, LatencyReport, SimObject):
        try:
            cls.decode(data)
        except DecodeError:
            pass


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(["v", "seq", "master", "stamp_ns", "y_m", "enable", "estop", "rtt_ms",
                                       "state_seq", "guard", "x"]),
                       st.one_of(st.integers(-2, 2**64 - 1), st.floats(), st.booleans(), st.text(max_size=70),
                                 st.lists(st.floats(), max_size=5)), max_size=9))
def test_random_maps_are_valid_commands_or_rejected(body):
    try:
        cmd = Command.decode(msgpack.packb(body))
    except DecodeError:
        return
    assert all(-1.0 <= y <= 1.0 and math.isfinite(y) for y in cmd.y_m) and cmd.seq >= 0


def test_try_decode_gives_the_message_or_none():
    assert Command.try_decode(command().encode()) == command()
    assert Command.try_decode(b"\xc1") is None and Command.try_decode(_raw(v=1)) is None


def test_every_message_spec_names_its_fields_in_order():
    import dataclasses

    from common.messages import Message

    def all_subclasses(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from all_subclasses(sub)

    kinds = [c for c in all_subclasses(Message) if dataclasses.is_dataclass(c)]
    assert len({c.__name__ for c in kinds}) >= 7
    for c in kinds:  # as_dict walks SPEC: a field missing from it would not go on the wire
        assert [f.name for f in dataclasses.fields(c)] == list(c.SPEC), c.__name__


def test_the_send_fields_are_read_from_the_clock_after_packing_and_go_last():
    """encode_sent: the same message on the wire, its send-time fields from one clock reading
    taken once the rest was packed, last, each in the fixed 9-byte uint64 form."""
    packed_before_clock = []

    def clock():
        packed_before_clock.append(True)
        return 123_456_789_000

    s = State(seq=7, slave="s", stamp_ns=1, cmd_seq=3, cmd_stamp_ns=2, cmd_rx_ns=100, hold_ns=0, y_s_m=(0.1,) * 4,
              ydot_s_mps=(0.0,) * 4, p_c_pa=(1e6,) * 4, p_r_pa=(2e6,) * 4, f_s_n=(5.0,) * 4, d_m=0.3,
              spool=(0.0,) * 4, safety="running", faults=(), recent_seqs=(2, 3), recent_holds_us=(0, 0))
    payload, sent_ns = s.encode_sent(lambda t: {"stamp_ns": t, "hold_ns": t - 100, "recent_holds_us": (5, 4)}, clock)
    assert sent_ns == 123_456_789_000 and packed_before_clock == [True]
    got = State.decode(payload)
    assert got.stamp_ns == sent_ns and got.hold_ns == sent_ns - 100 and got.recent_holds_us == (5, 4)
    assert got.recent_seqs == (2, 3) and got.y_s_m == s.y_s_m and got.seq == 7
    body = msgpack.unpackb(payload, raw=False)
    assert list(body)[-3:] == ["stamp_ns", "hold_ns", "recent_holds_us"] and body.keys() == {"v", *State.SPEC}
    assert payload.endswith(b"\xcf" + (5).to_bytes(8, "big") + b"\xcf" + (4).to_bytes(8, "big"))
    c = Command(seq=1, master="m", stamp_ns=0, y_m=(0.0,) * 4, enable=True, estop=False, rtt_ms=-1.0)
    payload, sent_ns = c.encode_sent(lambda t: {"stamp_ns": t}, lambda: 42)
    assert Command.decode(payload) == Command(seq=1, master="m", stamp_ns=42, y_m=(0.0,) * 4, enable=True,
                                              estop=False, rtt_ms=-1.0)


_VALUES = st.one_of(st.integers(-2, 2**64 - 1), st.floats(), st.booleans(), st.text(max_size=70),
                    st.lists(st.one_of(st.floats(), st.integers(-2, 2**63), st.text(max_size=3)), max_size=17),
                    st.dictionaries(st.text(max_size=3), st.integers(-2**63, 2**64 - 1), max_size=2))


def _agree(cls, body):
    payload = msgpack.packb(body)
    try:
        slow = cls.checked(payload)
    except DecodeError:
        slow = None
    try:
        fast = cls.decode(payload)
    except DecodeError:
        fast = None
    assert fast == slow, (body, fast, slow)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_msgspec_and_the_python_checks_accept_the_same_payloads(data):
    """decode (msgspec's C validation) and checked (the Python checks, which name the reasons)
    accept the same maps and give the same messages: valid ones with one field replaced, or
    dropped, or one added."""
    for cls, valid in ((Command, command()), (State, state(recent_seqs=(1, 2), recent_holds_us=(3, 4))),
                       (LatencyReport, LatencyReport("master", 5, {"rtt_ms": {"n": 0}})), (SimObject, SimObject("foam"))):
        body = msgpack.unpackb(valid.encode())
        name = data.draw(st.sampled_from(sorted(body) + ["extra"]))
        if data.draw(st.booleans()) and name in body:
            del body[name]
        else:
            body[name] = data.draw(_VALUES)
        _agree(cls, body)
        _agree(cls, msgpack.unpackb(valid.encode()))  # and the valid one itself
