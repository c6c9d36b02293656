"""Identification: plant files that refuse bad input, the paper's targets, and a recorded round trip."""

import json
import math
import subprocess
import sys

import pytest

from common.config import ConfigError
from master.scenario import ScenarioConfig
from slave.sim.plant import MachineConfig, PAPER_PLANT, TEXTBOOK_PLANT, default_plant, load_plant, loads_plant, write_plant
from teleforce.identify.params import Model, apply, resolve
from teleforce.identify.recording import load_recording
from teleforce.identify.targets import load_targets

CLI = [sys.executable, "-m", "teleforce.cli"]


def _cli(*args, timeout=900):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def test_shipped_plants_load_and_the_default_is_the_papers_machine():
    assert default_plant() == load_plant(PAPER_PLANT)
    assert load_plant(TEXTBOOK_PLANT) == MachineConfig()
    paper = default_plant()
    assert paper.concrete.width_m == 0.20 and paper.foam.width_m == 0.16  # the faces the paper's D says
    out = _cli("plant", "show")
    assert out.returncode == 0 and loads_plant(out.stdout) == default_plant()


@pytest.mark.parametrize("edit, named", [
    (("[foam]\n", "[foam]\nmodulus_pa = 3.0\n"), "modulus_pa"),  # unknown key
    (("e_pa = 100000.0", "e_pa = 1e12"), "e_pa"),  # outside its physical bounds
    (("mass_kg = 40.0", 'mass_kg = "heavy"'), "glove.mass_kg"),  # wrong type
    (("across = 0\ne_pa", "across = 5\ne_pa"), "across"),  # no such dimension
])
def test_a_bad_plant_file_is_refused_naming_the_key(tmp_path, edit, named):
    text = TEXTBOOK_PLANT.read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ConfigError, match=named):
        load_plant(bad)
    out = _cli("experiment", "paper", "--out", str(tmp_path / "x"), "--plant", str(bad), "--no-plots")
    assert out.returncode == 2 and named in out.stderr and "config error" in out.stderr
    assert not (tmp_path / "x").exists()  # nothing ran on a half-loaded plant


def test_a_bad_targets_file_is_refused_naming_the_key(tmp_path):
    text = (PAPER_PLANT.parent.parent.parent / "teleforce/identify/paper-targets.toml").read_text()
    for old, new, named in (('metric = "compression_m"', 'metric = "closing"', "metric"),
                            ("tolerance = 0.25", "tolerance = -1.0", "tolerance"),
                            ("seed = 0", "seeds = 0", "seeds")):
        bad = tmp_path / "t.toml"
        bad.write_text(text.replace(old, new, 1))
        with pytest.raises(ConfigError, match=named):
            load_targets(bad)
    out = _cli("identify", "--targets", str(bad), "--out", str(tmp_path / "id"))
    assert out.returncode == 2 and "seeds" in out.stderr


def test_unknown_free_parameters_are_refused():
    model = Model(default_plant(), ScenarioConfig())
    with pytest.raises(ConfigError, match="valve_gain"):
        resolve(model, "glove.valve_gain")
    with pytest.raises(ConfigError, match="face index"):
        resolve(model, "foam.across")


def test_the_laws_unpublished_gain_can_be_freed_and_stays_out_of_the_plant():
    model = Model(default_plant(), ScenarioConfig())
    free = resolve(model, "law.k_p")
    assert (free.prior, free.lo, free.hi) == (model.law.k_p, 0.0, 20.0)
    fitted = apply(model, [free], [2.0])
    assert fitted.law.k_p == pytest.approx(2.0 * model.law.k_p) and fitted.plant == model.plant
    assert apply(model, [free], [1e3]).law.k_p == 20.0  # held to its bounds


def test_the_slave_servos_authority_can_be_freed_and_is_what_the_scenario_runs_with():
    """``servo.integral_limit`` (how much spool the slave's servo may hold against a load) is a
    parameter of the slave, not of the plant; the targets' scenario runs with the fitted one, and
    with less authority the squeezed tyre slows the piston, and is felt, earlier."""
    from slave.servo import ServoConfig
    from teleforce.experiments.paper import TARGETS
    from teleforce.identify.objective import run_scenario
    from teleforce.identify.targets import load_targets

    model = Model(default_plant(), ScenarioConfig())
    free = resolve(model, "servo.integral_limit")
    assert (free.prior, free.lo, free.hi) == (ServoConfig().integral_limit, 0.0, 1.0)
    fitted = apply(model, [free], [0.5])
    assert fitted.servo.integral_limit == pytest.approx(0.5 * free.prior) and fitted.plant == model.plant
    targets = load_targets(TARGETS)
    tyre = {}
    for m in (model, fitted):
        runs = run_scenario(targets, m.plant, m.scenario, m.law, m.servo)
        tyre[m.servo.integral_limit] = runs["conventional"][0]["tyre"]["felt_at"]["f_s_n"]
    assert tyre[fitted.servo.integral_limit] < tyre[model.servo.integral_limit] - 200.0, tyre


