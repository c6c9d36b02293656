"""The fail-safe state machines in fake time: every trigger, the latch, re-enable only at centre."""

import pytest

from common.messages import Command
from master.safety import OperatorLatch
from slave.devices import devices_for
from slave.core import SlaveConfig, SlaveCore
from slave.safety import RUNNING, STOPPED, SafetyLatch

MS = 1_000_000
DEVICES = devices_for(None)  # teleforce's own profile
DRIVERS_ACTIVE = (["active"] * 4, (0.0,) * 4, 0)


def cmd(seq, y=0.0, enable=True, estop=False, rtt_ms=0.5, master="m"):
    return Command(seq=seq, master=master, stamp_ns=seq, y_m=(y, 0.0, 0.0, 0.0), enable=enable, estop=estop,
                   rtt_ms=rtt_ms)


class TestLatch:
    def test_starts_stopped_and_needs_a_centred_enabled_command(self):
        latch = SafetyLatch()
        assert latch.state == STOPPED
        assert latch.update((), cmd(1, y=0.5), 1) is None  # off-centre: no
        assert latch.update((), cmd(2, enable=False), 2) is None
        assert latch.update((), cmd(3, estop=True), 3) is None
        t = latch.update((), cmd(4, y=0.05), 4)  # inside the neutral band
        assert t is not None and t.state == RUNNING and latch.state == RUNNING

    def test_any_fault_stops_and_latches_until_re_enable_at_centre(self):
        latch = SafetyLatch()
        latch.update((), cmd(1), 1)
        t = latch.update(("cmd_timeout",), cmd(1), 1)
        assert t.state == STOPPED and t.reasons == ("cmd_timeout",)
        assert latch.update((), cmd(1), 1) is None  # the same (old) command cannot clear it
        assert latch.faults == ("cmd_timeout", "awaiting re-enable at centre")
        assert latch.update((), cmd(2, y=0.6), 2) is None  # the stick held off-centre when the link returns
        assert latch.state == STOPPED
        assert latch.update((), cmd(3, y=0.0), 3).state == RUNNING

    def test_stopped_from_running_is_a_fault_stop_after_a_run_not_the_start(self):
        latch = SafetyLatch()
        latch.update(("cmd_timeout",), None, -1)
        assert not latch.stopped_from_running  # the start's latch, never run
        latch.update((), cmd(1), 1)
        assert latch.state == RUNNING and not latch.stopped_from_running
        latch.update(("cmd_timeout",), cmd(1), 1)
        assert latch.stopped_from_running
        latch.update((), cmd(2), 2)
        assert latch.state == RUNNING and not latch.stopped_from_running

    def test_edge_fault(self):
        latch = SafetyLatch()
        latch.update((), cmd(1), 1)
        latch.trigger("owner_lost")
        assert latch.update((), cmd(2), 2).reasons == ("owner_lost",)

    def test_reasons_accumulate_while_stopped(self):
        latch = SafetyLatch()
        latch.update((), cmd(1), 1)
        latch.update(("estop",), cmd(2, estop=True), 2)
        latch.update(("estop", "sensor_timeout"), cmd(3, estop=True), 3)
        assert latch.faults == ("estop", "sensor_timeout")


def sensors(core, now_ns, stroke=0.1, p=1e6, drivers=True):
    """The machine's CAN devices report: the sensor modules, and (``drivers``) the valve drivers."""
    for frame_id, data, _ in DEVICES.sensor_frames([stroke] * 4, [p] * 4, [p] * 4):
        core.on_frame(now_ns, frame_id, data, now_ns * 1e-9)
    if drivers:
        for frame_id, data, _ in DEVICES.status_frames(*DRIVERS_ACTIVE):
            core.on_frame(now_ns, frame_id, data, now_ns * 1e-9)


def running_core(**cfg):
    core = SlaveCore(SlaveConfig(**cfg), DEVICES)
    sensors(core, 0)
    core.on_command(0, cmd(1).encode())
    spools, t = core.step(1 * MS, 0.005)
    assert t.state == RUNNING
    return core


