"""The parameters an identification may free: dotted paths into the plant (or the scenario).

A path names a number of ``MachineConfig`` (``foam.e_pa``, ``glove.valve_k``,
``fork_stiffness_n_per_m``), one element of a tuple (``glove.friction.expand_n.2``), a whole
group of numbers (``glove.friction``: every coefficient of the friction curve scaled by one
factor), the scenario's operator parameters (``scenario.grasp_stick``, ``scenario.improved_grasp_stick``), a gain of the
conventional law the publication does not give (``law.k_p``), or the slave's velocity servo
(``servo.integral_limit``: how much of the spool it may hold against a load; the paper's slave
drives proportional valves, and gives no servo). The fit works on the
factor x = value / prior in log space, so every parameter is searched in relative steps and
stays positive; its bounds are the field's physical bounds (``common.config.bounded``), for a
group the factor range ``GROUP_FACTOR``, and the plant's own validation still applies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from common.config import ConfigError, bounds_of
from common.law_config import ControlLawConfig
from master.scenario import ScenarioConfig
from slave.servo import ServoConfig
from slave.sim.plant import MachineConfig

GROUP_FACTOR = (0.1, 10.0)


@dataclass(frozen=True, slots=True)
class Free:
    """One free parameter: its path, prior value (for a group: 1, a factor) and bounds."""

    path: str
    prior: float
    lo: float
    hi: float
    group: bool = False

    @property
    def log_bounds(self) -> tuple[float, float]:
        return (math.log(self.lo / self.prior) if self.lo > 0.0 else -math.inf), math.log(self.hi / self.prior)


@dataclass(frozen=True, slots=True)
class Model:
    """What the fit varies: the plant, the scenario, the law's unpublished gains and the slave's servo."""

    plant: MachineConfig
    scenario: ScenarioConfig
    law: ControlLawConfig = ControlLawConfig()
    servo: ServoConfig = ServoConfig()

    def root(self, path: str):
        head, _, rest = path.partition(".")
        if head in ("scenario", "law", "servo"):
            return head, getattr(self, head), rest
        return "plant", self.plant, path


def _walk(obj, parts: list[str], path: str):
    """(container, attribute or index) of the last part, and the value there."""
    for i, part in enumerate(parts):
        value = _get(obj, part, path)
        if i == len(parts) - 1:
            return obj, part, value
        obj = value
    raise ConfigError(f"{path}: empty parameter path")


def _get(obj, part: str, path: str):
    if isinstance(obj, tuple):
        if not part.isdigit() or int(part) >= len(obj):
            raise ConfigError(f"{path}: {part!r} is not an index of a {len(obj)}-tuple")
        return obj[int(part)]
    if not dataclasses.is_dataclass(obj) or part not in {f.name for f in dataclasses.fields(obj)}:
        known = ", ".join(f.name for f in dataclasses.fields(obj)) if dataclasses.is_dataclass(obj) else ""
        raise ConfigError(f"{path}: unknown parameter {part!r}" + (f"; here: {known}" if known else ""))
    return getattr(obj, part)


def _numbers(value) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if isinstance(value, tuple):
        return all(_numbers(v) for v in value)
    return dataclasses.is_dataclass(value)


def resolve(model: Model, path: str) -> Free:
    """The free parameter at ``path`` with its prior and physical bounds (ConfigError if none)."""
    _, obj, rest = model.root(path)
    parts = rest.split(".")
    container, part, value = _walk(obj, parts, path)
    if isinstance(value, float) and not isinstance(container, tuple):
        lim = bounds_of(type(container), part)
        if lim is None:
            raise ConfigError(f"{path}: has no physical bounds, so it cannot be fitted")
        if value <= 0.0 or lim[0] < 0.0:
            raise ConfigError(f"{path}: only parameters with a positive prior and bounds >= 0 can be fitted "
                              f"(prior {value:g}, bounds [{lim[0]:g}, {lim[1]:g}])")
        return Free(path, value, lim[0], lim[1])
    if isinstance(value, float) and isinstance(container, tuple):
        if value == 0.0:
            raise ConfigError(f"{path}: a zero prior cannot be scaled")
        return Free(path, 1.0, *GROUP_FACTOR, group=True)
    if isinstance(value, (tuple,)) or dataclasses.is_dataclass(value):
        if not _numbers(value):
            raise ConfigError(f"{path}: not a group of numbers")
        return Free(path, 1.0, *GROUP_FACTOR, group=True)
    raise ConfigError(f"{path}: {type(value).__name__} is not a number (integers such as a face index are chosen, "
                      f"not fitted)")


def _scale(value, factor: float):
    if isinstance(value, float):
        return value * factor
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, tuple):
        return tuple(_scale(v, factor) for v in value)
    if dataclasses.is_dataclass(value):
        return dataclasses.replace(value, **{f.name: _scale(getattr(value, f.name), factor)
                                             for f in dataclasses.fields(value) if f.init})
    return value


def _set(obj, parts: list[str], new_value_of):
    part = parts[0]
    current = obj[int(part)] if isinstance(obj, tuple) else getattr(obj, part)
    value = new_value_of(current) if len(parts) == 1 else _set(current, parts[1:], new_value_of)
    if isinstance(obj, tuple):
        return obj[:int(part)] + (value,) + obj[int(part) + 1:]
    return dataclasses.replace(obj, **{part: value})


def apply(model: Model, free: list[Free], factors: list[float]) -> Model:
    """The model with each free parameter at prior × factor (a group: every number × factor)."""
    parts = {"plant": model.plant, "scenario": model.scenario, "law": model.law, "servo": model.servo}
    for f, x in zip(free, factors):
        which, _, rest = model.root(f.path)
        if f.group:
            update = lambda v, x=float(x): _scale(v, x)  # noqa: E731
        else:
            update = lambda v, x=float(x), f=f: min(max(f.prior * x, f.lo), f.hi)  # noqa: E731
        parts[which] = _set(parts[which], rest.split("."), update)
    return Model(**parts)


def value_of(model: Model, path: str) -> float:
    """The number at a path (a group's first number, for display)."""
    _, obj, rest = model.root(path)
    value = _walk(obj, rest.split("."), path)[2]
    while not isinstance(value, (int, float)):
        value = value[0] if isinstance(value, tuple) else getattr(value, dataclasses.fields(value)[0].name)
    return float(value)


def with_values(model: Model, values: dict[str, float]) -> Model:
    """The model with each path set to its value (a start point other than the prior): a path must
    be one a fit could free, and the value inside its bounds (ConfigError otherwise)."""
    free = [resolve(model, path) for path in values]
    for f, v in zip(free, values.values()):
        if f.group or not f.lo <= v <= f.hi or v <= 0.0:
            raise ConfigError(f"{f.path}: a start value must be a positive number inside [{f.lo:g}, {f.hi:g}], "
                              f"not {v:g}" + (" (a group is scaled, not set)" if f.group else ""))
    return apply(model, free, [v / f.prior for f, v in zip(free, values.values())])
