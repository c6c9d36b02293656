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

from common.axes import AXES, GLOVE
from common.law_config import ControlLawConfig, FPreCurve
from master.reaction import AxisReaction, ReactionSample
from common.glove import normalised_distance
from slave.core import SlaveConfig
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo
from slave.sim.machine import MachineConfig, SimulatedMachine
from slave.sim.plant import default_plant


DEPLOYED_PERIOD_S = 1.0 / SlaveConfig().rate_hz  # the slave's loop and the simulated machine's, as deployed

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


class ClosedLoop:
    """Machine + slave + master for one axis, the fork glove by default (the others held still)."""

    def __init__(self, cfg: LoopConfig | None = None) -> None:
        self.cfg = cfg or LoopConfig()
        self.machine = SimulatedMachine(self.cfg.machine, seed=self.cfg.seed)
        self.servos = [VelocityServo(self.cfg.servo) for _ in AXES]
        self.estimators = [VelocityEstimator(self.cfg.estimator) for _ in AXES]
        self.reaction = AxisReaction(self.cfg.law, self.cfg.f_pre)
        self._cylinders = [c.geometry for c in self.cfg.machine.cylinders]
        self.t_s = 0.0
        self._last_t_r = 0.0
        self._ydot = [0.0] * len(AXES)  # the slave's velocity estimates, from the last sense()
        self.strokes = [0.0] * len(AXES)  # every axis's stroke, from the last sense()

    @property
    def last_t_r(self) -> float:
        return self._last_t_r

    def sense(self) -> tuple[float, float, float, float]:
        """The slave's view of the driven axis: (y_s, ẏ_s, f_s, d) from the sensors, d the glove's."""
        stroke, p_c, p_r = self.machine.sense()
        ydot = [est.update(float(y), self.cfg.period_s) for est, y in zip(self.estimators, stroke)]
        a = self.cfg.axis
        f_s = self._cylinders[a].driving_force_n(float(p_c[a]), float(p_r[a]))
        d = self.cfg.machine.linkage.finger_distance_m(float(stroke[GLOVE]))
        self._ydot = ydot
        self.strokes = [float(y) for y in stroke]
        return float(stroke[a]), ydot[a], f_s, d

    def step(self, y_m: float, sensed: tuple[float, float, float, float], f_pre_shift_n: float = 0.0) -> Cycle:
        """Apply the stick command to the driven axis for one period; return what the master
        computed (``f_pre_shift_n``: see ``AxisReaction.step``)."""
        y_s, ydot_s, f_s, d = sensed
        sample = self.reaction.step(self.t_s, y_m, ydot_s, f_s, d, f_pre_shift_n=f_pre_shift_n)
        self._last_t_r = sample.t_r
        commands = [0.0] * len(AXES)
        commands[self.cfg.axis] = y_m
        spools = [servo.update(y, v, self.cfg.period_s) for servo, y, v in zip(self.servos, commands, self._ydot)]
        self.machine.command(spools)
        cycle = Cycle(self.t_s, y_m, y_s, ydot_s, f_s, d,
                      normalised_distance(d, self.cfg.machine.linkage.d_open_m, self.cfg.machine.linkage.d_closed_m), sample)
        self.machine.advance(self.cfg.period_s)
        self.t_s += self.cfg.period_s
        return cycle
