"""The master's cycle without I/O: when a command goes out."""

import pytest

from master.core import MasterConfig, MasterCore
from master.operator import OperatorInput

CENTRE = (0.0,) * 4


def test_a_command_every_second_cycle_and_at_once_on_a_switch_change():
    core = MasterCore(MasterConfig(command_every=2))
    held = OperatorInput(CENTRE, enable=True, estop=False)
    due = [core.command_due(held) for _ in range(6)]
    assert due == [True, False, True, False, True, False]  # the first at once, then every second
    assert core.command_due(OperatorInput(CENTRE, enable=False, estop=False))  # enable released: now
    assert core.command_due(OperatorInput(CENTRE, enable=False, estop=True))  # e-stop pressed: now
    assert not core.command_due(OperatorInput(CENTRE, enable=False, estop=True))
    assert core.command_due(OperatorInput(CENTRE, enable=False, estop=True))


def test_every_cycle_when_asked_and_a_bad_setting_refused():
    core = MasterCore(MasterConfig(command_every=1))
    held = OperatorInput(CENTRE, enable=True, estop=False)
    assert all(core.command_due(held) for _ in range(5))
    with pytest.raises(ValueError, match="command_every"):
        MasterConfig(command_every=0)


def _state(seq, f_s_n, ydot=(0.0,) * 4, y_s=(0.0, 0.125, 0.175, 0.15)):
    from common.messages import State

    return State(seq=seq, slave="slave", stamp_ns=seq * 5_000_000, cmd_seq=-1, cmd_stamp_ns=0, cmd_rx_ns=0, hold_ns=0,
                 y_s_m=y_s, ydot_s_mps=ydot, p_c_pa=(0.0,) * 4, p_r_pa=(0.0,) * 4, f_s_n=f_s_n, d_m=0.7,
                 spool=(0.0,) * 4, safety="running", faults=(), owner="master", cmd_master="master",
                 guard_holding=False).encode()


def test_the_other_axes_react_only_once_their_law_is_on_and_gravity_is_taken_off():
    from dataclasses import replace

    from common.axes import ARM, BOOM, SWING
    from common.kinematics import BoomArm, gravity_basis
    from common.law_config import AxisLaw, ControlLawConfig, FPreCurve

    curve = FPreCurve(expand_n=(0.0, 0.0, 1000.0), contract_n=(0.0, 0.0, -1000.0))
    linkage = BoomArm()
    boom = AxisLaw(enabled=True, f_pre=curve, f_e_max_n=26e3, f_c_max_n=-17e3, q_boom_kgm=200.0, q_arm_kgm=36.0)
    law = replace(ControlLawConfig(), boom=boom, linkage=linkage)
    pose = (0.0, 0.125, 0.175, 0.15)
    b = gravity_basis(linkage, BOOM, pose[BOOM], pose[ARM])
    weight = 200.0 * b[0] + 36.0 * b[1]  # what the boom holds up in this pose
    assert weight > 3000.0
    core = MasterCore(MasterConfig(law=law))
    assert set(core.axis_reactions) == {BOOM}
    stick = (0.0, 0.5, 0.0, 0.5)
    core.on_state(1, _state(1, (0.0, 5000.0, weight + 500.0, 5000.0), y_s=pose))  # holding its own weight
    core.react_axes(stick)
    assert core.t_r[BOOM] == 0.0 and core.t_r[SWING] == 0.0 and core.t_r[ARM] == 0.0  # swing, arm: off
    core.on_state(2, _state(2, (0.0, 5000.0, weight + 4000.0, 5000.0), y_s=pose))  # pressing on the ground
    core.react_axes(stick)
    assert core.t_r[BOOM] > 0.0 and core.axis_samples[BOOM].k_tm == 1


def test_the_pose_reading_moves_the_threshold_instead_of_f_s():
    """gravity = "pose": f_s reaches Eq. 3 as measured and the threshold is f_pre(ẏ) + gravity(pose);
    at the same state the compensated reading sees f_s − gravity against f_pre(ẏ)."""
    from dataclasses import replace

    from common.axes import ARM, BOOM
    from common.kinematics import BoomArm, gravity_basis
    from common.law_config import AxisLaw, ControlLawConfig, FPreCurve

    curve = FPreCurve(expand_n=(0.0, 0.0, 1000.0), contract_n=(0.0, 0.0, -1000.0))
    pose = (0.0, 0.125, 0.175, 0.15)
    b = gravity_basis(BoomArm(), BOOM, pose[BOOM], pose[ARM])
    weight = 200.0 * b[0] + 36.0 * b[1]
    samples = {}
    for reading in ("compensated", "pose"):
        boom = AxisLaw(enabled=True, f_pre=curve, f_e_max_n=26e3, f_c_max_n=-17e3, gravity=reading,
                       q_boom_kgm=200.0, q_arm_kgm=36.0)
        law = replace(ControlLawConfig(), boom=boom, linkage=BoomArm())
        assert law.threshold_shift_n(BOOM, pose) == pytest.approx(weight if reading == "pose" else 0.0)
        core = MasterCore(MasterConfig(law=law))
        core.on_state(1, _state(1, (0.0, 0.0, weight + 4000.0, 0.0), y_s=pose))
        core.react_axes((0.0, 0.0, 0.5, 0.0))
        samples[reading] = core.axis_samples[BOOM]
    assert samples["compensated"].f_pre_n == pytest.approx(1000.0)
    assert samples["pose"].f_pre_n == pytest.approx(1000.0 + weight)
    # Eq. 3: the same 3 kN excess, over the room left to the force limit above each threshold
    assert samples["compensated"].gain == pytest.approx(3000.0 / (26e3 - 1000.0))
    assert samples["pose"].gain == pytest.approx(3000.0 / (26e3 - 1000.0 - weight))


