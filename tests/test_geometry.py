import math

import pytest

from common.glove import normalised_distance
from slave.geometry import CylinderGeometry, GloveGeometry

GLOVE = GloveGeometry()


def test_finger_distance_spans_the_paper_range():
    assert GLOVE.finger_distance_m(0.0) == pytest.approx(0.76)
    assert GLOVE.finger_distance_m(GLOVE.stroke_m) == pytest.approx(-0.135)
    assert GLOVE.finger_distance_m(-1.0) == pytest.approx(0.76)  # clamped to the stroke


def test_closing_is_monotonic_and_jacobian_matches_the_derivative():
    ys = [GLOVE.stroke_m * k / 50 for k in range(50)]
    ds = [GLOVE.finger_distance_m(y) for y in ys]
    assert all(a > b for a, b in zip(ds, ds[1:]))
    for y in ys[1:-1]:
        h = 1e-6
        numeric = -(GLOVE.finger_distance_m(y + h) - GLOVE.finger_distance_m(y - h)) / (2 * h)
        assert GLOVE.jacobian(y) == pytest.approx(numeric, rel=1e-5)


def test_normalised_distance():
    assert normalised_distance(0.76) == pytest.approx(1.0)
    assert normalised_distance(-0.135) == pytest.approx(-1.0)
    assert normalised_distance(0.38) == pytest.approx(0.5)


def test_cylinder_areas_give_the_paper_force_ratio():
    c = CylinderGeometry(0.040, 0.0259, 0.26)
    assert c.a_c_m2 == pytest.approx(math.pi * 0.02**2)
    assert c.a_r_m2 / c.a_c_m2 == pytest.approx(6.8 / 11.7, rel=2e-3)
    assert c.driving_force_n(2e6, 1e6) == pytest.approx(c.a_c_m2 * 2e6 - c.a_r_m2 * 1e6)


def test_invalid_geometry_is_refused():
    from common.config import ConfigError

    with pytest.raises(ConfigError):
        CylinderGeometry(0.04, 0.05, 0.2)
    with pytest.raises(ConfigError):
        GloveGeometry(d_open_m=2.0)