class TestSlaveCore:
    def test_each_level_fault_stops(self):
        cases = {
            "cmd_timeout": lambda c: None,
            "estop": lambda c: c.on_command(101 * MS, cmd(2, estop=True).encode()),
            "enable_released": lambda c: c.on_command(101 * MS, cmd(2, enable=False).encode()),
            "rtt_budget": lambda c: c.on_command(101 * MS, cmd(2, rtt_ms=400.0).encode()),
        }
        for reason, act in cases.items():
            core = running_core()
            sensors(core, 100 * MS)
            act(core)
            spools, t = core.step(102 * MS, 0.005)
            assert t is not None and reason in t.reasons and spools == (0.0,) * 4, reason

    def test_sensor_timeout_and_range(self):
        core = running_core()
        for frame_id, data, _ in DEVICES.status_frames(*DRIVERS_ACTIVE):
            core.on_frame(60 * MS, frame_id, data, 0.06)  # the valve drivers still report
        core.on_command(60 * MS, cmd(2, y=0.5).encode())
        _, t = core.step(60 * MS, 0.005)  # sensors last seen at 0: 60 ms ago
        assert t.reasons == ("sensor_timeout",)
        core = running_core()
        sensors(core, 10 * MS, stroke=0.6)  # beyond every stroke
        _, t = core.step(11 * MS, 0.005)
        assert t.reasons == ("sensor_range",)

    def test_silent_valve_drivers_stop_the_machine(self):
        core = running_core()
        sensors(core, 60 * MS, drivers=False)  # the sensors report, the valve drivers do not
        core.on_command(60 * MS, cmd(2, y=0.5).encode())
        spools, t = core.step(60 * MS, 0.005)  # their last status: 60 ms ago
        assert t.reasons == ("valve_driver_silent",) and spools == (0.0,) * 4

    def test_owner_lost(self):
        core = running_core()
        assert core.owner == "m"
        core.owner_gone("someone-else")
        sensors(core, 5 * MS)
        core.on_command(5 * MS, cmd(2).encode())
        assert core.step(6 * MS, 0.005)[1] is None
        core.owner_gone("m")
        _, t = core.step(7 * MS, 0.005)
        assert t.reasons == ("owner_lost",) and core.owner is None

    def test_stale_commands_are_never_applied(self):
        core = running_core()
        core.on_command(2 * MS, cmd(5, y=0.3).encode())
        core.on_command(3 * MS, cmd(4, y=-1.0).encode())  # older seq
        core.on_command(3 * MS, cmd(5, y=-1.0).encode())  # replayed seq
        assert core.cmd.y_m[0] == 0.3 and core.rejected.by_reason == {"stale seq": 2}

    def test_swing_ramps_when_configured(self):
        core = running_core(swing_ramp_s=0.1)
        sensors(core, 2 * MS)
        core.on_command(2 * MS, Command(seq=2, master="m", stamp_ns=2, y_m=(0.0, 0.8, 0.0, 0.0), enable=True,
                                        estop=False, rtt_ms=0.5).encode())
        spools, _ = core.step(3 * MS, 0.005)
        assert spools[1] > 0.5
        sensors(core, 4 * MS)
        core.on_command(4 * MS, cmd(3, estop=True).encode())
        stop, _ = core.step(4 * MS, 0.005)
        assert stop[1] == pytest.approx(spools[1]) and stop[0] == 0.0
        sensors(core, 54 * MS)
        half, _ = core.step(54 * MS, 0.005)
        assert half[1] == pytest.approx(spools[1] * 0.5, rel=1e-6)
        sensors(core, 104 * MS)
        assert core.step(104 * MS, 0.005)[0][1] == 0.0

    def test_ramp_is_at_most_200_ms(self):
        from common.config import ConfigError

        with pytest.raises(ConfigError):
            SlaveConfig(swing_ramp_s=0.3)

    def test_the_lengthened_command_timeout_stays_within_the_owner_timeout(self):
        from common.config import ConfigError

        with pytest.raises(ConfigError, match="owner_timeout_s"):  # the owner freed first would stop it anyway
            SlaveConfig(owner_timeout_s=0.5, cmd_timeout_max_s=1.0)
        with pytest.raises(ConfigError, match="cmd_blind_run_s"):
            SlaveConfig(cmd_timeout_s=0.2, cmd_blind_run_s=0.1)
        assert SlaveConfig(owner_timeout_s=0.5, cmd_timeout_max_s=0.5).cmd_timeout.max_s == 0.5

    def test_a_long_silence_allowed_stops_once_the_machine_moved_its_blind_run(self):
        """The blind run counts the applied command's own speed: in a gap a long link lets the
        timeout allow (0.906 s: three round trips of 302 ms), a machine driven at nearly full stick
        (0.98) stops once it has moved 0.5 s' worth, after 0.51 s, one driven at a fifth rides it
        out until the timeout."""
        for y, stop_ms in ((0.98, 520), (0.2, 915)):
            core = SlaveCore(SlaveConfig(rtt_stop_budget_ms=1000.0), DEVICES)
            sensors(core, 0)
            core.on_command(0, cmd(1, rtt_ms=302.0).encode())
            assert core.step(0, 0.005)[1].state == RUNNING
            core.on_command(5 * MS, cmd(2, y=y, rtt_ms=302.0).encode())
            assert core.cmd_timeout.timeout_s == pytest.approx(0.906)
            stopped = None
            for k in range(2, 200):
                sensors(core, k * 5 * MS)
                _, t = core.step(k * 5 * MS, 0.005)
                if t is not None and stopped is None:
                    stopped = (k * 5, t.reasons)
            assert stopped == (stop_ms, ("cmd_timeout",)), (y, stopped)

    def test_after_a_stop_the_gaps_teach_the_command_timeout_nothing_until_the_machine_runs_again(self):
        """A fault's aftermath (a lossy link's bursts after the stop) must not lengthen the timeout
        that detects the next fault; once the machine runs again its gaps teach as before."""
        core = running_core()
        seq, now = 1, 1 * MS

        def at(t_ms, y=0.0):
            nonlocal seq
            for k in range(now // (5 * MS) + 1, t_ms // 5 + 1):  # the cycles in between, sensors fresh
                sensors(core, k * 5 * MS)
                core.step(k * 5 * MS, 0.005)
            seq += 1
            core.on_command(t_ms * MS, cmd(seq, y=y).encode())
            return t_ms * MS

        now = at(10)
        for k in range(10):
            now = at(20 + 10 * k)  # a clean stream
        assert core.latch.state == RUNNING and core.cmd_timeout.timeout_s == 0.1
        now = at(300, y=0.5)  # 185 ms of silence: stopped (the stick now held out)
        assert core.latch.state != RUNNING and "cmd_timeout" in core.faults
        for k in range(1, 4):
            now = at(300 + 90 * k, y=0.5)  # gaps the timeout allows, while stopped: not taught
        assert core.latch.state != RUNNING and core.cmd_timeout.timeout_s == 0.1
        now = at(580)
        now = at(585)  # centred and enabled: running again
        sensors(core, 590 * MS)
        core.step(590 * MS, 0.005)
        assert core.latch.state == RUNNING
        now = at(675)  # a 90 ms gap while running: taught
        assert core.cmd_timeout.timeout_s == pytest.approx(0.18)


    def test_commands_taken_just_after_the_slaves_own_stall_teach_the_command_timeout_nothing(self):
        """Held off the CPU (a host freeze, the GIL), the slave stamps the commands that waited
        meanwhile late, in a burst: that gap is its own, not the link's."""
        for stall, expected in ((True, 0.1), (False, 0.18)):
            core = SlaveCore(SlaveConfig(), DEVICES)
            sensors(core, 0)
            for k in range(4):  # before the first enable the gaps teach too
                core.on_command(k * 10 * MS, cmd(k + 1, y=0.5).encode())
                core.step(k * 10 * MS + MS, 0.005)
            if stall:
                core.stalled(0.1)
            sensors(core, 120 * MS)
            core.on_command(120 * MS, cmd(5, y=0.5).encode())  # a 90 ms gap, which 0.1 s allows
            core.step(121 * MS, 0.005)
            assert core.cmd_timeout.timeout_s == pytest.approx(expected), stall

class TestOperatorLatch:
    def test_stale_state_drops_enable_until_pressed_again(self):
        latch = OperatorLatch()
        assert latch.update(True, False, state_fresh=True).enable is False  # held from before: not a press
        latch.update(False, False, True)
        assert latch.update(True, False, True).enable is True  # pressed with the link up
        assert latch.update(True, False, state_fresh=False).enable is False
        assert latch.update(True, False, state_fresh=True).enable is False  # still held: stays dropped
        latch.update(False, False, True)
        assert latch.update(True, False, True).enable is True

    def test_estop_latches_until_released_and_re_enabled(self):
        latch = OperatorLatch()
        latch.update(False, False, True)
        latch.update(True, False, True)
        s = latch.update(True, True, True)
        assert s.estop and not s.enable
        assert latch.update(True, False, True).estop  # released, but not re-enabled
        latch.update(False, False, True)
        s = latch.update(True, False, True)
        assert not s.estop and s.enable
        assert [k for k, _ in latch.events] == ["clear", "estop", "clear"]


def test_latency_policy_levels_actions_and_hysteresis():
    from master.latency_policy import LatencyPolicy

    p = LatencyPolicy()
    assert [p.update(r) for r in (10, 120, 160, 210, 260)] == ["ok", "warn", "guard", "degrade", "stop"]
    assert p.stop and p.update(240) == "stop"  # within 10 % of the stop threshold: stays
    assert p.update(200) == "degrade" and p.scale == 0.5 and p.guard and not p.stop
    assert p.update(185) == "degrade" and p.update(170) == "guard" and p.scale == 1.0 and p.guard
    assert p.update(140) == "guard" and p.update(130) == "warn" and not p.guard
    assert p.update(-1.0) == "warn"  # unknown RTT keeps the level
    assert p.update(50) == "ok"


def test_latency_policy_meets_a_rising_round_trip_ahead_of_it():
    from master.latency_policy import LatencyPolicy, LatencyPolicyConfig

    rising, steady = LatencyPolicy(), LatencyPolicy(LatencyPolicyConfig(trend_horizon_s=0.0))
    for k in range(21):  # 50 → 150 ms over a second: 100 ms/s
        t = 0.05 * k
        level, plain = rising.update(50.0 + 100.0 * t, t), steady.update(50.0 + 100.0 * t, t)
        if k == 10:  # 100 ms measured, 150 ahead
            assert (plain, level) == ("warn", "guard")
    assert rising.level == "degrade" and steady.level == "guard"  # 150 measured, 200 ahead
    for k in range(60):  # steady at 150 ms for 3 s: the trend fades out of the window
        rising.update(150.0, 1.05 + 0.05 * k)
    assert rising.level == "guard" and abs(rising.slope_ms_per_s()) < 1e-9