def test_a_restarted_slaves_states_are_taken_once_its_liveliness_went():
    core = MasterCore(MasterConfig())
    assert core.on_state(1, _state(500, (0.0,) * 4)) and core.on_state(2, _state(501, (0.0,) * 4))
    assert core.on_state(3, _state(499, (0.0,) * 4)) is None  # older than the newest: refused
    core.slave_gone()
    assert core.on_state(4, _state(1, (0.0,) * 4)) is not None and core.on_state(5, _state(3, (0.0,) * 4))
    states = core.link.states.summary()
    assert states["restarts"] == 1 and states["lost"] == 1 and states["received"] == 5  # 2 never came


def test_enable_drops_on_a_silent_state_stream_after_its_timeout_which_a_jittery_one_lengthens():
    """On a clean link enable drops 100 ms after the last state; a link that held states back
    (their stamps continuous, one gap of 0.3 s that the timeout allowed, taught in steps) lengthens
    the drop to twice the gap, never past the 1.5 s maximum; torque still falls at 100 ms."""
    ms = 1_000_000

    def run(gaps_ms, **cfg):
        core = MasterCore(MasterConfig(**cfg))
        enabled = OperatorInput(CENTRE, enable=True, estop=False)
        t, seq = 0, 1
        core.on_state(t, _state(seq, (0.0,) * 4))
        core.command(t, OperatorInput(CENTRE, enable=False, estop=False))
        assert core.command(t, enabled).enable  # pressed with the state fresh
        for gap in gaps_ms:  # each state 5 ms after the last on the slave's clock, delivered after `gap`
            t, seq = t + gap * ms, seq + 1
            core.on_state(t, _state(seq, (0.0,) * 4))
            assert core.command(t, enabled).enable
        return core, t, enabled

    core, t, enabled = run([5] * 10)
    assert core.command(t + 99 * ms, enabled).enable and not core.command(t + 101 * ms, enabled).enable
    core, t, enabled = run([5, 90, 5, 170, 5, 300, 5])  # each allowed gap teaches a longer one
    assert core.state_timeout.timeout_s == pytest.approx(0.6)
    assert core.torques(t + 101 * ms) == (0.0,) * 4  # the stick's torque: the clean link's 100 ms
    assert core.command(t + 590 * ms, enabled).enable and not core.command(t + 610 * ms, enabled).enable
    with pytest.raises(ValueError, match="state_timeout_max_s"):
        MasterConfig(state_timeout_max_s=0.05)


def test_under_mediated_control_the_models_torque_bridges_what_the_state_timeout_allows():
    ms = 1_000_000
    for mediated, alarm in ((False, "state stale"), (True, "")):
        core = MasterCore(MasterConfig(mediated=mediated))
        for seq, t in enumerate((0, 5, 95, 100, 270, 275), start=1):  # gaps of 90 and 170 ms allowed: 0.34 s
            core.on_state(t * ms, _state(seq, (0.0,) * 4))
            core.command(t * ms, OperatorInput(CENTRE, enable=True, estop=False))
        core.torques(275 * ms + 200 * ms)
        assert core.alarm == alarm, mediated
        core.torques(275 * ms + 350 * ms)  # past the timeout: the centring spring alone, whatever the control
        assert core.alarm == "state stale", mediated


def test_a_commands_round_trip_runs_from_its_send_stamp_read_after_packing():
    """encode_sent: the command's stamp, and the send its round trip is measured from, come from
    the clock once the command is packed, not from when it was built."""
    from common.messages import Command, State

    core = MasterCore(MasterConfig())
    cmd = core.command(10_000_000, OperatorInput(CENTRE, enable=True, estop=False))  # built at 10 ms
    sent = Command.decode(core.encode_sent(cmd, lambda: 10_200_000))  # packed and sent at 10.2 ms
    assert sent.stamp_ns == 10_200_000 and sent.seq == cmd.seq
    state = State(seq=1, slave="slave", stamp_ns=11_000_000, cmd_seq=cmd.seq, cmd_stamp_ns=sent.stamp_ns,
                  cmd_rx_ns=10_400_000, hold_ns=600_000, y_s_m=(0.0,) * 4, ydot_s_mps=(0.0,) * 4, p_c_pa=(0.0,) * 4,
                  p_r_pa=(0.0,) * 4, f_s_n=(0.0,) * 4, d_m=0.7, spool=(0.0,) * 4, safety="running", faults=(),
                  owner="master", cmd_master="master", recent_seqs=(cmd.seq,), recent_holds_us=(600,))
    core.on_state(11_200_000, state.encode())  # 11.2 − 10.2 − 0.6 ms
    assert core.link.last_rtt_ms == pytest.approx(0.4)


def test_the_statistics_window_is_set_and_bounded():
    from common.config import ConfigError

    assert MasterCore(MasterConfig(stats_window_s=20.0)).link.rtt.window_s == 20.0
    assert MasterCore(MasterConfig()).link.rtt.window_s == 5.0
    for bad in (0.1, 61.0):
        with pytest.raises(ConfigError, match="stats_window_s"):
            MasterConfig(stats_window_s=bad)