def test_a_fit_can_start_from_an_earlier_one_with_parameters_set_apart(tmp_path):
    """--start DIR takes an earlier identification's plant, sticks, K_p and servo as the start;
    --start-at NAME=VALUE sets a path apart, inside its bounds, or is refused naming it."""
    from common.law_config import ControlLawConfig
    from slave.servo import ServoConfig
    from teleforce.identify.params import with_values
    from teleforce.identify.report import start_of

    prior = Model(load_plant(TEXTBOOK_PLANT), ScenarioConfig(grasp_stick=0.3), ControlLawConfig(), ServoConfig())
    write_plant(tmp_path / "plant.toml", default_plant())
    (tmp_path / "report.json").write_text(json.dumps({
        "scenario": {"grasp_stick": 0.21, "improved_grasp_stick": 0.12}, "law": {"k_p": 1.5},
        "servo": {"integral_limit": 0.4}}))
    start = start_of(tmp_path, prior)
    assert start.plant == default_plant() and start.law.k_p == 1.5 and start.servo.integral_limit == 0.4
    assert (start.scenario.grasp_stick, start.scenario.improved_grasp_stick) == (0.21, 0.12)
    assert start.law.t_s == prior.law.t_s and start.servo.kp_per_mps == prior.servo.kp_per_mps
    moved = with_values(start, {"servo.integral_limit": 0.3, "foam.e_pa": 9.0e4})
    assert moved.servo.integral_limit == pytest.approx(0.3) and moved.plant.foam.e_pa == pytest.approx(9.0e4)
    with pytest.raises(ConfigError, match="servo.integral_limit"):
        with_values(start, {"servo.integral_limit": 1.5})
    with pytest.raises(ConfigError, match="not the output"):
        start_of(tmp_path / "elsewhere", prior)
    out = _cli("identify", "--targets", "teleforce/identify/paper-targets.toml", "--start", str(tmp_path),
               "--plant", str(TEXTBOOK_PLANT), "--out", str(tmp_path / "id"))
    assert out.returncode == 2 and "--start" in out.stderr and "--plant" in out.stderr, out.stderr


def test_a_recording_fits_only_the_plant(tmp_path):
    """--from replays recorded valve commands: the operator, the law and the servo are not in it."""
    out = _cli("identify", "--from", str(tmp_path / "never-read.mcap"), "--free", "glove.valve_k,servo.integral_limit",
               "--out", str(tmp_path / "id"))
    assert out.returncode == 2 and "servo.integral_limit" in out.stderr and "--targets" in out.stderr, out.stderr
    assert not (tmp_path / "id").exists()


def test_start_points_are_seeded_and_inside_the_bounds():
    import numpy as np

    from teleforce.identify.fit import START_FACTOR, start_points

    lo, hi = np.array([-np.inf, np.log(0.5), -0.1]), np.array([np.log(100.0), np.log(2.0), 0.1])
    a, b = start_points(lo, hi, 16), start_points(lo, hi, 16)
    assert a.shape == (16, 3) and (a == b).all()
    assert (a >= np.maximum(lo, -np.log(START_FACTOR))).all() and (a <= np.minimum(hi, np.log(START_FACTOR))).all()
    assert start_points(lo, hi, 0).shape == (0, 3)


class _Tread:
    """Residuals that a limit above 0.5 never reaches: flat at the prior 1, lowest at 0.3."""

    def __call__(self, x):
        import numpy as np

        return np.array([(min(math.exp(x[0]), 0.5) - 0.3) / 0.01, 0.0])


def test_a_parameter_on_a_flat_tread_is_probed_across_its_spread():
    """No residual moves at the prior, so a descent alone stays there; the probes find the slope."""
    from teleforce.identify.fit import fit
    from teleforce.identify.params import Free

    result = fit(_Tread(), [Free("servo.integral_limit", 1.0, 0.01, 10.0)], noise_residuals=False, workers=1,
                 max_iterations=20)
    assert result.values[0] == pytest.approx(0.3, rel=0.01), result.values
    assert result.determined == [True]


