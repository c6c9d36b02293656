"""The SDL2 joystick backend: SDL's own virtual joystick for input, a haptics fake for the motors."""

import pytest

sdl = pytest.importorskip("master.joystick_sdl", reason="pysdl2 is not installed")
from conftest import link_status  # noqa: E402

FRESH, STALE = link_status(fresh=True), link_status(fresh=False)


@pytest.fixture
def stick():
    """A gamepad carrying both sticks, in the layout the paper's pattern names."""
    index = sdl.attach_virtual(n_axes=4, n_buttons=4)
    haptics = sdl.FakeHaptics()
    js = sdl.SdlJoystick(sdl.JoystickConfig(device_index=index, pattern="paper"), haptics=(haptics,))
    yield index, js, haptics
    js.close()
    try:
        sdl.detach_virtual(index)
    except Exception:
        pass


def test_axes_and_buttons_reach_the_command_with_the_mapping(stick):
    index, js, _ = stick
    # the paper's pattern: glove ← axis 1 inverted, swing ← axis 0, boom ← axis 3 inverted, arm ← axis 2
    sdl.set_virtual(index, axes={0: 0.5, 1: -0.8, 2: 0.02, 3: 1.0}, buttons={0: True, 1: False})
    op = js.read(0.0, 0.5)
    dz = js.cfg.dead_zone
    assert op.y_m[0] == pytest.approx((0.8 - dz) / (1 - dz), abs=1e-3)  # inverted
    assert op.y_m[1] == pytest.approx((0.5 - dz) / (1 - dz), abs=1e-3)
    assert op.y_m[2] == pytest.approx(-1.0, abs=1e-3)
    assert op.y_m[3] == 0.0  # inside the dead zone
    assert op.enable and not op.estop
    sdl.set_virtual(index, buttons={0: False, 1: True})
    op = js.read(0.01, 0.5)
    assert not op.enable and op.estop


def test_constant_force_follows_t_r_and_stops_when_stale(stick):
    _, js, haptics = stick
    js.feedback(0.0, (0.5, -0.25, 0.0, 1.0), FRESH)
    # glove on axis 1 (inverted): −0.5 of full; swing on axis 0: −0.25; arm on axis 2: full
    assert haptics.levels[1] == -round(0.5 * sdl.FULL) and haptics.levels[0] == -round(0.25 * sdl.FULL)
    assert haptics.levels[2] == sdl.FULL and haptics.levels[3] == 0
    js.feedback(0.01, (0.9, 0.9, 0.9, 0.9), STALE)
    assert set(haptics.levels.values()) == {0}  # centring spring only


def test_the_iso_pattern_by_default_on_one_gamepad():
    """ISO 10968: left stick swing (x) and arm (y), right stick boom (y) and the glove (x)."""
    index = sdl.attach_virtual(n_axes=4, n_buttons=4)
    haptics = sdl.FakeHaptics()
    js = sdl.SdlJoystick(sdl.JoystickConfig(device_index=index), haptics=(haptics,))
    try:
        assert js.cfg.pattern == "iso"
        sdl.set_virtual(index, axes={0: 1.0, 1: -1.0, 2: -1.0, 3: 1.0})
        assert js.read(0.0, 0.5).y_m == pytest.approx((-1.0, 1.0, -1.0, 1.0), abs=1e-3)  # glove, swing, boom, arm
        js.feedback(0.0, (0.5, 0.25, 0.0, 1.0), FRESH)
        assert haptics.levels == {2: round(0.5 * sdl.FULL), 0: round(0.25 * sdl.FULL), 3: 0, 1: -sdl.FULL}
    finally:
        js.close()
        sdl.detach_virtual(index)


