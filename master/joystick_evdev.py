"""Force-feedback joysticks through Linux evdev (the only module that imports evdev).

Reads ABS axes and buttons from ``/dev/input/event*`` and drives the stick's motors with the
kernel's force-feedback interface: one FF_CONSTANT effect per mapped axis, re-uploaded every
cycle with a level from T_r (±1 = the device's full ±32767), and an FF_SPRING effect for the
centring spring. The device object is injected (``open_device`` gives the real one), so the
effect parameters can be checked against ``FakeEvdevDevice`` where no device exists.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import evdev
from evdev import ecodes, ff

from common.axes import AXES
from common.config import require
from master.operator import LinkStatus, OperatorInput

FULL = 32767
DIRECTION = {0: 0x4000, 1: 0x0000}  # evdev directions: 0x4000 points along x (left/right), 0 along y


@dataclass(frozen=True, slots=True)
class EvdevAxis:
    code: int  # ABS_* code
    inverted: bool = False


@dataclass(frozen=True, slots=True)
class EvdevConfig:
    axes: tuple[EvdevAxis, ...] = field(default_factory=lambda: (
        EvdevAxis(ecodes.ABS_Y, True), EvdevAxis(ecodes.ABS_X), EvdevAxis(ecodes.ABS_RZ, True),
        EvdevAxis(ecodes.ABS_THROTTLE)))
    dead_zone: float = 0.05
    enable_button: int = ecodes.BTN_TRIGGER
    estop_button: int = ecodes.BTN_THUMB
    spring_coefficient: int = 16000

    def __post_init__(self) -> None:
        require(len(self.axes) == len(AXES), f"map one ABS axis to each of {', '.join(AXES)}")
        require(0.0 <= self.dead_zone < 0.5, "dead_zone must lie in [0, 0.5)")


def open_device(path: str) -> evdev.InputDevice:
    return evdev.InputDevice(path)


def constant_effect(level: int, axis_index: int, effect_id: int = -1) -> ff.Effect:
    """The FF_CONSTANT effect for one axis at ``level`` (−32767..32767), infinite length."""
    return ff.Effect(ecodes.FF_CONSTANT, effect_id, DIRECTION[axis_index % 2], ff.Trigger(0, 0),
                     ff.Replay(0, 0), ff.EffectType(ff_constant_effect=ff.Constant(max(-FULL, min(FULL, level)),
                                                                                   ff.Envelope(0, 0, 0, 0))))


def spring_effect(coefficient: int) -> ff.Effect:
    cond = ff.Condition(0xFFFF, 0xFFFF, coefficient, coefficient, 0, 0)
    return ff.Effect(ecodes.FF_SPRING, -1, 0, ff.Trigger(0, 0), ff.Replay(0, 0),
                     ff.EffectType(ff_condition_effect=(cond, cond)))


class EvdevJoystick:
    """An ``OperatorDevice`` on an evdev joystick with force feedback."""

    def __init__(self, device, cfg: EvdevConfig | None = None) -> None:
        self.dev = device
        self.cfg = cfg or EvdevConfig()
        self.unplugged = False
        self._ranges = {a.code: device.absinfo(a.code) for a in self.cfg.axes}
        self._effects: dict[int, int] = {}
        spring = device.upload_effect(spring_effect(self.cfg.spring_coefficient))
        device.write(ecodes.EV_FF, spring, 1)

    @property
    def done(self) -> bool:
        return False

    def _normalise(self, code: int, value: int) -> float:
        info = self._ranges[code]
        mid, half = (info.max + info.min) / 2.0, (info.max - info.min) / 2.0
        return max(-1.0, min(1.0, (value - mid) / half)) if half > 0 else 0.0

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        try:
            keys = set(self.dev.active_keys())
            values = [self.dev.absinfo(a.code).value for a in self.cfg.axes]
        except OSError:  # the device is gone: ENODEV
            self.unplugged = True
            return OperatorInput((0.0,) * len(AXES), enable=False, estop=False)
        y = []
        for a, raw in zip(self.cfg.axes, values):
            v = self._normalise(a.code, raw)
            v = -v if a.inverted else v
            dz = self.cfg.dead_zone
            y.append(0.0 if abs(v) < dz else (v - dz * (1 if v > 0 else -1)) / (1.0 - dz))
        return OperatorInput(tuple(y), enable=self.cfg.enable_button in keys, estop=self.cfg.estop_button in keys)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        if self.unplugged:
            return
        stale = bool(status.alarm)
        for i, (a, t) in enumerate(zip(self.cfg.axes, t_r)):
            level = 0 if stale else int(round(max(-1.0, min(1.0, t)) * FULL))
            effect = constant_effect(-level if a.inverted else level, i, self._effects.get(i, -1))
            try:
                effect_id = self.dev.upload_effect(effect)
                if i not in self._effects:
                    self.dev.write(ecodes.EV_FF, effect_id, 1)
                self._effects[i] = effect_id
            except OSError:
                self.unplugged = True
                return

    def close(self) -> None:
        for effect_id in self._effects.values():
            try:
                self.dev.erase_effect(effect_id)
            except OSError:
                pass


class FakeEvdevDevice:
    """Stands in for ``evdev.InputDevice`` in tests: axes and keys to set, effects recorded."""

    def __init__(self, axis_codes: list[int], lo: int = 0, hi: int = 1023) -> None:
        self._abs = {c: evdev.AbsInfo(value=(lo + hi) // 2, min=lo, max=hi, fuzz=0, flat=0, resolution=0)
                     for c in axis_codes}
        self.keys: set[int] = set()
        self.effects: dict[int, ff.Effect] = {}
        self.playing: set[int] = set()
        self.gone = False

    def set_axis(self, code: int, value: int) -> None:
        self._abs[code] = self._abs[code]._replace(value=value)

    def absinfo(self, code: int):
        if self.gone:
            raise OSError(19, "No such device")
        return self._abs[code]

    def active_keys(self) -> list[int]:
        if self.gone:
            raise OSError(19, "No such device")
        return sorted(self.keys)

    def upload_effect(self, effect: ff.Effect) -> int:
        if self.gone:
            raise OSError(19, "No such device")
        effect_id = effect.id if effect.id >= 0 else len(self.effects)
        self.effects[effect_id] = effect
        return effect_id

    def write(self, etype: int, code: int, value: int) -> None:
        if etype == ecodes.EV_FF and value:
            self.playing.add(code)

    def erase_effect(self, effect_id: int) -> None:
        self.effects.pop(effect_id, None)
