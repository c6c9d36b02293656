"""The boom–arm linkage: joint angles from strokes, gravity on the cylinders by virtual work."""

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.axes import ARM, BOOM
from common.config import ConfigError
from common.kinematics import BoomArm, CylinderJoint

LINKAGE = BoomArm(boom_mass_kg=100.0, arm_mass_kg=60.0)
strokes = st.tuples(st.floats(0.002, 0.348), st.floats(0.002, 0.298))


def test_joints_span_their_strokes_monotonically():
    boom = [LINKAGE.boom_joint.angle_rad(y) for y in (0.0, 0.1, 0.2, 0.35)]
    arm = [LINKAGE.arm_joint.angle_rad(y) for y in (0.0, 0.1, 0.2, 0.3)]
    assert boom == sorted(boom) and arm == sorted(arm, reverse=True)  # boom rises; the arm crowds in
    assert math.degrees(boom[-1] - boom[0]) == pytest.approx(55.0, abs=1.0)


@settings(max_examples=100, deadline=None)
@given(strokes, st.floats(0.0, 50.0))
def test_gravity_does_the_work_the_potential_says(y, payload_kg):
    """F·δy = δV for a small move of either cylinder: the forces are the potential's gradient."""
    yb, ya = y
    fb, fa = LINKAGE.gravity_n(yb, ya, payload_kg)
    d = 1e-4
    v0 = LINKAGE.potential_j(yb, ya, payload_kg)
    assert LINKAGE.potential_j(yb + d, ya, payload_kg) - v0 == pytest.approx(fb * d, rel=2e-2, abs=1e-3)
    assert LINKAGE.potential_j(yb, ya + d, payload_kg) - v0 == pytest.approx(fa * d, rel=2e-2, abs=1e-3)


def test_the_boom_carries_the_arm_and_the_load_with_the_pose():
    near, far = LINKAGE.gravity_n(0.175, 0.3)[0], LINKAGE.gravity_n(0.175, 0.0)[0]
    assert far > near * 1.1  # the arm reaching out puts more of its weight on the boom
    loaded = LINKAGE.gravity_n(0.175, 0.15, payload_kg=30.0)
    empty = LINKAGE.gravity_n(0.175, 0.15)
    assert loaded[0] > empty[0] + 1000.0 and abs(loaded[1]) > abs(empty[1])
    forces = [LINKAGE.gravity_n(0.175, ya)[1] for ya in (0.0, 0.3)]
    assert forces[0] < 0.0 < forces[1]  # the arm's load changes sign as it swings past the vertical


def test_no_mass_no_gravity_and_an_impossible_triangle_is_refused():
    assert BoomArm().gravity_n(0.1, 0.1) == (0.0, 0.0)
    with pytest.raises(ConfigError, match="triangle"):
        CylinderJoint(a_m=0.2, b_m=0.2, closed_m=0.3, stroke_m=0.35)


def test_the_simulated_boom_holds_the_linkage_weight_in_its_pressures():
    """A machine with the linkage's masses: at rest with the valves locked, the boom cylinder's
    driving force is the linkage's gravity for that pose, which changes with the arm's pose."""
    from slave.sim.machine import SimulatedMachine
    from slave.sim.plant import default_plant

    base = default_plant()
    plant = replace(base, boom_arm=LINKAGE, boom=replace(base.boom, gravity_n=0.0, gravity_slope_n_per_m=0.0),
                    arm=replace(base.arm, gravity_n=0.0, gravity_slope_n_per_m=0.0))
    for y_arm in (0.02, 0.28):
        m = SimulatedMachine(replace(plant, initial_stroke_m=(0.0, 0.125, 0.175, y_arm)))
        m.advance(1.0)
        y = [s.y_m for s in m.states]
        expected = LINKAGE.gravity_n(y[BOOM], y[ARM])
        assert m.driving_force_n(BOOM) == pytest.approx(expected[0], rel=0.05, abs=100.0)
        assert m.driving_force_n(ARM) == pytest.approx(expected[1], rel=0.05, abs=150.0)


@settings(max_examples=50, deadline=None)
@given(strokes, st.floats(0.0, 50.0))
def test_gravity_is_linear_in_the_two_mass_moments(y, payload_kg):
    from common.kinematics import gravity_basis

    yb, ya = y
    k = LINKAGE
    q_boom = k.boom_mass_kg * k.boom_com_m + (k.arm_mass_kg + payload_kg) * k.boom_m
    q_arm = k.arm_mass_kg * k.arm_com_m + payload_kg * k.arm_m
    for axis, force in zip((BOOM, ARM), k.gravity_n(yb, ya, payload_kg)):
        b = gravity_basis(k, axis, yb, ya)
        assert q_boom * b[0] + q_arm * b[1] == pytest.approx(force, rel=1e-6, abs=1e-6)
