"""Force-feedback joysticks through SDL2 (pysdl2 with its bundled SDL): the only module that imports sdl2.

Axes and buttons come from SDL's joystick API; the reaction torque goes out through SDL's haptic
API as a constant force per axis, updated every cycle from T_r (T_r = ±1, the motor's limit, is
the device's full ±32767), beside a centring spring so the stick returns to centre when let go.
DirectInput force-feedback sticks such as the SideWinder Force Feedback 2 work this way on Windows
and Linux. Unplugging the stick is a fail-safe event: the sticks read centre, enable off, and the
torque stops.

A stick without force-feedback motors (a plain gamepad) falls back to rumble proportional to
|T_r|, a weak cue. The haptic calls sit behind ``Haptics``; ``FakeHaptics`` records them for
tests, since SDL's virtual joysticks (used to test the input side) have no motors.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass, field
from typing import Protocol

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # no window is ever opened
import sdl2  # noqa: E402

from common.axes import AXES  # noqa: E402
from common.config import require  # noqa: E402
from master.operator import LinkStatus, OperatorInput  # noqa: E402
from master.sticks import FULL, motor_level, placements, shaped  # noqa: E402


@dataclass(frozen=True, slots=True)
class AxisMap:
    device_axis: int  # SDL axis index
    inverted: bool = False
    device: int = 0  # 0: the device at device_index; 1: the one at right_device_index


@dataclass(frozen=True, slots=True)
class JoystickConfig:
    """Which device axis drives which cylinder (glove, swing, boom, arm), and the buttons.

    ``pattern`` places the cylinders on the two sticks (``master.sticks``: ``iso`` by default,
    or ``paper``); both sticks on the device at ``device_index`` (a gamepad: left stick axes 0/1,
    right 2/3), or the right stick its own joystick at ``right_device_index``. ``axes``, one
    ``AxisMap`` per cylinder, replaces the pattern for any other device. Buttons are the first
    device's.
    """

    device_index: int = 0
    right_device_index: int | None = None
    pattern: str = "iso"
    axes: tuple[AxisMap, ...] = ()
    dead_zone: float = 0.05
    enable_button: int = 0  # the deadman: held to move
    estop_button: int = 1
    spring_coefficient: int = 16000  # centring spring strength, SDL units

    def __post_init__(self) -> None:
        placements(self.pattern)
        require(len(self.axes) in (0, len(AXES)), f"map one device axis to each of {', '.join(AXES)}")
        require(0.0 <= self.dead_zone < 0.5, "dead_zone must lie in [0, 0.5)")
        require(self.right_device_index is not None or all(m.device == 0 for m in self.axes),
                "an axis on device 1 needs right_device_index")

    @property
    def mapping(self) -> tuple[AxisMap, ...]:
        """Per cylinder, its device and axis: ``axes`` if given, else the pattern's."""
        if self.axes:
            return self.axes
        one = self.right_device_index is None
        return tuple(AxisMap(axis, p.inverted, device) for p in placements(self.pattern)
                     for device, axis in (p.device_axis(one),))

    @property
    def devices(self) -> tuple[int, ...]:
        return (self.device_index,) if self.right_device_index is None else (self.device_index,
                                                                              self.right_device_index)


class Haptics(Protocol):
    def set_constant(self, axis: int, level: int) -> None:
        """Constant force on one device axis, −32767..32767 (0: none)."""
        ...

    def close(self) -> None: ...


@dataclass
class FakeHaptics:
    """Records what would be sent to the motors (for tests)."""

    levels: dict[int, int] = field(default_factory=dict)
    history: list[tuple[int, int]] = field(default_factory=list)
    spring_started: bool = True

    def set_constant(self, axis: int, level: int) -> None:
        self.levels[axis] = level
        self.history.append((axis, level))

    def close(self) -> None:
        self.levels.clear()


class SdlHaptics:
    """SDL's haptic device of an open joystick: one constant-force effect per axis and a spring."""

    def __init__(self, joystick, n_axes: int, spring_coefficient: int) -> None:
        self._dev = sdl2.SDL_HapticOpenFromJoystick(joystick)
        if not self._dev:
            raise RuntimeError(f"the joystick has no force feedback: {sdl2.SDL_GetError().decode()}")
        self._effects: dict[int, int] = {}
        spring = sdl2.SDL_HapticEffect()
        spring.type = sdl2.SDL_HAPTIC_SPRING
        spring.condition.length = sdl2.SDL_HAPTIC_INFINITY
        for i in range(min(3, n_axes)):
            spring.condition.right_sat[i] = spring.condition.left_sat[i] = 0xFFFF
            spring.condition.right_coeff[i] = spring.condition.left_coeff[i] = spring_coefficient
        self._spring = sdl2.SDL_HapticNewEffect(self._dev, ctypes.byref(spring))
        if self._spring >= 0:
            sdl2.SDL_HapticRunEffect(self._dev, self._spring, 1)

    def set_constant(self, axis: int, level: int) -> None:
        effect = sdl2.SDL_HapticEffect()
        effect.type = sdl2.SDL_HAPTIC_CONSTANT
        effect.constant.direction.type = sdl2.SDL_HAPTIC_CARTESIAN
        effect.constant.direction.dir[axis % 2] = 1
        effect.constant.length = sdl2.SDL_HAPTIC_INFINITY
        effect.constant.level = max(-FULL, min(FULL, level))
        if axis not in self._effects:
            self._effects[axis] = sdl2.SDL_HapticNewEffect(self._dev, ctypes.byref(effect))
            sdl2.SDL_HapticRunEffect(self._dev, self._effects[axis], 1)
        else:
            sdl2.SDL_HapticUpdateEffect(self._dev, self._effects[axis], ctypes.byref(effect))

    def close(self) -> None:
        sdl2.SDL_HapticStopAll(self._dev)
        sdl2.SDL_HapticClose(self._dev)