def test_a_recording_without_the_needed_channels_is_refused(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "run.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        schema = w.register_schema("State", "jsonschema", b"{}")
        channel = w.register_channel("teleforce/ex5/state", "json", schema)
        state = {"stamp_ns": 1, "y_s_m": [0, 0, 0, 0], "f_s_n": [0, 0, 0, 0], "d_m": 0.7, "safety": "running"}
        w.add_message(channel, log_time=1, data=json.dumps(state).encode(), publish_time=1)
        w.finish()
    with pytest.raises(ConfigError, match="ydot_s_mps, spool"):
        load_recording(path)
    (tmp_path / "junk.mcap").write_bytes(b"not a recording")
    with pytest.raises(ConfigError, match="not a readable MCAP"):
        load_recording(tmp_path / "junk.mcap")


@pytest.mark.long
@pytest.mark.offline
def test_the_shipped_paper_plant_is_the_fit_of_its_targets():
    """The shipped machine, operator and servo are a least-squares optimum of paper-targets.toml: a
    descent started there stays within each parameter's σ and finds no better cost, and every
    figure lands within its tolerance. (How it was found, a refinement with the servo started at
    0.3 that takes half a minute, and what an identification from the prior gives: docs/paper.md.)"""
    from common.law_config import ControlLawConfig
    from teleforce.identify.fit import fit
    from teleforce.identify.params import resolve
    from teleforce.identify.objective import TargetsObjective
    from teleforce.identify.targets import load_targets

    targets = load_targets("teleforce/identify/paper-targets.toml")
    shipped = Model(load_plant(PAPER_PLANT), ScenarioConfig(), ControlLawConfig())
    free = [resolve(shipped, n) for n in targets.free]
    result = fit(TargetsObjective(targets, shipped, tuple(free)), free, noise_residuals=False, max_iterations=8)
    for f, x, sigma in zip(free, result.x, result.sigma_x):
        assert abs(x) <= max(sigma if math.isfinite(sigma) else math.inf, 0.01), (f.path, math.exp(x), sigma)
    cost = lambda r: 0.5 * float(r @ r)  # noqa: E731
    assert cost(result.residuals) >= 0.9 * cost(result.prior_residuals)
    outside = [t.name for t, r in zip(targets.target, result.prior_residuals) if abs(r) > 1.0]
    assert outside == [], outside


def _identified_from_a_demo(tmp_path, truth: dict, port: int, *demo_args) -> dict:
    """A demo recorded on the default machine with ``truth``'s factors applied, identified from the
    recording alone with ``truth``'s parameters freed: name -> factor of those it determined."""
    model = Model(default_plant(), ScenarioConfig())
    plant_path = tmp_path / "machine.toml"
    write_plant(plant_path, apply(model, [resolve(model, n) for n in truth], list(truth.values())).plant)
    demo = _cli("demo", "--out", str(tmp_path / "demo"), "--control", "conventional", "--plant", str(plant_path),
                "--quiet", "--port", str(port), "--can-port", str(43000 + port % 1000), "--http-port",
                str(8000 + port % 1000), *demo_args, timeout=300)
    assert demo.returncode == 0, demo.stderr[-2000:]
    out = _cli("identify", "--from", str(tmp_path / "demo" / "run.mcap"), "--free", ",".join(truth),
               "--out", str(tmp_path / "id"))
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads((tmp_path / "id" / "report.json").read_text())
    return {p["name"]: p["factor"] for p in report["parameters"] if p["determined"]}


def test_a_short_recording_gives_back_the_gloves_valve_and_friction(tmp_path):
    """The round trip below at the quick tier's size: 20 s of a demo (free motion and the first
    grasp) on a machine with friction ×1.3 and valve flow gain ×0.8, two parameters freed."""
    truth = {"glove.friction": 1.3, "glove.valve_k": 0.8}
    determined = _identified_from_a_demo(tmp_path, truth, 7494, "--duration", "20")
    assert set(determined) == set(truth), determined
    for name, factor in determined.items():
        assert factor == pytest.approx(truth[name], rel=0.10), (name, factor)


@pytest.mark.long
@pytest.mark.full_size
def test_round_trip_identifies_a_recorded_machine(tmp_path):
    """A demo on a machine with known parameter errors, recorded; identified from the recording
    alone. In CI at a smaller size: ``test_a_short_recording_gives_back_the_gloves_valve_and_friction``."""
    truth = {"glove.friction": 1.3, "foam.e_pa": 2.0, "glove.valve_k": 0.8}
    determined = _identified_from_a_demo(tmp_path, truth, 7493)
    assert {"glove.friction", "glove.valve_k"} <= set(determined), determined
    for name, factor in determined.items():
        assert factor == pytest.approx(truth[name], rel=0.10), (name, factor)
    assert (tmp_path / "id" / "plant.toml").exists() and (tmp_path / "id" / "fit.png").exists()
