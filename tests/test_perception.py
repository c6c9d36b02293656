"""`teleforce calibrate perception --simulated` finds the simulated operator's threshold within one step."""

import subprocess
import sys

import pytest

from common.config import from_mapping, load_toml
from common.law_config import ControlLawConfig
from master.perception import PerceptionConfig, SimulatedFeeler, Staircase, calibrate_simulated


@pytest.mark.parametrize("threshold", [0.05, 0.17, 0.233, 0.4])
@pytest.mark.parametrize("seed", [0, 1])
def test_finds_the_threshold_within_one_step(threshold, seed):
    cfg = PerceptionConfig()
    stairs = calibrate_simulated(cfg, SimulatedFeeler(threshold=threshold, seed=seed))
    assert len(stairs.readings) == 5
    assert threshold <= stairs.t_s + 1e-9 <= threshold + cfg.step + 1e-9


def test_a_slow_operator_overshoots_by_the_steps_their_reaction_spans():
    cfg = PerceptionConfig(step_s=0.05)
    stairs = calibrate_simulated(cfg, SimulatedFeeler(threshold=0.17, reaction_s=0.2, reaction_jitter_s=0.0))
    assert stairs.t_s == pytest.approx(0.17 + 4 * cfg.step)  # the reading is honest about the delay


def test_an_operator_who_never_feels_it_is_an_error():
    with pytest.raises(RuntimeError, match="never pressed"):
        calibrate_simulated(PerceptionConfig(), SimulatedFeeler(threshold=2.0))


def test_torque_rests_between_runs():
    s = Staircase(PerceptionConfig(rest_s=1.0))
    assert s.torque(0.5, False) == 0.0 and s.torque(1.0, False) == pytest.approx(0.01)
    assert s.torque(1.6, True) == 0.0 and s.readings == [pytest.approx(0.02)]
    assert s.torque(2.0, False) == 0.0  # resting


def test_cli_writes_t_s(tmp_path):
    out = tmp_path / "host.toml"
    out.write_text('[law]\nmode = "conventional"\n')
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "calibrate", "perception", "--simulated",
                           "--operator-threshold", "0.21", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    law = from_mapping(ControlLawConfig, load_toml(out)["law"])
    assert law.mode == "conventional" and 0.21 <= law.t_s <= 0.22 + 1e-9
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "calibrate", "perception", "--joystick-index", "7"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no joystick at index 7" in proc.stderr


def test_the_staircase_through_the_sdl_backend_with_a_virtual_stick():
    """The real-stick path: torque to the haptics, the press read from the stick's button."""
    sdl = pytest.importorskip("master.joystick_sdl")
    from master.operator import LinkStatus
    from master.perception import calibrate_device

    index = sdl.attach_virtual(n_axes=4, n_buttons=4)
    haptics = sdl.FakeHaptics()
    stick = sdl.SdlJoystick(sdl.JoystickConfig(device_index=index), haptics=(haptics,))
    clock = [0.0]
    feeler = SimulatedFeeler(threshold=0.12, seed=3)

    def sleep(dt):  # fake time; the "hand" feels the level sent to the glove axis' motor and presses
        clock[0] += dt
        level = abs(haptics.levels.get(stick.cfg.mapping[0].device_axis, 0)) / sdl.FULL
        sdl.set_virtual(index, buttons={2: feeler.pressed(clock[0], level)})

    try:
        stairs = calibrate_device(PerceptionConfig(), stick, 0, 2, lambda: clock[0], sleep,
                                  LinkStatus("", False, "ok", False, "running", ()))
        assert 0.12 <= stairs.t_s <= 0.13 + 1e-9 and len(stairs.readings) == 5
        assert haptics.levels[stick.cfg.mapping[0].device_axis] == 0  # the push is off at the end
    finally:
        stick.close()
        sdl.detach_virtual(index)