class RumbleHaptics:
    """The plain-gamepad fallback, no force-feedback motors: rumble proportional to the largest
    |T_r| as a weak cue (it cannot push the hand back)."""

    def __init__(self, joystick) -> None:
        self._js = joystick
        self._levels: dict[int, int] = {}
        self.last_strength = 0

    def set_constant(self, axis: int, level: int) -> None:
        self._levels[axis] = abs(level)
        self.last_strength = min(0xFFFF, 2 * max(self._levels.values()))
        sdl2.SDL_JoystickRumble(self._js, self.last_strength, self.last_strength, 200)  # renewed every cycle

    def close(self) -> None:
        sdl2.SDL_JoystickRumble(self._js, 0, 0, 0)


def _init() -> None:
    if sdl2.SDL_WasInit(sdl2.SDL_INIT_JOYSTICK) == 0:
        if sdl2.SDL_Init(sdl2.SDL_INIT_JOYSTICK | sdl2.SDL_INIT_HAPTIC) != 0:
            raise RuntimeError(f"SDL: {sdl2.SDL_GetError().decode()}")


class SdlJoystick:
    """An ``OperatorDevice`` on one SDL joystick or two (one per stick), with force feedback
    through ``haptics`` (one per device)."""

    def __init__(self, cfg: JoystickConfig | None = None, haptics: tuple[Haptics, ...] | None = None) -> None:
        _init()
        self.cfg = cfg or JoystickConfig()
        self._map = self.cfg.mapping
        found = sdl2.SDL_NumJoysticks()
        for index in self.cfg.devices:
            if found <= index:
                raise RuntimeError(f"no joystick at index {index} ({found} found)")
        self._js = [sdl2.SDL_JoystickOpen(index) for index in self.cfg.devices]
        self.name = " + ".join((sdl2.SDL_JoystickName(js) or b"?").decode(errors="replace") for js in self._js)
        self.force_feedback = True
        if haptics is None:
            made = []
            for js in self._js:
                try:
                    made.append(SdlHaptics(js, 2 if len(self._js) > 1 else len(AXES), self.cfg.spring_coefficient))
                except RuntimeError:
                    made.append(RumbleHaptics(js))  # a gamepad: rumble only
                    self.force_feedback = False
            haptics = tuple(made)
        self.haptics = tuple(haptics)
        self.unplugged = False

    @property
    def done(self) -> bool:
        return False

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        sdl2.SDL_JoystickUpdate()
        if not all(sdl2.SDL_JoystickGetAttached(js) for js in self._js):
            self.unplugged = True
            return OperatorInput((0.0,) * len(AXES), enable=False, estop=False)  # unplugged: stop
        y = []
        for m in self._map:
            v = sdl2.SDL_JoystickGetAxis(self._js[m.device], m.device_axis) / FULL
            y.append(shaped(-v if m.inverted else v, self.cfg.dead_zone))
        button = lambda i: bool(sdl2.SDL_JoystickGetButton(self._js[0], i))  # noqa: E731
        return OperatorInput(tuple(y), enable=button(self.cfg.enable_button), estop=button(self.cfg.estop_button))

    def button_pressed(self, button: int) -> bool:
        return bool(sdl2.SDL_JoystickGetButton(self._js[0], button))

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        """Constant force per mapped axis from T_r, on the stick that axis is on; none when the
        state is stale or a stick is gone."""
        stale = bool(status.alarm) or self.unplugged
        for m, t in zip(self._map, t_r):
            self.haptics[m.device].set_constant(m.device_axis, motor_level(t, m.inverted, stale))

    def close(self) -> None:
        for haptics in self.haptics:
            haptics.close()
        for js in self._js:
            sdl2.SDL_JoystickClose(js)


def attach_virtual(n_axes: int = 4, n_buttons: int = 4) -> int:
    """Attach an SDL virtual joystick (for tests and dry runs); returns its device index."""
    _init()
    index = sdl2.SDL_JoystickAttachVirtual(sdl2.SDL_JOYSTICK_TYPE_GAMECONTROLLER, n_axes, n_buttons, 0)
    if index < 0:
        raise RuntimeError(f"SDL virtual joystick: {sdl2.SDL_GetError().decode()}")
    return index


def set_virtual(js_index: int, axes: dict[int, float] | None = None, buttons: dict[int, bool] | None = None) -> None:
    """Move a virtual joystick's axes (−1..1) and buttons."""
    js = sdl2.SDL_JoystickFromInstanceID(sdl2.SDL_JoystickGetDeviceInstanceID(js_index))
    if not js:
        js = sdl2.SDL_JoystickOpen(js_index)
    for axis, value in (axes or {}).items():
        sdl2.SDL_JoystickSetVirtualAxis(js, axis, int(round(max(-1.0, min(1.0, value)) * FULL)))
    for button, pressed in (buttons or {}).items():
        sdl2.SDL_JoystickSetVirtualButton(js, button, 1 if pressed else 0)


def detach_virtual(js_index: int) -> None:
    sdl2.SDL_JoystickDetachVirtual(js_index)
