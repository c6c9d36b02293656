"""End to end: `teleforce experiment paper` as a user runs it, and what the paper reports."""

import csv
import json
import subprocess
import sys

import pytest

from slave.sim.plant import TEXTBOOK_PLANT, default_plant
from machines import on_both_machines
from master.scenario import stepwise_holds
from teleforce.experiments.paper import COLUMNS

# The first wave's machine and operator: the textbook plant, closing at Y_m = 0.3.
TEXTBOOK = ("--plant", str(TEXTBOOK_PLANT), "--grasp-stick", "0.3")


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


@pytest.fixture(scope="module")
def textbook_run(tmp_path_factory):
    return _paper(tmp_path_factory.mktemp("paper-textbook"), *TEXTBOOK)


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


def test_improved_feels_the_foam_with_far_less_compression(run):
    s = run[2]
    conv, impr = s["conventional"]["foam"]["felt_at"], s["improved"]["foam"]["felt_at"]
    assert impr["compression_m"] < 0.1 * conv["compression_m"]
    # Conventional: felt only once the foam is almost crushed; improved: with it barely deformed.
    width = default_plant().foam.width_m
    assert conv["object_compression_m"] > 0.5 * width and impr["object_compression_m"] < 0.1 * width
    assert impr["f_s_n"] < 0.5 * conv["f_s_n"]


@on_both_machines("run", "textbook_run", "the tyre gets k_tm 4 and the foam 3: at 2 cm of closing the fitted "
                  "tyre and foam push alike, which the conventional figures (all taken later in the grasp) leave open")
def test_gain_larger_for_foam_than_tyre_and_one_for_concrete(which, request):
    s = request.getfixturevalue(which)[2]["improved"]
    assert s["concrete"]["k_tm"] == 1 and s["concrete"]["class"] == "hard"
    assert s["tyre"]["class"] == "soft" and s["foam"]["class"] == "soft"
    assert s["foam"]["k_tm"] > s["tyre"]["k_tm"] > 1


def _holds(rows, control):
    return stepwise_holds((r["phase"], float(r["Y_m"]), r["object_class"] != "none", float(r["T_r"]))
                          for r in rows if r["control"] == control)


@on_both_machines("run", "textbook_run", "the reaction rises at each of six steps, but the first by 0.028 "
                  "(0.18 to 0.21), not more than 0.03")
def test_reaction_rises_in_steps_during_the_stepwise_squeeze(which, request):
    rows = request.getfixturevalue(which)[4]
    improved = _holds(rows, "improved")
    assert len(improved) >= 3
    assert all(b > a + 0.03 for a, b in zip(improved, improved[1:])), improved
    assert improved[0] >= 0.17  # every step is felt, from the first
    conventional = _holds(rows, "conventional")
    assert sum(t < 0.17 for t in conventional) >= 2, conventional  # nothing felt for several steps


def test_one_control_only(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "paper", "--out", str(tmp_path),
                           "--control", "improved", "--no-plots"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "improved" in summary and "conventional" not in summary
    assert not list(tmp_path.glob("*.png"))
