"""The paper's measurement of the noticeable torque T_s (``teleforce calibrate perception``).

While the operator moves the sticks, the torque on one axis rises in small fixed steps; the
operator presses a button the moment they feel it; the torque at the press is one reading; the
mean of five runs is T_s (the paper found 0.17·τ_0r). The procedure is a small state machine fed
with the time and the button, so a real stick and a simulated operator run the same code.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from common.config import require


@dataclass(frozen=True, slots=True)
class PerceptionConfig:
    step: float = 0.01  # torque step, units of τ_0r
    step_s: float = 0.5  # how long each step is held
    runs: int = 5
    rest_s: float = 1.0  # zero torque between runs, so each starts unfelt
    max_torque: float = 1.0

    def __post_init__(self) -> None:
        require(0.0 < self.step <= 0.2 and self.step_s > 0.0 and self.rest_s >= 0.0, "bad step or timing")
        require(self.runs >= 1 and 0.0 < self.max_torque <= 1.0, "runs >= 1 and max_torque in (0, 1]")


class Staircase:
    """The rising torque of one calibration; ``torque(t, pressed)`` once per cycle."""

    def __init__(self, cfg: PerceptionConfig) -> None:
        self.cfg = cfg
        self.readings: list[float] = []
        self._run_start = cfg.rest_s
        self._last_pressed = False

    @property
    def done(self) -> bool:
        return len(self.readings) >= self.cfg.runs

    def torque(self, t_s: float, pressed: bool) -> float:
        cfg = self.cfg
        edge = pressed and not self._last_pressed
        self._last_pressed = pressed
        if self.done or t_s < self._run_start:
            return 0.0
        level = min(cfg.max_torque, cfg.step * (1 + int((t_s - self._run_start) / cfg.step_s)))
        if edge:
            self.readings.append(level)
            self._run_start = t_s + cfg.rest_s
            return 0.0
        if level >= cfg.max_torque and t_s - self._run_start > cfg.step_s * cfg.max_torque / cfg.step + cfg.step_s:
            raise RuntimeError("the operator never pressed: the largest torque was not felt")
        return level

    @property
    def t_s(self) -> float:
        return sum(self.readings) / len(self.readings)


@dataclass
class SimulatedFeeler:
    """The simulated operator's hand: feels |torque| ≥ threshold, presses after a reaction time
    drawn from N(reaction_s, reaction_jitter_s)."""

    threshold: float = 0.17
    reaction_s: float = 0.2
    reaction_jitter_s: float = 0.03
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._felt_at: float | None = None
        self._delay = 0.0

    def pressed(self, t_s: float, torque: float) -> bool:
        if abs(torque) >= self.threshold:
            if self._felt_at is None:
                self._felt_at = t_s
                self._delay = max(0.0, self._rng.gauss(self.reaction_s, self.reaction_jitter_s))
            return t_s - self._felt_at >= self._delay
        self._felt_at = None
        return False


def calibrate_simulated(cfg: PerceptionConfig, feeler: SimulatedFeeler, dt_s: float = 0.002) -> Staircase:
    stairs = Staircase(cfg)
    t, torque = 0.0, 0.0
    while not stairs.done:
        torque = stairs.torque(t, feeler.pressed(t, torque))
        t += dt_s
    return stairs


def calibrate_device(cfg: PerceptionConfig, device, axis: int, button: int, clock, sleep, status,
                     period_s: float = 0.002) -> Staircase:
    """The staircase on a real stick: ``device`` is a joystick backend (``read``/``feedback`` and
    ``button_pressed``), the torque goes to ``axis``; the operator presses ``button`` when felt."""
    from common.axes import AXES

    stairs = Staircase(cfg)
    t0 = clock()
    while not stairs.done:
        t = clock() - t0
        device.read(t, 0.0)
        torque = stairs.torque(t, device.button_pressed(button))
        t_r = [0.0] * len(AXES)
        t_r[axis] = torque
        device.feedback(t, tuple(t_r), status)
        sleep(period_s)
    zero = (0.0,) * len(AXES)
    device.feedback(clock() - t0, zero, status)
    return stairs
