"""The master's local grasp model and the passivity controller (control ``mediated``)."""

import math

from hypothesis import given, settings, strategies as st

from common.law_config import ControlLawConfig
from master.grasp_model import GraspModel, ModelConfig
from master.passivity import PassivityConfig, PassivityController

LAW = ControlLawConfig()
DT = 0.01


def free_closing(model, rate=-0.3, y=0.5, n=60, d0=0.7, f=2000.0, lag=10):
    """Free motion at Y_m = y: states lag ``lag`` commands behind, as over a delayed link; the
    piston extends as the glove closes (ẏ_s > 0)."""
    d = d0
    for i in range(n):
        model.on_command(i, y, DT)
        if i >= lag:
            seen = i - lag
            d = d0 + rate * y * DT * seen
            model.on_state(i * DT, seen * DT, seen, d, f, -rate * y * 0.3)
    return d


def test_the_closing_rate_is_learnt_and_in_contact_the_unseen_commands_predict_the_glove():
    model = GraspModel(ControlLawConfig(noticeable_torque="contact"))  # the guard holds at the contact
    d = free_closing(model)
    assert math.isclose(model.rate_m_per_s, -0.3, rel_tol=0.05)
    p = model.predict(0.6, DT)
    assert p.d_m == d and not p.contact and math.isclose(p.f_s_n, 2000.0)  # free motion: nothing ahead
    for _ in range(ModelConfig().confirm_states):  # a contact, confirmed: the commands before it are the guard's
        model.on_state(0.6, 0.5, 49, d, 6000.0, -0.05)
    for seq in range(60, 70):  # ten commands of Y_m 0.5 for 10 ms each, not seen yet
        model.on_command(seq, 0.5, DT)
    p = model.predict(0.7, DT)
    assert p.contact and math.isclose(d - p.d_m, 0.3 * 0.5 * 0.1, rel_tol=0.1)  # 15 mm further


def test_under_the_classified_reading_the_commands_before_the_contact_still_close_the_glove():
    """The guard lets the glove close on to Fig. 5's decision: what was sent before the master saw
    the contact still moves it, and the station's view moves on in free motion too."""
    model = GraspModel(LAW)
    d = free_closing(model)
    assert math.isclose(d - model.view_d_m(), 0.3 * 0.5 * 0.1, rel_tol=0.1)  # ten commands unseen
    for _ in range(ModelConfig().confirm_states):
        model.on_state(0.6, 0.5, 49, d, 6000.0, -0.05)
    for seq in range(60, 70):
        model.on_command(seq, 0.5, DT)
    p = model.predict(0.7, DT)
    assert p.contact and math.isclose(d - p.d_m, 0.3 * 0.5 * 0.2, rel_tol=0.1)  # 30 mm: both tens
    assert math.isclose(model.view_d_m(), p.d_m)


def test_a_command_held_past_its_turn_stands_for_the_pending_ones_the_slave_will_skip():
    """The uplink stalls: the slave holds command 99 for 0.2 s past its turn (its states' stamp
    less that command's send stamp grows by 0.2 s) and the glove closes on under it. The measured
    d holds that time already, and the 20 commands sent in it will be skipped by the slave's
    playout when they come: the station's glove is moved on by the other 10 alone."""
    model = GraspModel(LAW)
    lag_s = 0.3  # the uplink, the playout's depth and the clocks' offset
    y, rate = 0.5, -0.3

    def state(stamp_s, seen):
        model.on_state(stamp_s, stamp_s, seen, 0.7 + rate * y * (stamp_s - lag_s), 2000.0, 0.045,
                       cmd_stamp_s=seen * DT)

    for i in range(130):  # free closing, the states 10 commands behind; from the 110th on,
        model.on_command(i, y, DT)  # command 99 held: the states go on echoing it
        if i >= 10:
            state((i - 10) * DT + lag_s, min(i - 10, 99))
    assert math.isclose(model.rate_m_per_s, rate, rel_tol=0.05)
    d = 0.7 + rate * y * 1.19
    assert math.isclose(d - model.view_d_m(), 0.3 * y * 0.1, rel_tol=0.15)  # not 0.3 s of commands
    state(1.20 + lag_s, 120)  # the burst came: the slave applies the newest due, and the sum is its own again
    assert math.isclose(0.7 + rate * y * 1.20 - model.view_d_m(), 0.3 * y * 0.09, rel_tol=0.15)


