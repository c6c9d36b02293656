"""Hand-computed values of the paper's equations, in every reading the config offers."""

import numpy as np
import pytest

from common import control_law as law
from common.law_config import ControlLawConfig

CFG = ControlLawConfig(k_p=1.0)  # K_p = 1 keeps the arithmetic below readable (the default is identified)


def approx(x):
    return pytest.approx(x, rel=1e-9, abs=1e-9)


class TestFPre:
    def test_expanding_branch_in_mps(self):
        # (−150·0.1² + 46·0.1 + 0.68) kN = 3.78 kN, the figure control-law.md quotes.
        assert float(law.f_pre_n(0.1, CFG.f_pre, CFG)) == approx(3780.0)

    def test_contracting_branch_in_mps(self):
        # 1.1·0.0025 + 38.7·(−0.05) − 0.88 = −2.81225 kN
        assert float(law.f_pre_n(-0.05, CFG.f_pre, CFG)) == approx(-2812.25)

    def test_normalised_velocity_reading(self):
        cfg = ControlLawConfig(f_pre_velocity="normalised")
        # Ẏ_s = 0.1 / 0.1 = 1: (−150 + 46 + 0.68) kN
        assert float(law.f_pre_n(0.1, cfg.f_pre, cfg)) == approx(-103320.0)

    def test_rest_band_takes_the_threshold_of_the_force_direction(self):
        assert float(law.f_pre_n(0.001, CFG.f_pre, CFG, f_s_n=500.0)) == approx(680.0)
        assert float(law.f_pre_n(0.001, CFG.f_pre, CFG, f_s_n=-500.0)) == approx(-880.0)
        assert float(law.f_pre_n(-0.001, CFG.f_pre, CFG, f_s_n=500.0)) == approx(680.0)

    def test_literal_branch_switch_without_rest_band(self):
        cfg = ControlLawConfig(rest_band_mps=0.0)
        assert float(law.f_pre_n(0.001, cfg.f_pre, cfg, f_s_n=-500.0)) == approx(-150e3 * 1e-6 + 46.0 + 680.0)
        assert float(law.f_pre_n(-0.001, cfg.f_pre, cfg, f_s_n=500.0)) == approx(1.1e3 * 1e-6 - 38.7 - 880.0)

    def test_vectorised(self):
        out = law.f_pre_n(np.array([0.1, -0.05]), CFG.f_pre, CFG, np.array([1.0, -1.0]))
        assert out.shape == (2,)
        assert out == pytest.approx([3780.0, -2812.25])


class TestOverallGain:
    @pytest.mark.parametrize("f_s, f_pre, expected", [
        (5000.0, 3780.0, 1220.0 / 7920.0),  # expanding beyond the threshold
        (-3000.0, -2812.25, 187.75 / 3987.75),  # contracting beyond the threshold
        (3000.0, 3780.0, 0.0),  # below the threshold: free motion
        (-2000.0, -2812.25, 0.0),
        (20000.0, 3780.0, 1.0),  # clipped
        (-2000.0, 1000.0, 3000.0 / 7800.0),  # pulled while moving out: |f_s| > |f_pre|, f_s < f_pre
        (680.0, 680.0, 0.0),  # |f_s| = |f_pre| is still free
    ])
    def test_eq3(self, f_s, f_pre, expected):
        assert float(law.overall_gain(f_s, f_pre, CFG)) == approx(expected)

    def test_vectorised(self):
        t = law.overall_gain(np.array([5000.0, 3000.0]), np.array([3780.0, 3780.0]), CFG)
        assert t == pytest.approx([1220.0 / 7920.0, 0.0])


