"""A simulated operator: scripted stick motion per phase, who feels through a perception model.

The operator perceives a reaction when |T_r| ≥ the perception threshold (the noticeable torque
the paper measured, T_s = 0.17), reacts after a human reaction time (about 0.2 s for a haptic
cue), and then lets the stick go: the centring spring brings it back to centre with a short time
constant, so the machine stops. That is what the paper's operator did when grasping "until the
reaction is felt"; in the stepwise phase they squeeze on in steps.

The script is a list of gestures, each with the paper's phase label. ``command`` is called once
per control cycle with the time, the reaction torque and the finger distance, and returns the
non-dimensional stick command Y_m for the grasping axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Protocol

from common.config import require

Phase = Literal["A", "B", "C1", "C2", "C3", "C4", "D"]


@dataclass(frozen=True, slots=True)
class OperatorConfig:
    perception_threshold: float = 0.17  # |T_r| felt (the paper's measured T_s)
    reaction_time_s: float = 0.2
    spring_return_s: float = 0.05  # centring-spring time constant once the stick is let go
    max_rate_per_s: float = 2.0  # a hand moves the stick from centre to full in half a second

    def __post_init__(self) -> None:
        require(0.0 < self.perception_threshold <= 1.0, "perception_threshold must lie in (0, 1]")
        require(self.reaction_time_s >= 0.0 and self.spring_return_s > 0.0, "times must be >= 0")
        require(self.max_rate_per_s > 0.0, "max_rate_per_s must be > 0")


@dataclass(slots=True)
class Percept:
    """What the operator has sensed so far in the current gesture."""

    felt_at_s: float | None = None
    peak_t_r: float = 0.0


class Gesture(Protocol):
    phase: Phase
    label: str

    def start(self, t_s: float, y_m: float, d_m: float) -> None: ...

    def command(self, t_s: float, t_r: float, d_m: float, op: OperatorConfig) -> float | None:
        """Y_m for this cycle, or None when the gesture is over."""
        ...


def _felt(t_r: float, op: OperatorConfig) -> bool:
    return abs(t_r) >= op.perception_threshold


def hand_move(y_m: float, target: float, dt_s: float, op: OperatorConfig) -> float:
    """The stick one step of ``dt_s`` closer to ``target`` (clipped to ±1): the hand's speed,
    ``max_rate_per_s``, limits how fast the stick follows the intention."""
    step = op.max_rate_per_s * max(0.0, dt_s)
    return y_m + max(-step, min(step, max(-1.0, min(1.0, target)) - y_m))


def _let_go(y0: float, since_s: float, op: OperatorConfig) -> float:
    return y0 * math.exp(-max(0.0, since_s) / op.spring_return_s)


@dataclass
class FreeMotion:
    """Phase A: the stick swept sinusoidally in free space, one amplitude per cycle."""

    phase: Phase
    amplitudes: tuple[float, ...] = (0.3, 0.6, 0.9)
    period_s: float = 3.0
    label: str = "free motion"
    _t0: float = 0.0

    def start(self, t_s: float, y_m: float, d_m: float) -> None:
        self._t0 = t_s

    def command(self, t_s: float, t_r: float, d_m: float, op: OperatorConfig) -> float | None:
        k, frac = divmod((t_s - self._t0) / self.period_s, 1.0)
        if k >= len(self.amplitudes):
            return None
        return self.amplitudes[int(k)] * math.sin(2.0 * math.pi * frac)


@dataclass
class MoveTo:
    """Drive the glove at a steady stick command until the finger distance passes a target."""

    phase: Phase
    y_m: float
    d_target_m: float
    label: str = "move"
    timeout_s: float = 20.0
    _t0: float = 0.0

    def start(self, t_s: float, y_m: float, d_m: float) -> None:
        self._t0 = t_s

    def command(self, t_s: float, t_r: float, d_m: float, op: OperatorConfig) -> float | None:
        closing = self.y_m > 0.0
        done = d_m <= self.d_target_m if closing else d_m >= self.d_target_m
        if done or t_s - self._t0 > self.timeout_s:
            return None
        return self.y_m


@dataclass
class Hold:
    """Stick released at centre for a while."""

    phase: Phase
    duration_s: float
    label: str = "hold"
    _t0: float = 0.0
    _y0: float = 0.0

    def start(self, t_s: float, y_m: float, d_m: float) -> None:
        self._t0, self._y0 = t_s, y_m

    def command(self, t_s: float, t_r: float, d_m: float, op: OperatorConfig) -> float | None:
        if t_s - self._t0 >= self.duration_s:
            return None
        return _let_go(self._y0, t_s - self._t0, op)


@dataclass
class GraspUntilFelt:
    """Close slowly until the reaction is felt, then (after the reaction time) let the stick go."""

    phase: Phase
    y_m: float = 0.3
    settle_s: float = 1.0  # stick at centre after letting go, holding the object
    timeout_s: float = 20.0
    label: str = "grasp until felt"
    percept: Percept = field(default_factory=Percept)
    _t0: float = 0.0

    def start(self, t_s: float, y_m: float, d_m: float) -> None:
        self._t0 = t_s
        self.percept = Percept()

    def command(self, t_s: float, t_r: float, d_m: float, op: OperatorConfig) -> float | None:
        p = self.percept
        p.peak_t_r = max(p.peak_t_r, abs(t_r))
        if p.felt_at_s is None and _felt(t_r, op):
            p.felt_at_s = t_s
        if p.felt_at_s is None:
            return self.y_m if t_s - self._t0 < self.timeout_s else None
        since_reacting = t_s - p.felt_at_s - op.reaction_time_s
        if since_reacting < 0.0:
            return self.y_m
        if since_reacting > self.settle_s:
            return None
        return _let_go(self.y_m, since_reacting, op)


@dataclass
class StepwiseSqueeze:
    """Phase C4: squeeze, hold, squeeze more, until the largest reaction is felt (|T_r| = 1)."""

    phase: Phase
    y_m: float = 0.3
    squeeze_s: float = 0.6
    hold_s: float = 1.5
    max_steps: int = 6
    label: str = "stepwise squeeze"
    percept: Percept = field(default_factory=Percept)
    steps_done: int = 0
    _t0: float = 0.0
    _done_at_s: float | None = None

    def start(self, t_s: float, y_m: float, d_m: float) -> None:
        self._t0 = t_s
        self.percept = Percept()
        self.steps_done = 0
        self._done_at_s = None

    def command(self, t_s: float, t_r: float, d_m: float, op: OperatorConfig) -> float | None:
        p = self.percept
        p.peak_t_r = max(p.peak_t_r, abs(t_r))
        if p.felt_at_s is None and _felt(t_r, op):
            p.felt_at_s = t_s
        period = self.squeeze_s + self.hold_s
        k, into = divmod(t_s - self._t0, period)
        if self._done_at_s is None and (k >= self.max_steps or abs(t_r) >= 0.999):
            self._done_at_s = t_s  # the largest reaction is felt: stop squeezing, hold
        if self._done_at_s is not None:
            return None if t_s - self._done_at_s > self.hold_s else _let_go(0.0, 0.0, op)
        self.steps_done = int(k) + 1
        if into < self.squeeze_s:
            return self.y_m
        return _let_go(self.y_m, into - self.squeeze_s, op)


class ScriptedOperator:
    """Plays gestures in order; ``command`` once per cycle, ``done`` when the script is over."""

    def __init__(self, gestures: list[Gesture], cfg: OperatorConfig | None = None) -> None:
        require(len(gestures) > 0, "the script needs at least one gesture")
        self.cfg = cfg or OperatorConfig()
        self.gestures = gestures
        self.index = 0
        self._y_m = 0.0
        self._t_s: float | None = None
        self._started = False

    @property
    def done(self) -> bool:
        return self.index >= len(self.gestures)

    @property
    def current(self) -> Gesture:
        return self.gestures[min(self.index, len(self.gestures) - 1)]

    def command(self, t_s: float, t_r: float, d_m: float) -> float:
        while not self.done:
            g = self.gestures[self.index]
            if not self._started:
                g.start(t_s, self._y_m, d_m)
                self._started = True
            y = g.command(t_s, t_r, d_m, self.cfg)
            if y is not None:
                return self._move(t_s, y)
            self.index += 1
            self._started = False
        return self._move(t_s, 0.0)

    def _move(self, t_s: float, target: float) -> float:
        self._y_m = hand_move(self._y_m, target, 0.0 if self._t_s is None else t_s - self._t_s, self.cfg)
        self._t_s = t_s
        return self._y_m
