"""The evdev backend against a recording stand-in for the kernel device (no /dev/uinput here)."""

import pytest

ev = pytest.importorskip("master.joystick_evdev", reason="evdev is not installed")
from evdev import ecodes  # noqa: E402

from conftest import link_status  # noqa: E402

FRESH, STALE = link_status(fresh=True), link_status(fresh=False)


PAPER = ev.EvdevConfig(pattern="paper")


@pytest.fixture
def stick():
    """A gamepad carrying both sticks, in the layout the paper's pattern names."""
    dev = ev.FakeEvdevDevice([a.code for a in PAPER.mapping(1)])
    return dev, ev.EvdevJoystick([dev], PAPER)


def test_the_centring_spring_plays_from_the_start(stick):
    dev, _ = stick
    (spring_id,) = [i for i, e in dev.effects.items() if e.type == ecodes.FF_SPRING]
    assert spring_id in dev.playing


def test_axes_and_buttons_with_the_mapping(stick):
    dev, js = stick
    dev.set_axis(ecodes.ABS_Y, 0)  # full one way; glove is ABS_Y inverted in the paper's pattern
    dev.set_axis(ecodes.ABS_X, 1023)
    dev.keys = {ecodes.BTN_TRIGGER}
    op = js.read(0.0, 0.5)
    assert op.y_m[0] == pytest.approx(1.0, abs=0.01) and op.y_m[1] == pytest.approx(1.0, abs=0.01)
    assert op.y_m[2] == 0.0 and op.enable and not op.estop


def test_constant_force_levels_follow_t_r_and_stop_when_stale(stick):
    dev, js = stick
    js.feedback(0.0, (0.5, 1.0, 0.0, -0.25), FRESH)
    constants = {i: e for i, e in dev.effects.items() if e.type == ecodes.FF_CONSTANT}
    levels = sorted(e.u.ff_constant_effect.level for e in constants.values())
    assert levels == sorted([-round(0.5 * ev.FULL), ev.FULL, 0, -round(0.25 * ev.FULL)])
    assert set(constants) <= dev.playing
    js.feedback(0.01, (1.0, 1.0, 1.0, 1.0), STALE)
    assert {e.u.ff_constant_effect.level for e in dev.effects.values() if e.type == ecodes.FF_CONSTANT} == {0}
    assert len([e for e in dev.effects.values() if e.type == ecodes.FF_CONSTANT]) == 4  # updated, not added


def test_unplugging_is_a_failsafe_event(stick):
    dev, js = stick
    dev.keys = {ecodes.BTN_TRIGGER}
    assert js.read(0.0, 0.5).enable
    dev.gone = True
    op = js.read(0.01, 0.5)
    assert op.y_m == (0.0,) * 4 and not op.enable and js.unplugged
    js.feedback(0.02, (0.5, 0, 0, 0), FRESH)  # no crash, no effect


def test_two_joysticks_iso_each_stick_gets_its_axes_torques():
    """The default ISO pattern on two joysticks: the left moves swing (x) and arm (y), the right
    boom (y) and glove (x); each one's motors push along the axis its cylinder is on."""
    left, right = ev.FakeEvdevDevice([ecodes.ABS_X, ecodes.ABS_Y]), ev.FakeEvdevDevice([ecodes.ABS_X, ecodes.ABS_Y])
    js = ev.EvdevJoystick([left, right])
    left.set_axis(ecodes.ABS_X, 1023)
    right.set_axis(ecodes.ABS_Y, 0)
    left.keys = {ecodes.BTN_TRIGGER}
    op = js.read(0.0, 0.5)
    assert op.y_m == pytest.approx((0.0, 1.0, 1.0, 0.0), abs=0.01) and op.enable
    js.feedback(0.0, (0.5, 0.25, 0.0, -1.0), FRESH)
    constants = lambda dev: {e.direction: e.u.ff_constant_effect.level  # noqa: E731
                             for e in dev.effects.values() if e.type == ecodes.FF_CONSTANT}
    assert constants(right) == {ev.DIRECTION[0]: round(0.5 * ev.FULL), ev.DIRECTION[1]: 0}  # glove x, boom y
    assert constants(left) == {ev.DIRECTION[0]: round(0.25 * ev.FULL), ev.DIRECTION[1]: ev.FULL}  # swing, arm inverted
    js.feedback(0.01, (1.0, 1.0, 1.0, 1.0), STALE)
    assert set(constants(left).values()) == set(constants(right).values()) == {0}


def test_one_device_for_two_sticks_and_a_second_device_that_is_missing():
    assert [a.code for a in ev.EvdevConfig().mapping(1)] == [ecodes.ABS_RX, ecodes.ABS_X, ecodes.ABS_RY, ecodes.ABS_Y]
    explicit = ev.EvdevConfig(axes=(ev.EvdevAxis(ecodes.ABS_X), ev.EvdevAxis(ecodes.ABS_Y),
                                    ev.EvdevAxis(ecodes.ABS_X, device=1), ev.EvdevAxis(ecodes.ABS_Y, device=1)))
    with pytest.raises(ValueError, match="second event device"):
        explicit.mapping(1)
