"""Every path of Fig. 5's classifier: soft, hard, undetermined, latch, release and reset."""

import math
from dataclasses import replace

from common.classifier import GraspClassifier, ObjectClass
from common.law_config import ControlLawConfig

CFG = ControlLawConfig()  # d_t = 0.02 m, f_st = 2 kN, T_g = 0.04, release hold 0.2 s


def test_free_motion_tracks_d_star_and_f_star():
    c = GraspClassifier(CFG)
    r = c.update(0.0, 0.0, 0.40, 1000.0, 0.0)
    assert r.object_class is ObjectClass.NONE and r.k_tm == 1
    r = c.update(0.01, 0.0, 0.39, 1100.0, 0.0)
    assert (r.d_star_m, r.f_s_star_n) == (0.39, 1100.0)


def test_soft_object_gets_eq6_gain_and_latches():
    c = GraspClassifier(CFG)
    c.update(0.00, 0.0, 0.400, 1000.0, 0.0)
    r = c.update(0.01, 0.05, 0.395, 1500.0, 0.004)
    assert r.object_class is ObjectClass.UNDETERMINED and r.k_tm == 1
    r = c.update(0.02, 0.06, 0.379, 1800.0, 0.006)  # d* − d = 0.021 > d_t
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 8  # round(0.04 / mean(0.004, 0.006))
    r = c.update(0.03, 0.5, 0.300, 9000.0, 0.5)  # later force rise and a large T_r: no re-classification
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 8
    assert r.d_star_m == 0.400 and r.f_s_star_n == 1000.0


def test_eq6_single_cycle_reading():
    c = GraspClassifier(ControlLawConfig(eq6_average_s=0.0))
    c.update(0.00, 0.0, 0.400, 1000.0, 0.0)
    c.update(0.01, 0.05, 0.395, 1500.0, 0.004)
    r = c.update(0.02, 0.06, 0.379, 1800.0, 0.006)
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 7  # round(0.04 / 0.006): the last cycle only


def test_eq6_mean_covers_only_the_recent_window_of_this_grasp():
    c = GraspClassifier(CFG)  # 50 ms window
    c.update(0.00, 0.0, 0.400, 1000.0, 0.0)
    c.update(0.01, 0.05, 0.399, 1100.0, 0.040)  # early in the grasp, outside the window by the end
    for k in range(2, 8):  # 0.02 .. 0.07 s
        c.update(0.01 * k, 0.05, 0.399 - 0.001 * k, 1100.0, 0.01 if k % 2 else 0.03)  # noisy T_r,conv
    r = c.update(0.08, 0.05, 0.370, 1200.0, 0.01)  # soft; window (0.03, 0.08]: 0.03 0.01 0.03 0.01 0.01
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 2  # round(0.04 / 0.018), single cycle would say 4


def test_hard_object_keeps_unit_gain():
    c = GraspClassifier(CFG)
    c.update(0.00, 0.0, 0.300, 1500.0, 0.0)
    r = c.update(0.01, 0.3, 0.2995, 3600.0, 0.1)  # f_s − f_s* = 2.1 kN > f_st, d barely moves
    assert r.object_class is ObjectClass.HARD and r.k_tm == 1
    r = c.update(0.02, 0.3, 0.250, 3600.0, 0.0001)  # later closing cannot make it soft
    assert r.object_class is ObjectClass.HARD and r.k_tm == 1


def test_undetermined_while_neither_threshold_is_passed():
    c = GraspClassifier(CFG)
    c.update(0.0, 0.0, 0.3, 1000.0, 0.0)
    for k in range(1, 10):
        r = c.update(0.01 * k, 0.05, 0.3 - 0.001 * k, 1000.0 + 100.0 * k, 0.001)
        assert r.object_class is ObjectClass.UNDETERMINED and r.k_tm == 1


def test_release_hold_keeps_one_grasp_then_resets():
    c = GraspClassifier(replace(CFG, grasp_end="t_zero"))  # T = 0 alone ends a grasp
    c.update(0.00, 0.0, 0.40, 1000.0, 0.0)
    c.update(0.01, 0.05, 0.37, 1200.0, 0.004)  # soft, k = 10
    r = c.update(0.05, 0.0, 0.37, 900.0, 0.0)  # T back to 0: inside the hold
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 10
    r = c.update(0.20, 0.05, 0.37, 1200.0, 0.5)  # contact again within 0.2 s: the same grasp
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 10
    c.update(0.30, 0.0, 0.37, 900.0, 0.0)
    r = c.update(0.49, 0.0, 0.38, 800.0, 0.0)
    assert r.object_class is ObjectClass.SOFT  # 0.19 s of T = 0: not yet released
    r = c.update(0.50, 0.0, 0.39, 700.0, 0.0)  # 0.2 s: released
    assert r.object_class is ObjectClass.NONE and r.k_tm == 1
    assert (r.d_star_m, r.f_s_star_n) == (0.39, 700.0)
    r = c.update(0.51, 0.3, 0.389, 2900.0, 0.1)  # the next grasp is classified afresh: hard
    assert r.object_class is ObjectClass.HARD