def test_a_blip_past_f_pre_is_not_an_object():
    model = GraspModel(LAW)
    d = free_closing(model)
    model.on_state(0.6, 0.6, 50, d, 6000.0, -0.05)  # one state in contact, then free motion again
    for k in range(1, 10):
        model.on_state(0.6 + k * DT, 0.6 + k * DT, 50 + k, d - 0.002 * k, 2000.0, 0.05)
        p = model.predict(0.6 + k * DT, DT)
        assert not p.contact and p.f_s_n == 2000.0


def test_a_reaction_as_the_piston_starts_to_close_is_not_an_object():
    """The glove opening, then the stick to closing: the piston's own acceleration pushes f_s past
    f_pre for many states while the glove gathers speed. It began on no closing glove: rendered as
    measured, never an object the prediction would run ahead into (a round trip of pending closing
    would render it soft at once). The same states after a closing approach are one."""
    for approach_mps, f_before_n, is_object in ((-0.02, -1300.0, False), (0.0, 0.0, False), (0.03, 2000.0, True)):
        model = GraspModel(LAW)
        d = free_closing(model)
        model.on_state(0.60, 0.60, 50, d, f_before_n, approach_mps)
        for k in range(1, 8):
            model.on_command(60 + k, 0.6, DT)
            model.on_state(0.6 + k * DT, 0.6 + k * DT, 50 + k, d - 0.001 * k, 6000.0, 0.005 * k)
        assert model.predict(0.7, DT).contact is is_object, approach_mps


def test_a_reaction_as_the_applied_command_steps_up_is_the_pistons_jolt_not_an_object():
    """A stall's burst skips the stick's ramp: the command the slave applies steps from 0.3 to 0.6
    in one state, and the jolt pushes f_s past f_pre for a few states, which the slave's guard
    confirms (live: for 70 ms, 49 cm before the foam). Not an object; the same reaction after a
    steady closing is one."""
    for y_before, is_object in ((0.3, False), (0.6, True)):
        model = GraspModel(LAW)
        d = free_closing(model, y=y_before, f=1000.0)  # under f_pre at either speed
        for k in range(8):
            model.on_command(60 + k, 0.6, DT)
        for k in range(1, 6):
            model.on_state(0.5 + k * DT, 0.5 + k * DT, 60 + k, d - 0.003 * k, 6000.0, 0.05)
        assert model.predict(0.6, DT).contact is is_object, y_before


def test_a_reaction_the_slaves_guard_did_not_confirm_is_not_an_object():
    """A dip of the velocity estimate in free closing (the slave's loop late one cycle) lowers
    f_pre under f_s for a few states; the master may see three of them, the slave's guard, on
    every cycle, saw no contact: no object, so no prediction to run ahead into."""
    for confirmed in (False, True):
        model = GraspModel(LAW)
        d = free_closing(model)
        for k in range(1, 6):
            model.on_command(60 + k, 0.5, DT)
            model.on_state(0.6 + k * DT, 0.6 + k * DT, 50 + k, d - 0.002 * k, 6000.0, 0.04, slave_contact=confirmed)
        assert model.predict(0.7, DT).contact is confirmed


