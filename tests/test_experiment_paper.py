"""End to end: `teleforce experiment paper` as a user runs it, and what the paper reports."""

import csv
import json
import subprocess
import sys

import pytest

from slave.sim.plant import default_plant
from master.scenario import stepwise_peaks
from teleforce.experiments.paper import COLUMNS

def _paper(out, *extra):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "paper", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    with (out / "timeline.csv").open() as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames
        rows = list(reader)
    return out, proc.stdout, summary, header, rows


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The default: the paper's machine as identified."""
    return _paper(tmp_path_factory.mktemp("paper"))


def test_outputs_and_columns(run):
    out, stdout, summary, header, rows = run
    assert tuple(header) == COLUMNS
    assert {r["control"] for r in rows} == {"conventional", "improved"}
    assert {r["phase"] for r in rows} == {"A", "B", "C1", "C2", "C3", "C4", "D"}
    assert {r["object_class"] for r in rows} <= {"none", "undetermined", "soft", "hard"}
    for control in ("conventional", "improved"):
        s = summary[control]
        assert s["cycles"] == sum(r["control"] == control for r in rows)
        assert s["sim_time_s"] > 30 and s["wall_time_s"] > 0
        for obj in ("concrete", "tyre", "foam", "foam_stepwise"):
            felt = s[obj]["felt_at"]
            assert felt is not None, (control, obj)
            assert set(felt) >= {"t_s", "compression_m", "D", "f_s_n", "f_s_rise_n"}
            peak = s[obj]["peak"]
            assert set(peak) == {"compression_m", "f_s_rise_n", "D"}, (control, obj)
            assert peak["compression_m"] >= felt["compression_m"] and peak["f_s_rise_n"] >= felt["f_s_rise_n"]
    assert "foam" in stdout and "x real time" in stdout


def test_figures_are_real_pngs(run):
    import matplotlib.image as mpimg

    out = run[0]
    for control in ("conventional", "improved"):
        path = out / f"fig-{control}.png"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        h, w = mpimg.imread(path).shape[:2]
        assert w > 800 and h > 600


def test_improved_feels_the_soft_objects_where_the_paper_does(run):
    """Fig. 10: the tyre and the foam felt at d* − d = d_t (20 mm, here within 25 %) at small force
    rises (0.5 and 0.16 kN, within 50 %); the conventional run felt the foam almost crushed."""
    s = run[2]
    conv, impr = s["conventional"]["foam"]["felt_at"], s["improved"]["foam"]["felt_at"]
    for obj, rise_n in (("tyre", 500.0), ("foam", 160.0)):
        felt = s["improved"][obj]["felt_at"]
        assert abs(felt["compression_m"] - 0.020) <= 0.25 * 0.020, (obj, felt)
        assert abs(felt["f_s_rise_n"] - rise_n) <= 0.5 * rise_n, (obj, felt)
    assert impr["compression_m"] < 0.3 * conv["compression_m"]
    width = default_plant().foam.width_m
    assert conv["object_compression_m"] > 0.5 * width and impr["object_compression_m"] < 0.5 * conv["object_compression_m"]
    assert impr["f_s_n"] < 0.5 * conv["f_s_n"]


@pytest.fixture(scope="module")
def contact_run(tmp_path_factory):
    """The reading beyond the paper: T_s whenever T > 0, felt at first contact."""
    out = tmp_path_factory.mktemp("paper-contact")
    (out / "law.toml").write_text('[law]\nnoticeable_torque = "contact"\n')
    return _paper(out, "--config", str(out / "law.toml"), "--control", "improved", "--no-plots")


def test_the_contact_reading_feels_the_foam_at_once(run, contact_run):
    """Reading contact: the foam felt at under a tenth of the conventional closing, barely deformed."""
    conv, impr = run[2]["conventional"]["foam"]["felt_at"], contact_run[2]["improved"]["foam"]["felt_at"]
    assert impr["compression_m"] < 0.1 * conv["compression_m"]
    width = default_plant().foam.width_m
    assert conv["object_compression_m"] > 0.5 * width and impr["object_compression_m"] < 0.1 * width
    assert impr["f_s_n"] < 0.5 * conv["f_s_n"]


@pytest.fixture(scope="module")
def seeds():
    """The improved run at sensor-noise seeds 0–4, in simulated time."""
    from common.law_config import ControlLawConfig
    from teleforce.experiments.paper import run_control

    return {seed: run_control("improved", ControlLawConfig(), seed)[1] for seed in range(5)}


