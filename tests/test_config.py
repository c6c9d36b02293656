"""Config loading: typed, validated, unknown keys refused, and what is written loads back."""

import pytest

from common.config import ConfigError, dump_toml, from_mapping, load_toml, to_mapping
from common.law_config import ControlLawConfig, FPreCurve


def test_defaults_are_the_papers():
    c = ControlLawConfig()
    assert (c.f_e_max_n, c.f_c_max_n, c.tau_0r_nm, c.t_s, c.t_g, c.d_t_m, c.f_st_n) == (
        11.7e3, -6.8e3, 0.57, 0.17, 0.04, 0.02, 2000.0)
    assert (c.y_0m_m, c.y_0s_m, c.ydot_0s_mps) == (0.06, 0.3, 0.1)
    assert c.f_pre == FPreCurve((-150e3, 46e3, 680.0), (1.1e3, 38.7e3, -880.0))
    assert (c.mode, c.noticeable_torque, c.force_term, c.f_pre_velocity) == ("improved", "classified", "normalised", "mps")


def test_from_mapping_builds_nested_and_converts_ints():
    c = from_mapping(ControlLawConfig, {"mode": "conventional", "k_p": 2, "f_pre": {"expand_n": [-1, 2, 3]}})
    assert c.mode == "conventional" and c.k_p == 2.0 and isinstance(c.k_p, float)
    assert c.f_pre.expand_n == (-1.0, 2.0, 3.0) and c.f_pre.contract_n == FPreCurve().contract_n


@pytest.mark.parametrize("data, message", [
    ({"t_ss": 0.2}, "unknown key"),
    ({"mode": "fast"}, "must be one of"),
    ({"k_p": "1"}, "expected a number"),
    ({"k_p": True}, "expected a number"),
    ({"t_s": 1.5}, "t_s must lie in"),
    ({"f_c_max_n": 100.0}, "f_c_max_n must be < 0"),
    ({"f_pre": {"expand_n": [1, 2]}}, "expected 3 values"),
    ({"f_pre": {"expand_n": [1, 2, -5]}}, "offset c0 must be >= 0"),
    ({"f_pre": "x"}, "expected a table"),
    ({"k_tm_max": 2.5}, "expected an integer"),
    ({"d_t_m": float("nan")}, "finite"),
])
def test_bad_values_are_refused_with_the_key_named(data, message):
    with pytest.raises(ConfigError, match=message):
        from_mapping(ControlLawConfig, data, "law")


def test_toml_round_trip(tmp_path):
    c = ControlLawConfig(mode="conventional", f_pre=FPreCurve((-1e5, 4e4, 600.0), (1e3, 3e4, -700.0)))
    path = tmp_path / "law.toml"
    path.write_text(dump_toml({"law": to_mapping(c)}))
    assert from_mapping(ControlLawConfig, load_toml(path)["law"]) == c


def test_load_toml_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("law = [\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        load_toml(bad)
    with pytest.raises(ConfigError, match="no such config file"):
        load_toml(tmp_path / "missing.toml")
