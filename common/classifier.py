"""Per-grasp soft/hard classifier fixing the variable torque gain k_tm (paper Eq. 6, Fig. 5).

A small state machine, one per axis, fed every control cycle with an injected time::

            T = 0: remember d*, f_s*
    NONE ───────────────────────────┐
      │ T > 0                        │ T = 0 for release_hold_s (release; not counted
      │                              │ while the piston is still with the glove closed
      │                              │ past d*, reading grasp_end)
      ▼                              │
    UNDETERMINED (k_tm = 1) ─────────┤
      │ d* − d > d_t   → SOFT: k_tm = max(1, round(T_g / mean T_r,conv(k_tm = 1)))
      │ f_s − f_s* > f_st → HARD: k_tm = 1
      ▼                              │
    SOFT / HARD (k_tm latched for the rest of the grasp) ──┘

d* and f_s* are the last finger distance and driving force seen while T = 0: the values just
before a reaction appears. Once classified, k_tm stays fixed: recomputing it every cycle would
make k_tm and T_r chase each other down and up again and the force would never be amplified.
The release hold keeps noise at the contact edge from splitting one grasp into many; under the
default ``grasp_end`` reading it does not run while the piston is still with the glove closed
past d* (a stepwise squeeze's holds, where a soft object's force falls below f_pre, are one grasp).
T_r,conv in Eq. 6 is its mean over the grasp's last ``eq6_average_s`` (reading in law_config),
so one noisy cycle does not decide k_tm.
For a contracting grasp (f_s < 0) the force rise is measured in the direction of f_s.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum

from common.control_law import soft_gain
from common.law_config import ControlLawConfig


class ObjectClass(str, Enum):
    NONE = "none"
    UNDETERMINED = "undetermined"
    SOFT = "soft"
    HARD = "hard"

    @property
    def decided(self) -> bool:
        """Fig. 5 has told soft from hard (k_tm is latched)."""
        return self in (ObjectClass.SOFT, ObjectClass.HARD)


def fig5_decision(d_star_m: float, f_s_star_n: float, d_m: float, f_s_n: float,
                  cfg: ControlLawConfig) -> ObjectClass:
    """Fig. 5's test in contact: SOFT once closed d_t past d*, else HARD once the force has risen
    f_st past f_s* (in the direction of f_s), else UNDETERMINED."""
    if d_star_m - d_m > cfg.d_t_m:
        return ObjectClass.SOFT
    rise_n = (f_s_n - f_s_star_n) * (1.0 if f_s_n >= 0.0 else -1.0)
    return ObjectClass.HARD if rise_n > cfg.f_st_n else ObjectClass.UNDETERMINED


@dataclass(frozen=True, slots=True)
class Classification:
    k_tm: int
    object_class: ObjectClass
    d_star_m: float
    f_s_star_n: float


class GraspClassifier:
    """Fig. 5's flowchart for one axis; ``update`` once per control cycle."""

    def __init__(self, cfg: ControlLawConfig) -> None:
        self._cfg = cfg
        self.reset()

    def reset(self) -> None:
        self._class = ObjectClass.NONE
        self._k_tm = 1
        self._d_star_m = float("nan")
        self._f_star_n = float("nan")
        self._zero_since_s: float | None = None
        self._closing = True  # the grasp's direction, as it was when last updated in contact
        self._conv: deque[tuple[float, float]] = deque()  # (t_s, T_r,conv) of the grasp's recent cycles

    @property
    def zero_since_s(self) -> float | None:
        """When T last fell to 0 within the current grasp (None: T > 0, or no grasp)."""
        return self._zero_since_s

    def update(self, t_s: float, gain: float, d_m: float, f_s_n: float,
               t_r_conv_unit: float, held: bool = False, at_rest: bool = False) -> Classification:
        """Advance one cycle: ``gain`` is T, ``t_r_conv_unit`` is T_r,conv with k_tm = 1. ``held``:
        the glove is known to be held on the object (mediated control: the slave's guard or the
        operator holds it still, and a soft object's force falls below f_pre), so T = 0 does not
        end the grasp. ``at_rest``: the piston is still (reading grasp_end)."""
        if gain <= 0.0:
            held = held or self._still_on_object(d_m, at_rest)
            if self._class is not ObjectClass.NONE and held:
                self._zero_since_s = None
                return self._result()
            if self._class is not ObjectClass.NONE:
                if self._zero_since_s is None:
                    self._zero_since_s = t_s
                if t_s - self._zero_since_s < self._cfg.release_hold_s:
                    return self._result()  # still inside the release hold: the same grasp
                self.reset()
            self._d_star_m, self._f_star_n = d_m, f_s_n
            self._conv.clear()
            return self._result()

        self._zero_since_s = None
        if self._class in (ObjectClass.NONE, ObjectClass.UNDETERMINED):
            self._remember_conv(t_s, t_r_conv_unit)
            if self._d_star_m != self._d_star_m:  # NaN: a reaction from the very first sample
                self._d_star_m, self._f_star_n = d_m, f_s_n
            self._closing = f_s_n >= 0.0  # the glove pushes the way it closes (a contracting grasp opens)
            self._class = fig5_decision(self._d_star_m, self._f_star_n, d_m, f_s_n, self._cfg)
            self._k_tm = 1
            if self._class is ObjectClass.SOFT:
                self._k_tm = soft_gain(sum(v for _, v in self._conv) / len(self._conv), self._cfg)
        return self._result()

    def _still_on_object(self, d_m: float, at_rest: bool) -> bool:
        """Reading grasp_end = reopened: the piston is still with the glove closed past d* (a
        squeeze paused). A contact the glove moves on from, such as a reaction on the approach or
        a release, ends with the hold."""
        if self._cfg.grasp_end != "reopened" or self._class is ObjectClass.NONE or not at_rest:
            return False
        return d_m < self._d_star_m if self._closing else d_m > self._d_star_m

    def anchor(self, d_star_m: float) -> Classification:
        """d* from a better witness while Fig. 5 has not decided: under mediated control, the
        slave's grasp guard's, from every cycle's undelayed data. The master sees the states late
        and sparse (a jittered link reorders them and only the newest counts), and its last state
        with T = 0 can lie a centimetre before the contact: Fig. 5 then called the foam soft a
        centimetre early, at a fraction of the T_r,conv of a squeeze without delay (k_tm 7 and
        12 where it is 3)."""
        if self._class is ObjectClass.UNDETERMINED:
            self._d_star_m = d_star_m
        return self._result()

    def _remember_conv(self, t_s: float, t_r_conv_unit: float) -> None:
        self._conv.append((t_s, t_r_conv_unit))
        while self._conv[0][0] <= t_s - self._cfg.eq6_average_s and len(self._conv) > 1:
            self._conv.popleft()

    def _result(self) -> Classification:
        return Classification(self._k_tm, self._class, self._d_star_m, self._f_star_n)