def test_a_grasp_lasts_while_the_glove_is_held_still_closed_past_d_star():
    """Reading grasp_end = reopened (default): a held soft object's T = 0 is not its release."""
    c = GraspClassifier(CFG)
    c.update(0.00, 0.0, 0.40, 1000.0, 0.0)
    c.update(0.01, 0.05, 0.37, 1200.0, 0.004)  # soft, k = 10
    for k in range(2, 100):  # a second of T = 0, the glove held still closed on the object
        r = c.update(0.01 * k, 0.0, 0.37, 600.0, 0.0, at_rest=True)
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 10
    r = c.update(1.00, 0.02, 0.36, 1300.0, 0.01)  # the next squeeze: the same grasp, the same k_tm
    assert r.object_class is ObjectClass.SOFT and r.k_tm == 10
    c.update(1.01, 0.0, 0.39, 500.0, 0.0, at_rest=False)  # the glove moves: released after the hold
    assert c.update(1.20, 0.0, 0.39, 500.0, 0.0).object_class is ObjectClass.SOFT
    assert c.update(1.22, 0.0, 0.41, 500.0, 0.0).object_class is ObjectClass.NONE


def test_a_contact_the_glove_moves_on_from_ends_with_the_release_hold():
    """A reaction on the approach, even one Fig. 5 called hard (a jolt), ends as the glove closes on."""
    c = GraspClassifier(CFG)
    c.update(0.00, 0.0, 0.70, 1000.0, 0.0)
    assert c.update(0.01, 0.3, 0.699, 3500.0, 0.1).object_class is ObjectClass.HARD
    c.update(0.02, 0.0, 0.69, 900.0, 0.0)
    assert c.update(0.22, 0.0, 0.60, 900.0, 0.0).object_class is ObjectClass.NONE


def test_zero_hold_releases_at_once():
    c = GraspClassifier(ControlLawConfig(release_hold_s=0.0))
    c.update(0.0, 0.0, 0.4, 1000.0, 0.0)
    c.update(0.01, 0.3, 0.4, 3500.0, 0.1)
    assert c.update(0.02, 0.0, 0.4, 500.0, 0.0).object_class is ObjectClass.NONE


def test_reaction_on_the_first_sample_takes_it_as_reference():
    c = GraspClassifier(CFG)
    r = c.update(0.0, 0.1, 0.3, 2000.0, 0.02)
    assert r.object_class is ObjectClass.UNDETERMINED
    assert not math.isnan(r.d_star_m)


def test_contracting_grasp_measures_force_rise_along_f_s():
    c = GraspClassifier(CFG)
    c.update(0.0, 0.0, 0.3, -900.0, 0.0)
    r = c.update(0.01, 0.3, 0.3, -3000.0, -0.1)  # 2.1 kN more pull
    assert r.object_class is ObjectClass.HARD


def test_anchor_counts_the_closing_from_a_better_witness_until_fig5_decides():
    c = GraspClassifier(CFG)
    c.update(0.00, 0.0, 0.410, 1000.0, 0.0)  # the last state the master saw with T = 0: 1 cm early
    c.update(0.05, 0.05, 0.395, 1500.0, 0.004)
    r = c.anchor(0.400)  # the slave's d*, from every cycle
    assert r.object_class is ObjectClass.UNDETERMINED and r.d_star_m == 0.400
    r = c.update(0.06, 0.05, 0.385, 1600.0, 0.005)  # 2.5 cm past the master's d*, 1.5 cm past the slave's
    assert r.object_class is ObjectClass.UNDETERMINED
    r = c.update(0.07, 0.06, 0.379, 1800.0, 0.006)
    assert r.object_class is ObjectClass.SOFT
    assert c.anchor(0.300).d_star_m == 0.400  # decided: d* stays with the grasp
    assert GraspClassifier(CFG).anchor(0.3).object_class is ObjectClass.NONE  # no grasp: nothing to anchor
