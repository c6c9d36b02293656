"""Force-feedback joysticks through Linux evdev (the only module that imports evdev).

Reads ABS axes and buttons from ``/dev/input/event*`` and drives the stick's motors with the
kernel's force-feedback interface: one FF_CONSTANT effect per mapped axis, re-uploaded every
cycle with a level from T_r (±1 = the device's full ±32767), and an FF_SPRING effect for the
centring spring. One event device carries both sticks (a gamepad), or each stick is its own
(two joysticks): ``EvdevConfig.pattern`` places the cylinders on them (``master.sticks``). The
device objects are injected (``open_device`` gives the real one), so the effect parameters can
be checked against ``FakeEvdevDevice`` where no device exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import evdev
from evdev import ecodes, ff

from common.axes import AXES
from common.config import require
from master.operator import LinkStatus, OperatorInput
from master.sticks import FULL, motor_level, placements, shaped
DIRECTION = {0: 0x4000, 1: 0x0000}  # evdev directions: 0x4000 points along x (left/right), 0 along y


@dataclass(frozen=True, slots=True)
class EvdevAxis:
    code: int  # ABS_* code
    inverted: bool = False
    device: int = 0  # 0: the first event device; 1: the second (the right stick as its own joystick)


# the ABS code of each device axis index (``Placement.device_axis``): both sticks on one device
# (a gamepad: left x, y, right x, y), or each stick its own (x, y)
ONE_DEVICE = (ecodes.ABS_X, ecodes.ABS_Y, ecodes.ABS_RX, ecodes.ABS_RY)
OWN_DEVICE = (ecodes.ABS_X, ecodes.ABS_Y)
X_CODES = {ecodes.ABS_X, ecodes.ABS_RX, ecodes.ABS_HAT0X}  # side to side: the motor pushes along x


@dataclass(frozen=True, slots=True)
class EvdevConfig:
    """``pattern`` places the cylinders on the two sticks (``master.sticks``); ``axes``, one
    ``EvdevAxis`` per cylinder, replaces it for any other device. Buttons are the first device's."""

    pattern: str = "iso"
    axes: tuple[EvdevAxis, ...] = ()
    dead_zone: float = 0.05
    enable_button: int = ecodes.BTN_TRIGGER
    estop_button: int = ecodes.BTN_THUMB
    spring_coefficient: int = 16000

    def __post_init__(self) -> None:
        placements(self.pattern)
        require(len(self.axes) in (0, len(AXES)), f"map one ABS axis to each of {', '.join(AXES)}")
        require(0.0 <= self.dead_zone < 0.5, "dead_zone must lie in [0, 0.5)")

    def mapping(self, devices: int) -> tuple[EvdevAxis, ...]:
        """Per cylinder, its device and ABS code, for one event device or two."""
        require(devices in (1, 2), "one event device (both sticks) or two (one per stick)")
        if self.axes:
            require(all(a.device < devices for a in self.axes), "an axis on device 1 needs a second event device")
            return self.axes
        codes = ONE_DEVICE if devices == 1 else OWN_DEVICE
        return tuple(EvdevAxis(codes[index], p.inverted, device) for p in placements(self.pattern)
                     for device, index in (p.device_axis(devices == 1),))


def open_device(path: str) -> evdev.InputDevice:
    return evdev.InputDevice(path)


def constant_effect(level: int, code: int, effect_id: int = -1) -> ff.Effect:
    """The FF_CONSTANT effect along the ABS axis ``code`` at ``level`` (−32767..32767), infinite length."""
    return ff.Effect(ecodes.FF_CONSTANT, effect_id, DIRECTION[0 if code in X_CODES else 1], ff.Trigger(0, 0),
                     ff.Replay(0, 0), ff.EffectType(ff_constant_effect=ff.Constant(max(-FULL, min(FULL, level)),
                                                                                   ff.Envelope(0, 0, 0, 0))))


def spring_effect(coefficient: int) -> ff.Effect:
    cond = ff.Condition(0xFFFF, 0xFFFF, coefficient, coefficient, 0, 0)
    return ff.Effect(ecodes.FF_SPRING, -1, 0, ff.Trigger(0, 0), ff.Replay(0, 0),
                     ff.EffectType(ff_condition_effect=(cond, cond)))


class EvdevJoystick:
    """An ``OperatorDevice`` on one evdev joystick or two (one per stick) with force feedback."""

    def __init__(self, devices, cfg: EvdevConfig | None = None) -> None:
        self.devs = tuple(devices)
        self.cfg = cfg or EvdevConfig()
        self._map = self.cfg.mapping(len(self.devs))
        self.unplugged = False
        self._ranges = {(a.device, a.code): self.devs[a.device].absinfo(a.code) for a in self._map}
        self._effects: dict[int, int] = {}  # per cylinder: its constant effect on its device
        for dev in self.devs:
            dev.write(ecodes.EV_FF, dev.upload_effect(spring_effect(self.cfg.spring_coefficient)), 1)

    @property
    def done(self) -> bool:
        return False

    def _normalise(self, a: EvdevAxis, value: int) -> float:
        info = self._ranges[(a.device, a.code)]
        mid, half = (info.max + info.min) / 2.0, (info.max - info.min) / 2.0
        return max(-1.0, min(1.0, (value - mid) / half)) if half > 0 else 0.0

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        try:
            keys = set(self.devs[0].active_keys())
            values = [self.devs[a.device].absinfo(a.code).value for a in self._map]
        except OSError:  # a device is gone: ENODEV
            self.unplugged = True
            return OperatorInput((0.0,) * len(AXES), enable=False, estop=False)
        y = []
        for a, raw in zip(self._map, values):
            v = self._normalise(a, raw)
            y.append(shaped(-v if a.inverted else v, self.cfg.dead_zone))
        return OperatorInput(tuple(y), enable=self.cfg.enable_button in keys, estop=self.cfg.estop_button in keys)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        """Each cylinder's torque on the motor of the stick axis it is on; none when stale."""
        if self.unplugged:
            return
        stale = bool(status.alarm)
        for i, (a, t) in enumerate(zip(self._map, t_r)):
            dev = self.devs[a.device]
            effect = constant_effect(motor_level(t, a.inverted, stale), a.code, self._effects.get(i, -1))
            try:
                effect_id = dev.upload_effect(effect)
                if i not in self._effects:
                    dev.write(ecodes.EV_FF, effect_id, 1)
                self._effects[i] = effect_id
            except OSError:
                self.unplugged = True
                return

    def close(self) -> None:
        for i, effect_id in self._effects.items():
            try:
                self.devs[self._map[i].device].erase_effect(effect_id)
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
