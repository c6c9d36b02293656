"""`teleforce bringup --yes` against the simulated machine, as a technician would run it on iron:
the whole checklist on each shipped profile (the glove's f_pre fitted on it), a miswired machine
found, named and corrected, and the glove's and the boom's f_pre fitted through a corrected
profile. The simulated machine plays one on its stand (``--free-space``); the free grasping
sweeps run at three or four speeds to keep the tests short."""

import json
import subprocess
import sys
import time

import pytest

from conftest import ENV, free_can_port


FAST_F_PRE = ("--f-pre-speeds", "0.2,0.4,0.6,1")  # four speeds: the friction curve's shape
GLOVE_ONLY = ("--f-pre", "glove", "--f-pre-speeds", "0.3,0.6,1")


def bringup(tmp_path, name, profile=None, sim_flags=(), bringup_profile=None, flags=GLOVE_ONLY, timeout_s=120):
    """Run the simulated machine (``sim_flags``) and the bring-up (``flags``) against it; (exit code,
    report, stdout, the output directory)."""
    port = str(free_can_port())
    prof = ["--profile", profile] if profile else []
    sim = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "sim", "--no-zenoh", "--free-space", "--can-port", port,
                            *prof, *sim_flags], stderr=subprocess.DEVNULL, env=ENV)
    out = tmp_path / name
    try:
        time.sleep(1.5)
        used = ["--profile", str(bringup_profile)] if bringup_profile else prof
        proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "bringup", "--yes", "--can-port", port, *used,
                               "--out", str(out), *flags], capture_output=True, text=True, timeout=timeout_s, env=ENV)
    finally:
        sim.terminate()
        sim.wait(timeout=15)
    report = json.loads((out / "bringup.json").read_text()) if (out / "bringup.json").exists() else None
    return proc.returncode, report, proc.stdout + proc.stderr, out


# teleforce's own: the corrected runs below; CANopen's in the long tier (the quick tier's time)
@pytest.mark.parametrize("profile", ["j1939", pytest.param("canopen", marks=pytest.mark.long)])
def test_the_whole_checklist_passes_on_each_shipped_profile(tmp_path, profile):
    code, report, output, out = bringup(tmp_path, "run", profile)
    assert code == 0 and report["passed"], output
    steps = {s["step"]: s for s in report["steps"]}
    assert list(steps) == ["bus", "devices", "sensors", "jog glove", "jog swing", "jog boom", "jog arm",
                           "driver timeouts", "f_pre glove"]
    assert steps["bus"]["measured"]["error_frames"] == 0
    for axis in ("glove", "swing", "boom", "arm"):
        jog = steps[f"jog {axis}"]["measured"]
        assert jog["moved_m"] * jog["command"] > 0 and abs(jog["after_release_m"]) < 0.001
    assert all(20.0 < t <= steps["driver timeouts"]["measured"]["limit_ms"]
               for t in steps["driver timeouts"]["measured"]["neutral_after_ms"].values())
    assert (out / "bringup.md").read_text().startswith("# Bring-up of") and report["corrections"] == []
    assert steps["f_pre glove"]["measured"]["trips_per_offset_step"][-1] == 0
    assert "[law.f_pre]" in (out / "law.toml").read_text()


def the_gloves_fit_is_the_machines_friction(fitted):
    """The glove's quadratics fitted on the machine (teleforce's own profile, whose sensors and
    valve commands are the finest: J1939's 0.4 % flow steps make the servo dither): the simulated
    plant's friction over the speeds swept (the paper's f_pre curve less its margin)."""
    from common.axes import GLOVE
    from slave.sim.plant import default_plant

    friction = default_plant().cylinders[GLOVE].friction

    def at(c, ydot):
        return c[0] * ydot * ydot + c[1] * ydot + c[2]

    for w in (0.02, 0.04, 0.06):  # m/s: sticks 0.2 to 1 through the servo, both ways
        assert abs(at(fitted["expand"], w) - friction.magnitude_n(w)) < 100.0, (fitted, friction)
        assert abs(at(fitted["contract"], -w) + friction.magnitude_n(-w)) < 100.0, (fitted, friction)


# The quick tier finds the reversed sensor; the long tier the reversed valve, and fits the glove's
# and the boom's f_pre through the profile it corrected (two minutes of sweeps).
@pytest.mark.parametrize("flag, finds", [("--reverse-stroke", "the stroke sensor counts backwards"),
                                         pytest.param("--reverse-valve", "the valve is plumbed reversed",
                                                      marks=pytest.mark.long)])
def test_a_miswired_axis_stops_the_checklist_and_its_correction_makes_the_next_run_pass(tmp_path, flag, finds):
    code, report, output, out = bringup(tmp_path, "first", sim_flags=(flag, "boom"), flags=("--f-pre", "none"))
    assert code == 1 and not report["passed"], output
    assert report["steps"][-1]["step"] == "jog boom" and not report["steps"][-1]["passed"]
    assert report["corrections"] == [report["corrections"][0]] and report["corrections"][0].startswith("boom: " + finds)
    assert "boom" in report["steps"][-1]["check"]
    fits = flag == "--reverse-valve"
    again = ("--f-pre", "glove,boom", *FAST_F_PRE) if fits else ("--f-pre", "none")
    code, report, output, out = bringup(tmp_path, "again", sim_flags=(flag, "boom"), bringup_profile=out / "profile.toml",
                                        flags=again, timeout_s=240)
    assert code == 0 and report["passed"], output  # the whole checklist
    assert [s["step"] for s in report["steps"]][-3:] == (["driver timeouts", "f_pre glove", "f_pre boom"] if fits else
                                                         ["jog boom", "jog arm", "driver timeouts"])
    if fits:
        the_fit_on_the_machine_is_the_machines(report, out)
        glove = {s["step"]: s for s in report["steps"]}["f_pre glove"]
        the_gloves_fit_is_the_machines_friction(glove["measured"]["fitted_n"])


def the_fit_on_the_machine_is_the_machines(report, out):
    """The boom's f_pre fitted through the corrected profile: gravity's mass moments the
    simulated machine's masses, T 0 over the whole sweep with the offsets raised, and the law
    written loads as the master's config."""
    from slave.sim.plant import default_plant
    from teleforce.configs import law_config

    boom = {s["step"]: s["measured"] for s in report["steps"]}["f_pre boom"]
    b = default_plant().boom_arm
    q_boom, q_arm = b.boom_mass_kg * b.boom_com_m + b.arm_mass_kg * b.boom_m, b.arm_mass_kg * b.arm_com_m
    q = boom["q_kgm"]
    assert abs(q["boom"] - q_boom) < 0.05 * q_boom and abs(q["arm"] - q_arm) < 0.1 * q_arm, (q, q_boom, q_arm)
    assert boom["trips_per_offset_step"][0] > 0 and boom["trips_per_offset_step"][-1] == 0
    law = law_config(out / "law.toml")
    assert law.boom.enabled and law.boom.gravity == "compensated"
    assert law.boom.f_pre.expand_n[2] >= boom["fitted_n"]["expand"][2] - 0.1
