"""The free grasping experiment on the machine itself: f_pre per axis, the bring-up's last steps.

As the simulator's calibration (``teleforce.experiments.calibrate`` and ``calibrate_axes``) does,
the sweep moves a stick command at the hand's speed (a stepped command would read the machine's
inertia as force) through the slave's own velocity servo, at each speed both ways between 30 %
and 70 % of the stroke; here the servo's spools go to the machine's valves through the profile. The glove and the swing are swept in
the pose they are in, the boom and the arm in two poses of the other (gravity's two mass moments
need both). What is recorded is what the master will see: ẏ_s from the slave's own velocity
estimator, f_s = a_c·p_c − a_r·p_r from the pressures.

1. Fit, as the simulator's: one quadratic per direction (Eq. 4), plus the linkage's mass moments
   for boom and arm (gravity ``compensated``), on the steady samples.
2. Offsets: the whole recording, every cycle with its starts and stops, replayed through the
   law the master runs (Eq. 3, as ``master.core`` applies it); while T rises above 0, the branch
   that tripped is raised past its largest excess plus ``MARGIN_N`` for noise not yet seen.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from common.axes import ARM, AXES, BOOM, GLOVE
from common.law_config import ControlLawConfig, FPreCurve
from master.operator_sim import OperatorConfig, hand_move
from master.reaction import AxisReaction
from slave.core import SlaveConfig
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo
from teleforce.bringup.link import NEUTRAL, MachineLink
from teleforce.experiments.calibrate_axes import MARGIN_N, POSE_FRACTIONS, SETTLE_S, SPAN, SPEEDS, Trips, fit

POSES = (POSE_FRACTIONS[1], POSE_FRACTIONS[3])  # of the other axis's stroke, for boom and arm
HAND = OperatorConfig()
MOVE_OPENING = (0.1, 0.3)  # the openings that take an axis to where a sweep starts: past the valve's
# overlap and the load's hold, and slow
MOVE_TOLERANCE_M = 0.003
MOVE_TIMEOUT_S = 20.0
LEG_TIMEOUT_S = 30.0  # one leg of the sweep at its speed: a piston that stops short is not free
REST_S = 0.8


class SweepFailed(RuntimeError):
    """The machine did not do what the sweep asked (a sensor silent, a device fault, an axis stuck)."""


@dataclass
class Recording:
    """Every cycle of an axis's sweep: what the master would see, and whether it was steady."""

    t_s: list[float]
    y_m: list[float]  # the stick command
    ydot_mps: list[float]
    f_s_n: list[float]
    d_m: list[float]
    strokes: list[tuple[float, ...]]
    steady: list[bool]

    @classmethod
    def empty(cls) -> "Recording":
        return cls([], [], [], [], [], [], [])


@dataclass(frozen=True, slots=True)
class MachineCalibration:
    axis: int
    law: ControlLawConfig  # the law with this axis's threshold (and gravity) as fitted and offset
    fitted: FPreCurve
    curve: FPreCurve
    samples: int
    cycles: int
    rms_residual_n: float
    trips_per_iteration: tuple[int, ...]


