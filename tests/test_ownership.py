"""Exclusive control: the slave's ownership state machine, and through SlaveCore."""

from common.messages import Command, State
from slave.devices import devices_for
from slave.core import SlaveConfig, SlaveCore
from slave.ownership import Ownership

MS = 1_000_000


def cmd(master, seq, y=0.0, enable=True, release=False):
    return Command(seq=seq, master=master, stamp_ns=seq, y_m=(y, 0.0, 0.0, 0.0), enable=enable, estop=False,
                   rtt_ms=0.5, release=release)


def test_free_machine_admits_anyone_and_grants_the_first_centred_enable():
    own = Ownership()
    assert own.admit(0, cmd("b", 1, y=0.5)) == (True, False) and own.owner is None  # off-centre
    assert own.admit(0, cmd("c", 1, enable=False)) == (True, False) and own.owner is None
    assert own.admit(0, cmd("a", 1)) == (True, False)
    assert own.owner == "a" and own.notices[-1].reason == "granted to a"
    assert own.admit(0, cmd("b", 2)) == (False, False)


def test_other_masters_are_refused_and_reported_at_a_bounded_rate():
    own = Ownership(notice_interval_s=1.0)
    own.admit(0, cmd("a", 1))
    own.notices.clear()
    for k in range(100):  # 100 refused commands over 0.99 s
        assert own.admit(k * 10 * MS, cmd("b", k + 1)) == (False, False)
    assert own.refused == 100 and len(own.notices) == 1 and own.notices[0].kind == "refused"
    own.admit(1000 * MS, cmd("b", 101))
    assert len(own.notices) == 2 and "(100 refused)" in own.notices[1].reason
    assert own.admit(1000 * MS, cmd("a", 5)) == (True, False)  # the owner still drives


def test_release_frees_and_stops():
    own = Ownership()
    own.admit(0, cmd("a", 1))
    assert own.admit(1, cmd("a", 2, enable=False, release=True)) == (False, True)
    assert own.owner is None and own.notices[-1].reason == "free: released by a"


def test_lost_and_timeout_free_the_owner_only():
    own = Ownership(timeout_s=1.0)
    own.admit(0, cmd("a", 1))
    assert not own.lost("b") and own.owner == "a"
    assert own.lost("a") and own.owner is None
    own.admit(0, cmd("b", 1))
    assert not own.expire(1000 * MS)
    assert own.expire(1001 * MS) and own.owner is None and "timed out" in own.notices[-1].reason


def test_takeover_needs_configuration_and_a_centred_enable():
    own = Ownership(takeover_by=("boss",))
    own.admit(0, cmd("a", 1))
    assert own.admit(1, cmd("boss", 1, y=0.5)) == (False, False)  # off-centre: refused
    assert own.admit(2, cmd("boss", 2)) == (True, True)
    assert own.owner == "boss" and "taken over by boss from a" in own.notices[-2].reason + own.notices[-1].reason
    assert Ownership().admit(0, cmd("x", 1)) == (True, False)


class Clock:
    def __init__(self):
        self.ns = 0


def _fed(core, clock):
    """Sensor frames so that only ownership decides."""
    devices = core.devices
    for frame_id, data, _ in (devices.sensor_frames((0.1,) * 4, (1e6,) * 4, (1e6,) * 4)
                              + devices.status_frames(["active"] * 4, (0.0,) * 4, 0)):
        core.on_frame(clock.ns, frame_id, data, clock.ns * 1e-9)


def test_core_grants_the_first_centred_enable_and_refuses_the_second_master():
    core, clock = SlaveCore(SlaveConfig(), devices_for(None)), Clock()
    for k in range(1, 4):
        clock.ns = k * 5 * MS
        _fed(core, clock)
        core.on_commands([(cmd("a", 100 + k).encode(), clock.ns), (cmd("b", k, y=0.8).encode(), clock.ns)])
        core.step(clock.ns, 0.005)
    assert core.owner == "a" and core.latch.state == "running"
    assert core.state(clock.ns).owner == "a"
    for k in range(4, 10):  # b drives hard, a holds still: the valves follow a
        clock.ns = k * 5 * MS
        _fed(core, clock)
        core.on_commands([(cmd("b", k, y=0.8).encode(), clock.ns), (cmd("a", 100 + k).encode(), clock.ns)])
        spools, _ = core.step(clock.ns, 0.005)
        assert abs(spools[0]) < 0.05
    assert core.ownership.refused >= 6
    # a releases: the valves stop, and b (its own low sequence numbers) gets the machine at centre
    clock.ns += 5 * MS
    core.on_commands([(cmd("a", 200, enable=False, release=True).encode(), clock.ns)])
    assert core.step(clock.ns, 0.005)[1].state == "stopped" and core.owner is None
    for k in range(10, 13):
        clock.ns += 5 * MS
        _fed(core, clock)
        core.on_commands([(cmd("b", k).encode(), clock.ns)])
        core.step(clock.ns, 0.005)
    assert core.owner == "b" and core.latch.state == "running"


def test_a_state_lists_the_arrivals_of_the_echoed_masters_recent_commands_only():
    """Each state tells the master when the commands since the previous state came (stale ones too),
    for its round trip per command; another master's commands, numbered in their own stream, are
    not listed."""
    core = SlaveCore(SlaveConfig(), devices_for(None))
    core.on_command(10 * MS, cmd("a", 1).encode())
    core.on_command(11 * MS, cmd("b", 1).encode())  # refused: a owns the machine
    core.on_command(14 * MS, cmd("a", 3).encode())
    core.on_command(15 * MS, cmd("a", 2).encode())  # overtaken: stale, but it arrived
    state = core.state(16 * MS)
    assert state.cmd_master == "a" and state.cmd_seq == 3
    assert state.recent_seqs == (1, 3, 2) and state.recent_holds_us == (6000, 2000, 1000)
    core.on_command(18 * MS, cmd("a", 4).encode())
    assert core.state(19 * MS).recent_seqs == (4,)  # the next state lists only what came since
    core.on_command(20 * MS, cmd("a", 5).encode())
    core.owner_gone("a")  # a restarted "a" numbers afresh: its old arrivals are forgotten
    assert core.state(21 * MS).recent_seqs == ()


def test_the_published_state_holds_run_to_its_send():
    """encode_state stamps the state once it is packed: its hold and its arrivals' holds are
    measured to that stamp, not to when the state was built."""
    core = SlaveCore(SlaveConfig(), devices_for(None))
    core.on_command(10 * MS, cmd("a", 1).encode())
    core.on_command(14 * MS, cmd("a", 2).encode())
    readings = iter([16 * MS, 17 * MS])  # built at 16 ms, sent at 17
    state, payload = core.encode_state(lambda: next(readings))
    sent = State.decode(payload)
    assert state.stamp_ns == 16 * MS and sent.stamp_ns == 17 * MS
    assert sent.hold_ns == 3 * MS and sent.recent_seqs == (1, 2) and sent.recent_holds_us == (7000, 3000)
