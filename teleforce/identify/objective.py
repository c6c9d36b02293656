"""The targets' objective: the paper's scenario re-run under each control a target set needs,
and its residuals for the free parameters' log factors (``teleforce.identify.fit`` minimises it)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.config import ConfigError
from common.law_config import ControlLawConfig
from master.scenario import ScenarioConfig
from slave.servo import ServoConfig
from slave.sim.machine import ObjectDoesNotFit
from teleforce.experiments.paper import run_control
from teleforce.identify.params import apply
from teleforce.identify.targets import MISSED, Runs, TargetSet, residuals


def run_scenario(targets: TargetSet, plant, scenario: ScenarioConfig, law: ControlLawConfig,
                 servo: ServoConfig | None = None) -> Runs:
    """The scenario in simulated time under each control the targets need: control -> (summary, free
    motion's max T)."""
    runs = {}
    for control in targets.controls:
        rows, summary = run_control(control, law, targets.seed, plant=plant, scenario=scenario, servo=servo)
        runs[control] = summary, max((r["T"] for r in rows if r["phase"] == "A"), default=0.0)
    return runs


@dataclass(frozen=True)
class TargetsObjective:
    """Residuals of a target set for log factors x of the free parameters (picklable: runs in workers)."""

    targets: TargetSet
    model: object  # params.Model
    free: tuple

    def __call__(self, x) -> list[float]:
        try:
            m = apply(self.model, list(self.free), [math.exp(v) for v in x])
            runs = run_scenario(self.targets, m.plant, m.scenario, m.law, m.servo)
        except (ConfigError, ObjectDoesNotFit):  # a combination the plant refuses, or an object the glove cannot take
            return [MISSED] * len(self.targets.target)
        return residuals(self.targets, runs)