def test_two_joysticks_one_per_stick_each_gets_its_axes_torques():
    """The paper's station: two two-axis force-feedback joysticks; the right one moves boom and
    glove (ISO) and its motors get their torques, the left one's get swing's and arm's."""
    left, right = sdl.attach_virtual(n_axes=2, n_buttons=4), sdl.attach_virtual(n_axes=2, n_buttons=4)
    h_left, h_right = sdl.FakeHaptics(), sdl.FakeHaptics()
    js = sdl.SdlJoystick(sdl.JoystickConfig(device_index=left, right_device_index=right), haptics=(h_left, h_right))
    try:
        sdl.set_virtual(left, axes={0: 1.0, 1: 0.0}, buttons={0: True})
        sdl.set_virtual(right, axes={0: -1.0, 1: -1.0})
        op = js.read(0.0, 0.5)
        assert op.y_m == pytest.approx((-1.0, 1.0, 1.0, 0.0), abs=1e-3) and op.enable
        js.feedback(0.0, (0.5, 0.25, -0.75, 1.0), FRESH)
        assert h_right.levels == {0: round(0.5 * sdl.FULL), 1: round(0.75 * sdl.FULL)}  # glove x, boom y inverted
        assert h_left.levels == {0: round(0.25 * sdl.FULL), 1: -sdl.FULL}  # swing x, arm y inverted
        js.feedback(0.01, (0.9, 0.9, 0.9, 0.9), STALE)
        assert set(h_left.levels.values()) == set(h_right.levels.values()) == {0}
        sdl.detach_virtual(right)
        op = js.read(0.02, 0.5)
        assert not op.enable and op.y_m == (0.0,) * 4 and js.unplugged  # either stick gone: stop
    finally:
        js.close()
        for index in (left, right):
            try:
                sdl.detach_virtual(index)
            except Exception:
                pass


def test_a_pattern_or_mapping_that_cannot_be_is_refused():
    with pytest.raises(ValueError, match="unknown stick pattern"):
        sdl.JoystickConfig(pattern="backhoe")
    with pytest.raises(ValueError, match="right_device_index"):
        sdl.JoystickConfig(axes=(sdl.AxisMap(0), sdl.AxisMap(1), sdl.AxisMap(0, device=1), sdl.AxisMap(1, device=1)))


def test_unplugging_is_a_failsafe_event(stick):
    index, js, haptics = stick
    sdl.set_virtual(index, axes={1: -0.9}, buttons={0: True})
    assert js.read(0.0, 0.5).enable
    sdl.detach_virtual(index)
    op = js.read(0.01, 0.5)
    assert op.y_m == (0.0,) * 4 and not op.enable and js.unplugged
    js.feedback(0.02, (0.7, 0.0, 0.0, 0.0), FRESH)
    assert set(haptics.levels.values()) == {0}


def test_mapping_from_the_host_config(tmp_path):
    from teleforce.configs import joystick_config

    f = tmp_path / "station.toml"
    f.write_text("[joystick]\ndead_zone = 0.1\nenable_button = 3\n"
                 "axes = [{device_axis = 0}, {device_axis = 1, inverted = true}, {device_axis = 2}, {device_axis = 3}]\n")
    cfg = joystick_config(f, device_index=2)
    assert cfg.dead_zone == 0.1 and cfg.enable_button == 3 and cfg.device_index == 2
    assert cfg.axes[1] == sdl.AxisMap(1, True)


def test_a_stick_without_motors_falls_back_to_rumble():
    index = sdl.attach_virtual(n_axes=4, n_buttons=4)
    js = sdl.SdlJoystick(sdl.JoystickConfig(device_index=index))  # SDL's virtual stick has no haptic device
    try:
        (rumble,) = js.haptics
        assert not js.force_feedback and isinstance(rumble, sdl.RumbleHaptics)
        js.feedback(0.0, (0.5, 0.0, 0.0, 0.0), FRESH)
        assert rumble.last_strength == 2 * round(0.5 * sdl.FULL)
    finally:
        js.close()
        sdl.detach_virtual(index)


def test_virtual_stick_input_reaches_the_command_stream(stick):
    """Through the master's cycle: stick → OperatorInput → the Command the master publishes."""
    from common.messages import Command
    from master.core import MasterConfig, MasterCore

    index, js, _ = stick
    core = MasterCore(MasterConfig())
    sdl.set_virtual(index, axes={1: -0.6, 0: 0.3})
    cmd = Command.decode(core.command(1_000_000, js.read(0.0, 0.5)).encode())
    dz = js.cfg.dead_zone
    assert cmd.y_m[0] == pytest.approx((0.6 - dz) / (1 - dz), abs=1e-3)  # glove: axis 1, inverted
    assert cmd.y_m[1] == pytest.approx((0.3 - dz) / (1 - dz), abs=1e-3)  # swing: axis 0
    assert not cmd.enable  # the master enables only after a press with the link up