def test_gain_larger_the_softer_the_object_at_every_seed(seeds):
    """The paper's headline (Fig. 10(d)): k_tm foam > tyre > concrete = 1."""
    for seed, s in seeds.items():
        assert s["concrete"]["k_tm"] == 1 and s["concrete"]["class"] == "hard", seed
        assert s["tyre"]["class"] == "soft" and s["foam"]["class"] == "soft", seed
        assert s["foam"]["k_tm"] > s["tyre"]["k_tm"] > 1, (seed, s["foam"]["k_tm"], s["tyre"]["k_tm"])


def test_gains_within_a_factor_of_two_of_the_papers(seeds):
    """k_tm 5 (tyre), 25 (foam), 22 (stepwise squeeze): predicted, never fitted."""
    for seed, s in seeds.items():
        for obj, paper in (("tyre", 5), ("foam", 25), ("foam_stepwise", 22)):
            assert paper / 2 <= s[obj]["k_tm"] <= paper * 2, (seed, obj, s[obj]["k_tm"])


def _step_peaks(rows, control):
    """The largest |T_r| of each step (a squeeze and its hold) of the stepwise squeeze, C4."""
    from teleforce.experiments.latency_sim import STEP_PERIOD_S

    c4 = [(float(r["t_s"]), float(r["T_r"])) for r in rows if r["control"] == control and r["phase"] == "C4"
          and r["gesture"] == "stepwise squeeze"]
    return stepwise_peaks(c4, STEP_PERIOD_S)


def test_reaction_rises_in_steps_during_the_stepwise_squeeze(run):
    """Fig. 10(c), C4: squeezing on from the foam's surface, the reaction is felt at every step and
    rises at every step. Under conventional control (Fig. 9(c)) the first steps are not felt: T'_r
    appears only once the foam is almost completely crushed (D' within the C3 target's 0.05 ±0.05),
    and then rises fast (the paper gives no count of the unfelt steps)."""
    rows, summary = run[4], run[2]
    improved = _step_peaks(rows, "improved")
    assert len(improved) >= 4 and all(p >= 0.17 for p in improved), improved
    assert all(b > a + 0.01 or b >= 0.999 for a, b in zip(improved, improved[1:])), improved
    conventional = _step_peaks(rows, "conventional")
    assert conventional[0] < 0.17 and max(conventional) >= 0.999, conventional
    assert summary["conventional"]["foam_stepwise"]["felt_at"]["D"] <= 0.10, summary["conventional"]["foam_stepwise"]


def test_one_control_only(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "paper", "--out", str(tmp_path),
                           "--control", "improved", "--no-plots"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "improved" in summary and "conventional" not in summary
    assert not list(tmp_path.glob("*.png"))


@pytest.fixture(scope="module")
def paper_runs():
    """The shipped machine, law and operator, run as the identification runs them."""
    from common.law_config import ControlLawConfig
    from master.scenario import ScenarioConfig
    from teleforce.identify.objective import run_scenario
    from teleforce.identify.targets import load_targets

    targets = load_targets("teleforce/identify/paper-targets.toml")
    return targets, run_scenario(targets, default_plant(), ScenarioConfig(), ControlLawConfig())


def _labels():
    from teleforce.identify.targets import load_targets

    return [t.name for t in load_targets("teleforce/identify/paper-targets.toml").target]


@pytest.mark.parametrize("label", _labels())
def test_the_default_machine_meets_the_papers_forces_and_closings(paper_runs, label):
    """paper-targets.toml against the shipped defaults: the conventional run's figures within 25 %
    (D' ±0.05), the improved run's closings within 25 % and forces within 50 %, T = 0 in free motion."""
    from teleforce.identify.targets import simulated

    targets, runs = paper_runs
    t = next(t for t in targets.target if t.name == label)
    v = simulated(targets, t, runs)
    loose = 2.0 if targets.control_of(t) == "improved" and t.metric in ("f_s_rise_n", "f_s_n") else 1.0
    assert v is not None and abs(v - t.value) <= loose * t.scale + 1e-12, v


def test_t_stays_zero_in_free_motion_under_both_controls(paper_runs):
    assert [paper_runs[1][c][1] for c in ("conventional", "improved")] == [0.0, 0.0]