class TestReaction:
    def test_conventional_normalised(self):
        # T·{K_p(Y_m − Ẏ_s) + F_s} = 0.5·(0.3 + 5850/11700)
        assert float(law.reaction_conventional(0.5, 0.4, 0.1, 5850.0, 1, CFG)) == approx(0.4)

    def test_conventional_contracting_uses_f_c_max(self):
        # F_s = −3400 / 6800 = −0.5: 0.5·(−0.1 − 0.5)
        assert float(law.reaction_conventional(0.5, -0.2, -0.1, -3400.0, 1, CFG)) == approx(-0.3)

    def test_conventional_torque_reading(self):
        cfg = ControlLawConfig(force_term="torque", k_p=1.0)
        # k_f·f_s/τ_0r = −3400/11700 with the default k_f = τ_0r / f_e_max
        assert float(law.reaction_conventional(0.5, -0.2, -0.1, -3400.0, 1, cfg)) == approx(
            0.5 * (-0.1 - 3400.0 / 11700.0))

    def test_improved_adds_noticeable_torque_once_classified(self):
        # reading classified: 0.2·(0.3 + 3·0.5) + 0.17 once Fig. 5 has decided, Eq. 2's value before
        assert float(law.reaction_improved(0.2, 0.4, 0.1, 5850.0, 3, CFG, True)) == approx(0.53)
        assert float(law.reaction_improved(0.2, 0.4, 0.1, 5850.0, 1, CFG, False)) == approx(0.2 * (0.3 + 0.5))

    def test_improved_contact_reading_adds_noticeable_torque_whenever_grasping(self):
        cfg = ControlLawConfig(noticeable_torque="contact", k_p=1.0)
        assert float(law.reaction_improved(0.2, 0.4, 0.1, 5850.0, 3, cfg)) == approx(0.53)
        assert float(law.reaction_improved(0.2, -0.2, -0.1, -3400.0, 1, cfg)) == approx(0.2 * -0.6 - 0.17)

    def test_improved_noticeable_torque_sign_follows_force(self):
        assert float(law.reaction_improved(0.2, -0.2, -0.1, -3400.0, 1, CFG, True)) == approx(0.2 * -0.6 - 0.17)

    def test_improved_is_zero_without_grasp(self):
        for reading in ("classified", "contact", "literal"):
            cfg = ControlLawConfig(noticeable_torque=reading)
            assert float(law.reaction_improved(0.0, 0.9, 0.1, 3000.0, 5, cfg, True)) == 0.0

    def test_improved_literal_reading_scales_ts_by_t(self):
        cfg = ControlLawConfig(noticeable_torque="literal", k_p=1.0)
        assert float(law.reaction_improved(0.2, 0.4, 0.1, 5850.0, 3, cfg)) == approx(0.2 * (0.3 + 1.5 + 0.17))

    def test_saturation(self):
        assert float(law.saturate(law.reaction_improved(0.5, 0.4, 0.1, 5850.0, 3, CFG, True))) == 1.0
        assert float(law.saturate(-3.0)) == -1.0


class TestSoftGain:
    @pytest.mark.parametrize("conv, k", [(0.006, 7), (0.0032, 13), (0.05, 1), (-0.01, 4), (0.0, 50), (1e-6, 50)])
    def test_eq6(self, conv, k):
        # max(1, round(T_g / T_r,conv)) with T_g = 0.04, rounding half up, capped at k_tm_max
        assert law.soft_gain(conv, CFG) == k


def test_joystick_command_normalised_and_clipped():
    assert law.joystick_command([0.03, -0.09], CFG) == pytest.approx([0.5, -1.0])


def _soft_squeeze(cfg):
    """A glove closing at Ẏ_s = Y_m = 0.1 on a soft object: f_s rises 8 kN per m of closing past
    f_pre's rest value (680 N at 0.01 m/s is f_pre(0.01) ≈ 1.13 kN), one cycle per 5 ms."""
    from master.reaction import AxisReaction

    axis, d0, out = AxisReaction(cfg), 0.30, []
    f_pre = float(law.f_pre_n(0.01, cfg.f_pre, cfg))
    for k in range(200):
        d = d0 - 0.0005 * k  # 0.1 m/s of closing
        f_s = f_pre - 50.0 + 8000.0 * max(0.0, d0 - 0.01 - d)
        out.append((d0 - d, axis.step(0.005 * k, 0.1, 0.01, f_s, d)))
    return out


class TestReadingsOfEq5AndEq6:
    def test_classified_reading_felt_when_fig5_decides_soft_at_d_t(self):
        samples = _soft_squeeze(ControlLawConfig())
        felt = [(closed, s) for closed, s in samples if s.t_r >= 0.17]
        first_grasp = next(closed for closed, s in samples if s.gain > 0.0)
        classified = next(s for _, s in samples if s.object_class.decided)
        assert felt[0][1] is classified and classified.object_class.value == "soft"
        assert felt[0][0] - first_grasp == pytest.approx(0.02, abs=0.001)  # d* − d just past d_t
        assert classified.k_tm > 1

    def test_contact_reading_felt_at_first_contact(self):
        samples = _soft_squeeze(ControlLawConfig(noticeable_torque="contact"))
        first = next(s for _, s in samples if s.gain > 0.0)
        assert first.t_r >= 0.17 and not first.object_class.decided

    def test_eq6_readings_agree_under_the_classified_reading_and_not_under_contact(self):
        k = {(nt, e6): next(s.k_tm for _, s in _soft_squeeze(ControlLawConfig(noticeable_torque=nt, eq6_reaction=e6))
                            if s.object_class.decided)
             for nt in ("classified", "contact") for e6 in ("eq2", "eq5")}
        assert k[("classified", "eq2")] == k[("classified", "eq5")] > 1
        assert k[("contact", "eq5")] == 1 < k[("contact", "eq2")]  # T_s alone exceeds T_g: Eq. 6 gives 1
