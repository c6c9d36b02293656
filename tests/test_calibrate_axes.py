"""`teleforce calibrate f-pre --axis`: swing, boom and arm, in five poses at eleven speeds each way.

The arm's free-motion force carries the linkage's weight, which changes sign with the pose: its
threshold only keeps T at 0 with gravity taken off, and the glove's threshold does not.
"""

import subprocess
import sys

import pytest

from common.axes import ARM
from common.config import from_mapping, load_toml
from common.law_config import ControlLawConfig
from slave.sim.plant import default_plant
from teleforce.experiments.calibrate_axes import (POSE_FRACTIONS, SPEEDS, axis_law, calibrate_axis, free_motion_trips,
                                                  in_free_space)

pytestmark = pytest.mark.offline  # simulated time only: .ci/run runs these two at a time


@pytest.fixture(scope="module")
def arm():
    return calibrate_axis(ARM, ControlLawConfig())


@pytest.mark.long
def test_the_fit_finds_the_arms_mass_moment(arm):
    plant = default_plant().boom_arm
    assert arm.law.enabled and arm.law.gravity == "compensated"
    assert arm.law.q_arm_kgm == pytest.approx(plant.arm_mass_kg * plant.arm_com_m, rel=0.05)


@pytest.mark.long
def test_after_calibration_free_motion_in_every_pose_at_every_speed_gives_no_reaction(arm):
    assert len(POSE_FRACTIONS) == 5 and len(SPEEDS) == 11
    assert arm.trips_per_iteration[0] > 0 and arm.trips_per_iteration[-1] == 0
    plant = in_free_space(default_plant())
    law = axis_law(ControlLawConfig(), plant, ARM)
    fresh = free_motion_trips(ARM, law, plant, arm.curve, arm.law, seed=11)  # sensor noise it has not seen
    assert fresh.total == 0, fresh


@pytest.mark.long
def test_the_gloves_threshold_on_the_arm_reacts_in_free_motion(arm):
    """Why gravity matters: the glove's curve knows friction only, and the arm's weight, pulling
    one way in one pose and the other way in another, crosses it in both directions."""
    plant = in_free_space(default_plant())
    law = axis_law(ControlLawConfig(), plant, ARM)
    glove = free_motion_trips(ARM, law, plant, ControlLawConfig().f_pre, None, seed=11)
    assert glove.expand > 100 and glove.contract > 100, glove


@pytest.mark.long
def test_cli_writes_the_axis_table_the_law_reads(tmp_path):
    """The fit replaces the threshold; the file's opening comment, its other keys and the axis's
    readings (here the noticeable torque, from --config) are kept."""
    out = tmp_path / "host.toml"
    out.write_text('# the station at bay 3\n[law]\nmode = "conventional"\n[law.swing]\nnoticeable_torque = true\n')
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "calibrate", "f-pre", "--axis", "swing",
                           "--config", str(out), "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().startswith("# the station at bay 3\n")
    law = from_mapping(ControlLawConfig, load_toml(out)["law"])
    assert law.mode == "conventional" and law.f_pre == ControlLawConfig().f_pre  # the rest is kept
    assert law.swing.enabled and law.swing.f_pre.expand_n[2] > 0.0 > law.swing.f_pre.contract_n[2]
    assert law.swing.noticeable_torque and not law.swing.variable_gain
    assert not law.boom.enabled and "swing:" in proc.stdout and "[law.swing]" in proc.stdout