class _Sampler:
    """The link's readings of one axis, cycle by cycle, with the slave's velocity estimate."""

    def __init__(self, link: MachineLink, axis: int, slave: SlaveConfig) -> None:
        self.link, self.axis, self.slave = link, axis, slave
        self.estimator = VelocityEstimator(EstimatorConfig())
        self.servo = VelocityServo(ServoConfig())
        self.t_last: float | None = None
        self.ydot_mps = 0.0
        self.rec = Recording.empty()

    def cycle(self, y_m: float, steady: bool = False, record: bool = True) -> tuple[float, ...]:
        spools = list(NEUTRAL)
        spools[self.axis] = self.servo.update(y_m, self.ydot_mps, self.link.rate.period_s)
        link = self.link
        link.cycle(spools)
        if link.faults:
            fault = link.faults[0]
            raise SweepFailed(f"{link.devices.names.get(fault.axis, fault.axis)}: {fault.value} during the sweep")
        held = [f"{AXES[a]} {v}" for a in range(len(AXES)) if (v := link.value("status", a)) not in ("active", None)]
        if held:  # a driver that timed out or faulted: the sweep is not what was asked
            raise SweepFailed(f"valve driver not following during the sweep: {', '.join(held)}")
        strokes = tuple(link.value("stroke", a) for a in range(len(AXES)))
        p_c, p_r = link.value("p_cap", self.axis), link.value("p_rod", self.axis)
        wanted = [("stroke", a, v) for a, v in enumerate(strokes)] + [("p_cap", self.axis, p_c), ("p_rod", self.axis, p_r)]
        missing = [f"{AXES[a]} {kind}" for kind, a, v in wanted if not isinstance(v, float)]
        if missing:
            raise SweepFailed(f"no fresh reading of the {', '.join(missing)} during the sweep")
        dt = 0.0 if self.t_last is None else link.t_s - self.t_last
        self.t_last = link.t_s
        ydot = self.ydot_mps = self.estimator.update(strokes[self.axis], dt)
        if record:
            r = self.rec
            r.t_s.append(link.t_s)
            r.y_m.append(y_m)
            r.ydot_mps.append(ydot)
            r.f_s_n.append(self.slave.cylinders[self.axis].driving_force_n(p_c, p_r))
            r.d_m.append(self.slave.glove.finger_distance_m(strokes[GLOVE]))
            r.strokes.append(strokes)
            r.steady.append(steady)
        return strokes

    def move_to(self, axis: int, target_m: float) -> None:
        """Take ``axis`` to ``target_m`` at a small opening, then neutral (not recorded)."""
        started = time.monotonic()
        while True:
            spools = list(NEUTRAL)
            y = self.link.value("stroke", axis)
            error = target_m - y if isinstance(y, float) else 0.0
            if isinstance(y, float) and abs(error) < MOVE_TOLERANCE_M:
                break
            if time.monotonic() - started > MOVE_TIMEOUT_S:
                raise SweepFailed(f"the {AXES[axis]} did not reach {target_m:.3f} m in {MOVE_TIMEOUT_S:.0f} s "
                                  f"(at {y})")
            spools[axis] = float(np.sign(error) * np.clip(10.0 * abs(error), *MOVE_OPENING))
            self.link.cycle(spools)
        self.link.run(0.3)
        self.servo.reset()


def sweep(link: MachineLink, axis: int, speeds=SPEEDS, slave: SlaveConfig | None = None) -> Recording:
    """Every pose, every speed both ways; the recording of every cycle of the sweep itself."""
    slave = slave or SlaveConfig()
    strokes_m = [c.stroke_m for c in slave.cylinders]
    lo, hi = SPAN[0] * strokes_m[axis], SPAN[1] * strokes_m[axis]
    sampler = _Sampler(link, axis, slave)
    other = {BOOM: ARM, ARM: BOOM}.get(axis)
    for pose in POSES if other is not None else (None,):
        if other is not None:
            sampler.move_to(other, pose * strokes_m[other])
        sampler.move_to(axis, lo)
        stick = 0.0
        for level in speeds:
            for target, done in ((level, lambda y: y >= hi), (-level, lambda y: y <= lo)):
                started = link.t_s
                while True:
                    stick = hand_move(stick, target, link.rate.period_s, HAND)
                    strokes = sampler.cycle(stick, steady=link.t_s - started > SETTLE_S and abs(stick - target) < 1e-9)
                    if done(strokes[axis]):
                        break
                    if link.t_s - started > LEG_TIMEOUT_S:
                        raise SweepFailed(f"the {AXES[axis]} did not cover its span at stick {target:+.2f} "
                                          f"in {LEG_TIMEOUT_S:.0f} s")
                for _ in range(round(REST_S / link.rate.period_s)):  # the stick back to centre at the hand's speed
                    stick = hand_move(stick, 0.0, link.rate.period_s, HAND)
                    sampler.cycle(stick)
    return sampler.rec


