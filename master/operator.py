"""The operator device the master talks to: stick commands in, reaction torques out.

Real force-feedback joysticks implement the same Protocol; ``ScriptedDevice`` is the simulated
operator playing a scenario (always available, used by the demo and the tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from common.axes import AXES, GLOVE
from master.operator_sim import OperatorConfig, ScriptedOperator
from master.scenario import Step


@dataclass(frozen=True, slots=True)
class OperatorInput:
    y_m: tuple[float, ...]  # non-dimensional stick command per axis
    enable: bool  # deadman held
    estop: bool


class OperatorDevice(Protocol):
    def read(self, now_s: float, d_m: float) -> OperatorInput: ...

    def feedback(self, now_s: float, t_r: tuple[float, ...]) -> None:
        """Reaction torque per axis (units of τ_0r); all zero means centring spring only."""
        ...

    @property
    def done(self) -> bool: ...


class ScriptedDevice:
    """The simulated operator on the glove axis; the other sticks rest at centre, deadman held.

    ``wanted_object`` is the object the scenario wants between the forks now (the demo's master
    asks the simulated machine to put it there).
    """

    def __init__(self, steps: list[Step], cfg: OperatorConfig | None = None) -> None:
        self.steps = steps
        self.op = ScriptedOperator([s.gesture for s in steps], cfg)
        self._t_r = 0.0
        self._t0: float | None = None

    @property
    def step(self) -> Step:
        return self.steps[min(self.op.index, len(self.steps) - 1)]

    @property
    def done(self) -> bool:
        return self.op.done

    @property
    def wanted_object(self) -> str | None:
        return self.step.object

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        if self._t0 is None:
            self._t0 = now_s
        y = self.op.command(now_s - self._t0, self._t_r, d_m)
        y_m = [0.0] * len(AXES)
        y_m[GLOVE] = y
        return OperatorInput(tuple(y_m), enable=not self.done, estop=False)

    def feedback(self, now_s: float, t_r: tuple[float, ...]) -> None:
        self._t_r = t_r[GLOVE]
