"""`teleforce calibrate f-pre` recovers the simulator's free-motion curve and keeps T at 0."""

import subprocess
import sys

import numpy as np
import pytest

from common.config import from_mapping, load_toml
from common.law_config import ControlLawConfig
from slave.sim.hydraulics import FrictionCurve
from teleforce.experiments.calibrate import calibrate, free_motion_trips

pytestmark = pytest.mark.offline  # simulated time only: .ci/run runs these two at a time


@pytest.fixture(scope="module")
def result():
    return calibrate(ControlLawConfig())


@pytest.mark.long
def test_fit_comes_back_close_to_the_simulators_curve(result):
    truth = FrictionCurve()
    for v in np.linspace(0.005, 0.1, 20):
        assert np.polyval(result.fitted.expand_n, v) == pytest.approx(truth.magnitude_n(v), abs=40.0)
    for v in np.linspace(-0.07, -0.005, 20):
        assert np.polyval(result.fitted.contract_n, v) == pytest.approx(-truth.magnitude_n(v), abs=40.0)


@pytest.mark.long
def test_offset_was_raised_until_free_motion_stays_ungrasped(result):
    assert result.trips_per_iteration[0] > 0 and result.trips_per_iteration[-1] == 0
    assert result.curve.expand_n[2] > result.fitted.expand_n[2]
    assert result.curve.contract_n[2] < result.fitted.contract_n[2]
    # a free-motion run with other sensor noise than the calibration's also stays at T = 0
    assert free_motion_trips(ControlLawConfig(f_pre=result.curve), seed=11) == (0, 0)


@pytest.mark.long
def test_cli_writes_a_config_the_experiment_reads(tmp_path):
    out = tmp_path / "host.toml"
    out.write_text('[law]\nmode = "conventional"\n')
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "calibrate", "f-pre", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    law = from_mapping(ControlLawConfig, load_toml(out)["law"])
    assert law.mode == "conventional"  # the file's other keys are kept
    assert law.f_pre != ControlLawConfig().f_pre
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "paper", "--out",
                           str(tmp_path / "run"), "--config", str(out), "--no-plots", "--control", "improved"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