def _with_threshold(law: ControlLawConfig, axis: int, curve: FPreCurve, q: tuple[float, float]) -> ControlLawConfig:
    if axis == GLOVE:
        return replace(law, f_pre=curve)
    gravity = "compensated" if axis in (BOOM, ARM) else law.axis_law(axis).gravity
    axis_law = replace(law.axis_law(axis), enabled=True, f_pre=curve, gravity=gravity, q_boom_kgm=q[0],
                       q_arm_kgm=q[1])
    return replace(law, **{AXES[axis]: axis_law})


def trips(law: ControlLawConfig, axis: int, rec: Recording) -> Trips:
    """The recording replayed through the law as the master runs it: the cycles with T > 0 per
    branch of Eq. 4's threshold, and how far |f_s| went past |f_pre| there."""
    if axis == GLOVE:
        reaction = AxisReaction(law)
    else:
        reaction = AxisReaction(law.for_axis(axis), variable_gain=law.axis_law(axis).variable_gain)
    expand = contract = 0
    over_e = over_c = 0.0
    for t, y_m, ydot, f_s, d, strokes in zip(rec.t_s, rec.y_m, rec.ydot_mps, rec.f_s_n, rec.d_m, rec.strokes):
        f = law.work_force_n(axis, f_s, strokes)
        shift = law.threshold_shift_n(axis, strokes)
        sample = reaction.step(t, y_m, ydot, f, d, f_pre_shift_n=shift)
        if sample.gain > 0.0:
            excess = abs(f) - abs(sample.f_pre_n)
            at_rest = abs(ydot) < law.rest_band_mps
            if (f - shift >= 0.0) if at_rest else (ydot >= 0.0):
                expand, over_e = expand + 1, max(over_e, excess)
            else:
                contract, over_c = contract + 1, max(over_c, excess)
    return Trips(expand, contract, over_e, over_c)


def calibrate_on_machine(link: MachineLink, axis: int, law: ControlLawConfig, speeds=SPEEDS,
                         margin_n: float = MARGIN_N, max_iterations: int = 10) -> MachineCalibration:
    rec = sweep(link, axis, speeds)
    # The fit and the replays take a second or two: the valve drivers keep getting neutral
    # commands meanwhile, or their own timeouts would take them out of following.
    with ThreadPoolExecutor(1) as pool:
        done = pool.submit(fit_threshold, rec, axis, law, margin_n, max_iterations)
        while not done.done():
            link.cycle()
        return done.result()


def fit_threshold(rec: Recording, axis: int, law: ControlLawConfig, margin_n: float = MARGIN_N,
                  max_iterations: int = 10) -> MachineCalibration:
    """Fit on the recording's steady samples, then raise the offsets until its replay keeps T at 0."""
    steady = np.array(rec.steady)
    v, f = np.array(rec.ydot_mps)[steady], np.array(rec.f_s_n)[steady]
    poses = np.array(rec.strokes)[steady] if steady.any() else np.zeros((0, len(AXES)))
    gravity = "compensated" if axis in (BOOM, ARM) else "none"
    fitted, q, rms = fit(axis, law.linkage, v, f, poses[:, BOOM], poses[:, ARM], gravity)
    curve, counts = fitted, []
    for _ in range(max_iterations):
        cfg = _with_threshold(law, axis, curve, q)
        seen = trips(cfg, axis, rec)
        counts.append(seen.total)
        if seen.total == 0:
            return MachineCalibration(axis, cfg, fitted, curve, int(steady.sum()), len(rec.t_s), rms, tuple(counts))
        e, c = curve.expand_n, curve.contract_n
        curve = FPreCurve(
            expand_n=(e[0], e[1], e[2] + (seen.excess_expand_n + margin_n if seen.expand else 0.0)),
            contract_n=(c[0], c[1], c[2] - (seen.excess_contract_n + margin_n if seen.contract else 0.0)))
    raise SweepFailed(f"T did not settle at 0 over the {AXES[axis]}'s free motion after {max_iterations} offset "
                      f"steps (cycles with T > 0 per step: {', '.join(map(str, counts))})")
