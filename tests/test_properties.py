"""Property tests of the control law: T in [0, 1], T_r in [−1, 1], T = 0 in free motion."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common import control_law as law
from common.law_config import ControlLawConfig
from master.reaction import AxisReaction
from slave.sim.hydraulics import FrictionCurve

CFG = ControlLawConfig()
forces = st.floats(-30e3, 30e3, allow_nan=False)
velocities = st.floats(-0.3, 0.3, allow_nan=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)
gains = st.integers(1, 50)
readings = st.builds(ControlLawConfig, f_pre_velocity=st.sampled_from(["mps", "normalised"]),
                     force_term=st.sampled_from(["normalised", "torque"]),
                     noticeable_torque=st.sampled_from(["classified", "contact", "literal"]),
                     eq6_reaction=st.sampled_from(["eq2", "eq5"]),
                     rest_band_mps=st.sampled_from([0.0, 0.002]))


@given(forces, velocities, readings)
def test_gain_in_unit_interval(f_s, v, cfg):
    t = float(law.overall_gain(f_s, law.f_pre_n(v, cfg.f_pre, cfg, f_s), cfg))
    assert 0.0 <= t <= 1.0


@given(forces, velocities, unit, unit, gains, readings)
def test_reaction_saturated(f_s, v, y_m, ydot, k_tm, cfg):
    t = law.overall_gain(f_s, law.f_pre_n(v, cfg.f_pre, cfg, f_s), cfg)
    for raw in (law.reaction_conventional(t, y_m, ydot, f_s, k_tm, cfg),
                law.reaction_improved(t, y_m, ydot, f_s, k_tm, cfg, True)):
        assert -1.0 <= float(law.saturate(raw)) <= 1.0


@given(st.floats(-0.1, 0.1, allow_nan=False), st.floats(-200.0, 200.0, allow_nan=False))
def test_no_gain_in_free_motion(v, noise_n):
    """The simulated machine's free-motion force, with up to 200 N of noise (σ is 30 N), gives T = 0."""
    friction = FrictionCurve()
    f_s = np.sign(v) * friction.magnitude_n(v) + noise_n if v != 0.0 else noise_n
    assert float(law.overall_gain(f_s, law.f_pre_n(v, CFG.f_pre, CFG, f_s), CFG)) == 0.0


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(forces, velocities, unit, st.floats(-0.135, 0.76)), min_size=1, max_size=60),
       st.sampled_from(["conventional", "improved"]))
def test_axis_reaction_sequences_stay_bounded(samples, mode):
    axis = AxisReaction(ControlLawConfig(mode=mode))
    for k, (f_s, v, y_m, d) in enumerate(samples):
        r = axis.step(0.01 * k, y_m, v, f_s, d)
        assert 0.0 <= r.gain <= 1.0 and -1.0 <= r.t_r <= 1.0
        assert 1 <= r.k_tm <= axis.cfg.k_tm_max
        assert (r.gain == 0.0) <= (r.t_r == 0.0)  # no reaction without a grasp
        if mode == "conventional":
            assert r.k_tm == 1