def test_a_measured_contact_is_remembered_while_the_glove_is_held_and_let_go_when_it_reopens():
    model = GraspModel(LAW)
    d = free_closing(model)
    seq = 60
    # squeezing: the force climbs past f_pre
    for k in range(10):
        d -= 0.002
        model.on_command(seq, 0.5, DT)
        model.on_state(seq * DT, seq * DT, seq - 10, d, 3000.0 + 400.0 * k, -0.05)
        seq += 1
    assert model.stiffness_n_per_m > 0
    deepest = d
    # held still (the slave's guard): the measured force relaxes, the object stays
    for _ in range(30):
        model.on_command(seq, 0.5, DT)
        model.on_state(seq * DT, seq * DT, seq - 10, deepest, 500.0, 0.0)
        p = model.predict(seq * DT, DT)
        seq += 1
    assert p.contact and p.f_s_n > 500.0
    # reopened past the contact: the measurement wins, within |Δf| / max_rate
    steps = 0
    while True:
        model.on_command(seq, -0.5, DT)
        model.on_state(seq * DT, seq * DT, seq - 10, deepest + 0.05, 300.0, 0.05)
        p = model.predict(seq * DT, DT)
        seq += 1
        steps += 1
        if math.isclose(p.f_s_n, 300.0, abs_tol=1e-6):
            break
        assert steps * DT <= (LAW.f_e_max_n - LAW.f_c_max_n) / ModelConfig().max_rate_n_per_s + DT
    assert not p.contact


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-0.135, 0.76), st.floats(-8000, 12000),
                          st.floats(-0.2, 0.2), st.booleans()), min_size=2, max_size=200))
def test_what_the_model_adds_never_jumps(events):
    cfg = ModelConfig()
    model = GraspModel(LAW, cfg)
    previous = None
    for i, (y, d, f, ydot, state) in enumerate(events):
        model.on_command(i, y, DT)
        if state:
            model.on_state(i * DT, i * DT, i - 3, d, f, ydot)
        p = model.predict(i * DT, DT)
        if p is None:
            continue
        if previous is not None:
            assert abs(p.added_n - previous) <= cfg.max_rate_n_per_s * DT + 1e-6
        previous = p.added_n
        if not p.contact and p.added_n == 0.0:  # no object, nothing added: the measurement, exactly
            assert p.f_s_n == p.f_measured_n


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-0.5, 0.5)), min_size=1, max_size=300))
def test_the_port_never_runs_below_its_reserve_and_stays_in_the_motor_range(samples):
    cfg = PassivityConfig(reserve_j=0.05, refill_w=0.0)
    tdpa = PassivityController(cfg)
    for t_r, v in samples:
        out = tdpa.step(t_r, v, DT)
        assert -1.0 <= out <= 1.0
        if abs(v) > cfg.min_speed_mps and tdpa.energy_j < -cfg.reserve_j - 1e-9:
            # only the motor's saturation can leave a deficit: the damper was at its limit
            assert abs(out) == 1.0
    assert tdpa.dissipated_j >= 0.0


def test_a_passive_port_is_left_alone():
    tdpa = PassivityController()
    for k in range(200):
        v = 0.1 * math.sin(k * 0.1)
        # a spring-like torque resisting the motion: absorbs on the way out, returns at most as much
        assert tdpa.step(0.5 * math.copysign(1.0, v) if v else 0.0, v, DT) == (0.5 * math.copysign(1.0, v) if v else 0.0)
    assert tdpa.dissipated_j == 0.0 and tdpa.active_cycles == 0


def test_a_contact_the_guard_holds_is_an_object_even_when_its_states_are_lost():
    """The states that showed the contact were lost; the slave's guard holds the glove (T = 0 now,
    the object held still): the master takes the object on and the noticeable torque is felt."""
    model = GraspModel(LAW)
    d = free_closing(model)
    model.on_state(0.6, 0.6, 50, d, 300.0, 0.0, guard_holding=True)
    p = model.predict(0.6, DT)
    assert p.contact and p.f_s_n > 300.0


