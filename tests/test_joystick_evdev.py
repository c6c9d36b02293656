"""The evdev backend against a recording stand-in for the kernel device (no /dev/uinput here)."""

import pytest

ev = pytest.importorskip("master.joystick_evdev", reason="evdev is not installed")
from evdev import ecodes  # noqa: E402

from conftest import link_status  # noqa: E402

FRESH, STALE = link_status(fresh=True), link_status(fresh=False)


@pytest.fixture
def stick():
    dev = ev.FakeEvdevDevice([a.code for a in ev.EvdevConfig().axes])
    return dev, ev.EvdevJoystick(dev)


def test_the_centring_spring_plays_from_the_start(stick):
    dev, _ = stick
    (spring_id,) = [i for i, e in dev.effects.items() if e.type == ecodes.FF_SPRING]
    assert spring_id in dev.playing


def test_axes_and_buttons_with_the_mapping(stick):
    dev, js = stick
    dev.set_axis(ecodes.ABS_Y, 0)  # full one way; glove is ABS_Y inverted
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
