"""Reported figures as identification targets: the file, and how a run's summary meets them.

A targets file (TOML) lists figures a publication or a test report gives, each the value of one
metric of one grasp in ``teleforce experiment paper``'s summary, with its tolerance::

    control = "conventional"        # the run the figures come from (a target may name its own)
    seed = 0                        # sensor-noise seed of the simulated runs
    free = ["fork_stiffness_n_per_m", "foam.e_pa"]   # what to fit unless --free says otherwise

    [scenario]                      # the operator's part, not the machine's
    grasp_stick = 0.3

    [law]                           # priors of the law's gains the publication does not give
    k_p = 1.0

    [servo]                         # the slave's velocity servo (slave.servo.ServoConfig): its prior
    integral_limit = 0.5

    [[target]]
    label = "concrete, completely grasped: d* - d'"
    grasp = "concrete"              # concrete, tyre, foam, foam_stepwise, or free_motion
    at = "peak"                     # peak (largest over the grasp) or felt_at (when felt)
    metric = "compression_m"        # compression_m, f_s_rise_n, f_s_n, D (free_motion: max_T)
    value = 0.011
    tolerance = 0.25                # relative; or abs_tolerance = 0.05
    control = "improved"            # optional: this figure is of the other control's run

Each control named is run once per evaluation, the same machine, operator and seed
(``teleforce.identify.objective``). Each residual is (simulated − value) / tolerance, so |r| ≤ 1 is a figure within its tolerance.
A grasp never felt in the simulation counts as a residual of ``MISSED`` tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from common.config import ConfigError, bounded, check_bounds, from_mapping, load_toml, require
from common.law_config import ControlLawConfig
from master.scenario import GRASPS, ScenarioConfig
from slave.servo import ServoConfig

MISSED = 10.0
GRASP_NAMES = (*GRASPS.values(), "free_motion")
METRICS = ("compression_m", "f_s_rise_n", "f_s_n", "D", "max_T")
CONTROLS = ("conventional", "improved")
Control = Literal["conventional", "improved"]


@dataclass(frozen=True, slots=True)
class Target:
    grasp: str
    metric: str
    value: float
    label: str = ""
    at: Literal["peak", "felt_at"] = "felt_at"
    tolerance: float = bounded(0.0, 0.0, 10.0)
    abs_tolerance: float = bounded(0.0, 0.0, 1e9)
    control: Control | None = None  # None: the targets file's control

    def __post_init__(self) -> None:
        check_bounds(self)
        require(self.control in (None, *CONTROLS), f"control must be one of {', '.join(CONTROLS)}, got {self.control!r}")
        require(self.grasp in GRASP_NAMES, f"grasp must be one of {', '.join(GRASP_NAMES)}, got {self.grasp!r}")
        require(self.metric in METRICS, f"metric must be one of {', '.join(METRICS)}, got {self.metric!r}")
        require((self.metric == "max_T") == (self.grasp == "free_motion"),
                "max_T is free_motion's metric, and free_motion has only max_T")
        require((self.tolerance > 0.0) != (self.abs_tolerance > 0.0),
                "give exactly one of tolerance (relative, > 0) and abs_tolerance (> 0)")
        require(self.abs_tolerance > 0.0 or self.value != 0.0, "a relative tolerance needs a nonzero value")

    @property
    def scale(self) -> float:
        return self.abs_tolerance if self.abs_tolerance > 0.0 else self.tolerance * abs(self.value)

    @property
    def name(self) -> str:
        return self.label or f"{self.grasp} {self.at} {self.metric}"


@dataclass(frozen=True, slots=True)
class TargetSet:
    target: tuple[Target, ...]
    control: Control = "conventional"
    seed: int = 0
    free: tuple[str, ...] = ()
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    law: ControlLawConfig = field(default_factory=ControlLawConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)

    def __post_init__(self) -> None:
        require(len(self.target) > 0, "a targets file needs at least one [[target]]")
        require(self.control in CONTROLS, f"control must be one of {', '.join(CONTROLS)}, got {self.control!r}")

    def control_of(self, target: Target) -> str:
        return target.control or self.control

    @property
    def controls(self) -> tuple[str, ...]:
        """The runs the targets need, in a fixed order."""
        return tuple(c for c in CONTROLS if any(self.control_of(t) == c for t in self.target))


def load_targets(path: str | Path) -> TargetSet:
    try:
        return from_mapping(TargetSet, load_toml(path))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


Runs = dict  # control -> (per-grasp summary, free motion's max T)


def simulated(targets: TargetSet, target: Target, runs: Runs) -> float | None:
    """The simulated value of a target's metric (None: the grasp was never felt)."""
    summary, free_motion_max_t = runs[targets.control_of(target)]
    if target.grasp == "free_motion":
        return free_motion_max_t
    entry = summary[target.grasp].get(target.at)
    return None if entry is None else float(entry[target.metric])


def residuals(targets: TargetSet, runs: Runs) -> list[float]:
    out = []
    for t in targets.target:
        v = simulated(targets, t, runs)
        out.append(MISSED if v is None else (v - t.value) / t.scale)
    return out
