"""Which stick moves which cylinder: the station's two sticks, two axes each, one per cylinder.

A pattern places each of glove, swing, boom and arm (``common.axes.AXES`` order) on a stick
(0 left, 1 right) and an axis of it (``"x"`` side to side, ``"y"`` fore and aft). Pushing the
stick forward or right gives Y_m > 0 (the cylinder extends) unless the axis is ``inverted``.

- ``"iso"`` (default), the excavator pattern of ISO 10968: left stick swing (x) and arm (y),
  right stick boom (y) and the glove in the bucket's place (x).
- ``"paper"``: the glove alone on the left stick's fore-aft axis, where the paper's grasping
  experiments work it, swing on the left stick's x, boom and arm on the right stick. The paper
  gives one axis per cylinder and no table; this is the station's layout before the ISO default.

The backends (SDL, evdev) turn a placement into device axes: both sticks on one device (a
gamepad: left stick axes 0 and 1, right stick 2 and 3) or one device per stick (two
force-feedback joysticks, each axes 0 and 1, as the paper's two SideWinders). Each stick's
motors then get the torques of the cylinders placed on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from common.config import require


@dataclass(frozen=True, slots=True)
class Placement:
    stick: int  # 0 left, 1 right
    axis: Literal["x", "y"]
    inverted: bool = False

    def __post_init__(self) -> None:
        require(self.stick in (0, 1), "stick must be 0 (left) or 1 (right)")
        require(self.axis in ("x", "y"), "axis must be x (side to side) or y (fore and aft)")

    def device_axis(self, one_device: bool) -> tuple[int, int]:
        """(device, axis index on it): both sticks on one device, or one device per stick."""
        index = 0 if self.axis == "x" else 1
        return (0, 2 * self.stick + index) if one_device else (self.stick, index)


# glove, swing, boom, arm; fore-aft axes read forward as negative on most devices, hence inverted
PATTERNS: dict[str, tuple[Placement, ...]] = {
    "iso": (Placement(1, "x"), Placement(0, "x"), Placement(1, "y", True), Placement(0, "y", True)),
    "paper": (Placement(0, "y", True), Placement(0, "x"), Placement(1, "y", True), Placement(1, "x")),
}


FULL = 32767  # a device axis's and a force-feedback motor's full scale, both backends


def shaped(v: float, dead_zone: float) -> float:
    """A device axis reading in [−1, 1] as Y_m: 0 inside the dead zone, rescaled to ±1 beyond it."""
    v = max(-1.0, min(1.0, v))
    return 0.0 if abs(v) < dead_zone else (v - (dead_zone if v > 0 else -dead_zone)) / (1.0 - dead_zone)


def motor_level(t_r: float, inverted: bool, stale: bool) -> int:
    """T_r (±1 = the motor's limit) as a motor level in ±FULL along the device axis; 0 when stale."""
    level = 0 if stale else int(round(max(-1.0, min(1.0, t_r)) * FULL))
    return -level if inverted else level


def placements(pattern: str) -> tuple[Placement, ...]:
    require(pattern in PATTERNS, f"unknown stick pattern {pattern!r}: use one of {', '.join(PATTERNS)}")
    return PATTERNS[pattern]
