"""The whole control loop in one process and in simulated time: machine, slave, master.

Each cycle runs what the three processes of a deployment run, in the same order: the machine's
sensors are read; the slave estimates piston velocities, computes f_s = a_c·p_c − a_r·p_r and
the finger distance d; the master's reaction law turns them into T_r; the (simulated) operator
answers with a stick command; the slave's servos turn it into spool commands for the next period.
Experiments and calibration use this loop; the networked system puts Zenoh and CAN between
the same parts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.axes import AXES, GLOVE
from common.law_config import ControlLawConfig, FPreCurve
from master.reaction import AxisReaction, ReactionSample
from common.glove import normalised_distance
from slave.core import SlaveConfig
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo
from slave.sim.machine import SimulatedMachine
from slave.sim.plant import MachineConfig, default_plant


DEPLOYED_PERIOD_S = 1.0 / SlaveConfig().rate_hz  # the slave's loop, as deployed

@dataclass(frozen=True, slots=True)
class LoopConfig:
    period_s: float = 0.01  # control period (100 Hz), as the slave's CAN cycle
    law: ControlLawConfig = field(default_factory=ControlLawConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    machine: MachineConfig = field(default_factory=default_plant)
    seed: int = 0
    axis: int = GLOVE  # the axis the stick drives and the law watches; the others are held still
    f_pre: FPreCurve | None = None  # that axis's threshold (None: the law's, the glove's)


@dataclass(frozen=True, slots=True)
class Cycle:
    """One control cycle of the grasping axis, as the master sees it."""

    t_s: float
    y_m: float  # stick command Y_m applied this cycle
    y_s_m: float
    ydot_s_mps: float
    f_s_n: float
    d_m: float
    D: float
    reaction: ReactionSample


class SlaveSide:
    """The simulated machine with the slave's velocity estimator and servo on every axis: what a
    loop in simulated time puts the master's law in front of (one axis here, every axis in
    ``experiments.work``)."""

    def __init__(self, machine: MachineConfig, seed: int, period_s: float,
                 servo: ServoConfig | None = None, estimator: EstimatorConfig | None = None) -> None:
        self.machine = SimulatedMachine(machine, seed=seed)
        self.period_s = period_s
        self.servos = [VelocityServo(servo or ServoConfig()) for _ in AXES]
        self.estimators = [VelocityEstimator(estimator or EstimatorConfig()) for _ in AXES]
        self.strokes = [0.0] * len(AXES)  # every axis's stroke and velocity estimate, from the last sense()
        self.ydot = [0.0] * len(AXES)

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Read the sensors, update the estimates; the cap and rod pressures (Pa) per axis."""
        stroke, p_c, p_r = self.machine.sense()
        self.ydot = [est.update(float(y), self.period_s) for est, y in zip(self.estimators, stroke)]
        self.strokes = [float(y) for y in stroke]
        return p_c, p_r

    def drive(self, commands: list[float] | tuple[float, ...]) -> None:
        """The servos turn the stick commands into spools, and the machine runs one period."""
        self.machine.command([servo.update(y, v, self.period_s) for servo, y, v in zip(self.servos, commands, self.ydot)])
        self.machine.advance(self.period_s)


class ClosedLoop:
    """Machine + slave + master for one axis, the fork glove by default (the others held still)."""

    def __init__(self, cfg: LoopConfig | None = None) -> None:
        self.cfg = cfg or LoopConfig()
        self.side = SlaveSide(self.cfg.machine, self.cfg.seed, self.cfg.period_s, self.cfg.servo, self.cfg.estimator)
        self.machine = self.side.machine
        self.reaction = AxisReaction(self.cfg.law, self.cfg.f_pre)
        self._cylinders = [c.geometry for c in self.cfg.machine.cylinders]
        self.t_s = 0.0
        self._last_t_r = 0.0

    @property
    def last_t_r(self) -> float:
        return self._last_t_r

    @property
    def strokes(self) -> list[float]:
        """Every axis's stroke, from the last sense()."""
        return self.side.strokes

    def sense(self) -> tuple[float, float, float, float]:
        """The slave's view of the driven axis: (y_s, ẏ_s, f_s, d) from the sensors, d the glove's."""
        p_c, p_r = self.side.sense()
        a = self.cfg.axis
        f_s = self._cylinders[a].driving_force_n(float(p_c[a]), float(p_r[a]))
        d = self.cfg.machine.linkage.finger_distance_m(self.side.strokes[GLOVE])
        return self.side.strokes[a], self.side.ydot[a], f_s, d

    def step(self, y_m: float, sensed: tuple[float, float, float, float], f_pre_shift_n: float = 0.0) -> Cycle:
        """Apply the stick command to the driven axis for one period; return what the master
        computed (``f_pre_shift_n``: see ``AxisReaction.step``)."""
        y_s, ydot_s, f_s, d = sensed
        sample = self.reaction.step(self.t_s, y_m, ydot_s, f_s, d, f_pre_shift_n=f_pre_shift_n)
        self._last_t_r = sample.t_r
        linkage = self.cfg.machine.linkage
        cycle = Cycle(self.t_s, y_m, y_s, ydot_s, f_s, d, normalised_distance(d, linkage.d_open_m, linkage.d_closed_m),
                      sample)
        commands = [0.0] * len(AXES)
        commands[self.cfg.axis] = y_m
        self.side.drive(commands)
        self.t_s += self.cfg.period_s
        return cycle
