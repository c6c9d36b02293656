"""`teleforce bringup --yes` against the simulated machine, as a technician would run it on iron:
the whole checklist on each shipped profile, and a miswired machine found, named and corrected."""

import json
import subprocess
import sys
import time

import pytest

from conftest import ENV, free_can_port


def bringup(tmp_path, name, profile=None, sim_flags=(), bringup_profile=None):
    """Run the simulated machine (``sim_flags``) and the bring-up against it; (exit code, report, stdout)."""
    port = str(free_can_port())
    prof = ["--profile", profile] if profile else []
    sim = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "sim", "--no-zenoh", "--can-port", port, *prof,
                            *sim_flags], stderr=subprocess.DEVNULL, env=ENV)
    out = tmp_path / name
    try:
        time.sleep(1.5)
        used = ["--profile", str(bringup_profile)] if bringup_profile else prof
        proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "bringup", "--yes", "--can-port", port, *used,
                               "--out", str(out)], capture_output=True, text=True, timeout=120, env=ENV)
    finally:
        sim.terminate()
        sim.wait(timeout=15)
    report = json.loads((out / "bringup.json").read_text()) if (out / "bringup.json").exists() else None
    return proc.returncode, report, proc.stdout + proc.stderr, out


@pytest.mark.parametrize("profile", ["j1939", "canopen"])  # teleforce's own: the corrected runs below
def test_the_whole_checklist_passes_on_each_shipped_profile(tmp_path, profile):
    code, report, output, out = bringup(tmp_path, "run", profile)
    assert code == 0 and report["passed"], output
    steps = {s["step"]: s for s in report["steps"]}
    assert list(steps) == ["bus", "devices", "sensors", "jog glove", "jog swing", "jog boom", "jog arm",
                           "driver timeouts"]
    assert steps["bus"]["measured"]["error_frames"] == 0
    for axis in ("glove", "swing", "boom", "arm"):
        jog = steps[f"jog {axis}"]["measured"]
        assert jog["moved_m"] * jog["command"] > 0 and abs(jog["after_release_m"]) < 0.001
    assert all(20.0 < t <= steps["driver timeouts"]["measured"]["limit_ms"]
               for t in steps["driver timeouts"]["measured"]["neutral_after_ms"].values())
    assert (out / "bringup.md").read_text().startswith("# Bring-up of") and report["corrections"] == []


@pytest.mark.parametrize("flag, finds", [("--reverse-stroke", "the stroke sensor counts backwards"),
                                         ("--reverse-valve", "the valve is plumbed reversed")])
def test_a_miswired_axis_stops_the_checklist_and_its_correction_makes_the_next_run_pass(tmp_path, flag, finds):
    code, report, output, out = bringup(tmp_path, "first", sim_flags=(flag, "boom"))
    assert code == 1 and not report["passed"], output
    assert report["steps"][-1]["step"] == "jog boom" and not report["steps"][-1]["passed"]
    assert report["corrections"] == [report["corrections"][0]] and report["corrections"][0].startswith("boom: " + finds)
    assert "boom" in report["steps"][-1]["check"]
    code, report, output, _ = bringup(tmp_path, "again", sim_flags=(flag, "boom"), bringup_profile=out / "profile.toml")
    assert code == 0 and report["passed"] and len(report["steps"]) == 8, output  # the whole checklist