def test_mediated_control_classifies_on_the_measured_states_and_keeps_the_class_with_the_object():
    from common.classifier import ObjectClass
    from master.mediated import MediatedReaction

    glove = MediatedReaction(LAW)
    d, seq, samples, contact_d = 0.40, 0, [], -1.0
    for k in range(120):  # free closing, then a soft object: the force rises 10 N per 0.6 mm of closing
        glove.on_command(k, 0.3, DT)
        if k >= 5:
            seq = k - 5
            d -= 0.0006
            contact_d = d if seq == 22 else contact_d  # the slave's guard confirms the contact
            glove.on_state(k * DT, seq * DT, seq, d, 1500.0 + 10.0 * max(0, seq - 20), 0.03, False, 0.3, contact_d)
        s = glove.step(k * DT, DT, 0.3)
        if s is not None:
            samples.append(s)
    assert glove.prediction.contact  # the model holds the object
    soft = [s for s in samples if s.object_class is ObjectClass.SOFT]
    assert soft and soft[-1].k_tm > 1
    assert any(s.object_class is ObjectClass.UNDETERMINED for s in samples[:-len(soft)])  # felt before classified
    k_tm = soft[-1].k_tm
    for k in range(120, 160):  # held still: the force relaxes below f_pre, the measured grasp ends
        glove.on_command(k, 0.0, DT)
        glove.on_state(k * DT, (k - 5) * DT, k - 5, d, 300.0, 0.0, False, 0.0)
        s = glove.step(k * DT, DT, 0.0)
    assert s.object_class is ObjectClass.SOFT and s.k_tm == k_tm  # the object keeps its class


def _measured_k_tm(burst: int) -> int:
    """A soft squeeze, its states delivered ``burst`` at a time (1: evenly, 50 ms late), as an
    in-order link that held them back delivers them: Fig. 5's k_tm once decided."""
    from common.classifier import ObjectClass
    from master.mediated import MediatedReaction

    glove = MediatedReaction(LAW)
    d, held_back, k_tm = 0.40, [], None
    for seq in range(140):  # past f_pre (1.92 kN) from seq 62, the guard's contact from seq 65
        d -= 0.0006
        # a soft object's force, with a ripple from cycle to cycle as the valve gives
        f = 2050.0 + 2.0 * (seq - 62) + 100.0 * (seq % 2) if seq >= 62 else 1500.0
        contact_d = 0.40 - 0.0006 * 63 if seq >= 65 else -1.0
        held_back.append((seq, d, f, contact_d))
        if len(held_back) == burst:
            rx_s = seq * DT + 0.05
            for s, d_s, f_s, d_star in held_back:
                glove.on_command(s, 0.3, DT)
                glove.on_state(rx_s, s * DT, s, d_s, f_s, 0.03, False, 0.3, d_star)
            held_back.clear()
            c = glove.measured
            if k_tm is None and c.object_class is ObjectClass.SOFT:
                k_tm = c.k_tm
    return k_tm


def test_eq6_averages_the_squeeze_by_the_states_own_times_however_the_link_delivers_them():
    """Timed by their arrival, a burst's states all fell at one instant: Eq. 6's 50 ms then held
    from one state to a whole burst of them (k_tm 11 here for bursts of 8 and 16)."""
    even = _measured_k_tm(1)
    assert even > 1
    assert [_measured_k_tm(b) for b in (4, 8, 16)] == [even] * 3


def test_a_slave_whose_clock_went_back_starts_fig5_afresh():
    """Fig. 5's holds run on the states' stamps: after a restart of the slave's host they begin
    again near 0, and a grasp of the last run must not stay decided."""
    from common.classifier import ObjectClass
    from master.mediated import MediatedReaction

    glove = MediatedReaction(LAW)
    for seq in range(30):  # in contact: f_s well past f_pre
        glove.on_command(seq, 0.3, DT)
        glove.on_state(100.0 + seq * DT, 100.0 + seq * DT, seq, 0.30 - 0.003 * seq, 5000.0 + 200.0 * seq, 0.0, False, 0.3)
    assert glove.measured.object_class.decided
    glove.on_command(30, 0.0, DT)
    glove.on_state(101.0, 2.0, 0, 0.6, 0.0, 0.0, False, 0.0)  # free, the glove open, on a clock started again
    assert glove.measured.object_class is ObjectClass.NONE
