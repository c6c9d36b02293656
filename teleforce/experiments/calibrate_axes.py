"""The free grasping experiment for swing, boom and arm: f_pre per axis over the workspace.

The glove's calibration (``calibrate``) sweeps one axis whose free-motion force is friction
alone. Boom and arm also carry the linkage's weight, which depends on the pose of both
(``common.kinematics``): in one pose the arm cylinder is pulled out by gravity, in another it
holds the arm up. So each axis is swept in five poses of the others, at eleven speeds each way,
with the stick moved at the hand's speed (the scripted operator's ``max_rate_per_s``: a stepped
stick would read the machine's inertia as force) and the loop at the slave's rate:

1. Sweep: steady (ẏ_s, f_s, strokes) samples of free motion.
2. Fit, one linear least-squares problem: a quadratic per direction (Eq. 4's form, the friction)
   plus gravity, g·Σ qₖ·∂zₖ/∂y, whose basis comes from the linkage's geometry (the machine's
   drawings) and whose mass moments qₖ are fitted: q_boom = m_boom·c_boom + m_arm·l_boom (what
   rides on the boom's elevation) and q_arm = m_arm·c_arm (on the arm's direction). Swing has
   no gravity term.
3. Offset: free motion in every pose at every speed is played with the threshold, ``verify_runs``
   times with fresh sensor noise; while T rises above 0, the offset of the branch that tripped is
   raised past the largest excess of |f_s| over |f_pre| seen, by ``margin_n`` for unseen noise.

Reading ``gravity``: ``"compensated"`` (default) takes the fitted gravity off f_s before Eq. 3;
``"pose"`` fits the same and adds gravity(pose) to the threshold instead, leaving f_s as
measured; ``"none"`` fits f_pre to f_s as it is, over all poses (the offset must then cover
gravity's whole spread). Eq. 3 keeps T at 0 while |f_s| ≤ |f_pre|, a test of magnitudes: with
the threshold moved by gravity, the retracting boom's f_s lies on either side of zero depending
on the pose, and the retracting offset settles only far enough down to lie beyond it everywhere
(on the default plant −13.3 kN, against −2.2 compensated).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from common.axes import ARM, AXES, BOOM, GLOVE, SWING
from common.kinematics import BoomArm, gravity_basis
from common.law_config import AxisLaw, ControlLawConfig, FPreCurve
from master.operator_sim import OperatorConfig, hand_move
from slave.sim.plant import MachineConfig, default_plant
from teleforce.loop import DEPLOYED_PERIOD_S, ClosedLoop, LoopConfig

SPEEDS = (0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)  # stick commands, each way
POSE_FRACTIONS = (0.1, 0.3, 0.5, 0.7, 0.9)  # of the other axes' strokes
SPAN = (0.3, 0.7)  # the swept axis moves between these fractions of its stroke, clear of the stops
SETTLE_S = 0.5
PERIOD_S = DEPLOYED_PERIOD_S  # the axis calibration runs at the deployed rate
REST_S = 0.8  # the stick back to centre at the hand's speed, then still
HAND = OperatorConfig()  # the stick moves at the hand's speed (the scripted operator's), never in steps
MARGIN_N = 100.0  # above the largest excess seen: room for sensor noise the runs have not seen


@dataclass(frozen=True, slots=True)
class AxisCalibration:
    axis: int
    fitted: FPreCurve  # the least-squares quadratics, before the offsets
    law: AxisLaw  # the axis's law: the threshold with its offsets raised, force limits, gravity
    linkage: BoomArm  # the geometry its gravity was fitted on (the master's [law.linkage])
    samples: int
    trips_per_iteration: tuple[int, ...]
    rms_residual_n: float

    @property
    def curve(self) -> FPreCurve:
        return self.law.f_pre


def axis_law(law: ControlLawConfig, plant: MachineConfig, axis: int) -> ControlLawConfig:
    """The law with the axis's own force limits (Eq. 3's f_e_max and f_c_max: its stall forces)
    and the machine's boom–arm geometry (its drawings; the masses are what the fit finds)."""
    c = plant.cylinders[axis]
    linkage = replace(plant.boom_arm, boom_mass_kg=0.0, arm_mass_kg=0.0)
    return replace(law, f_e_max_n=c.geometry.a_c_m2 * c.supply_pa, f_c_max_n=-c.geometry.a_r_m2 * c.supply_pa,
                   linkage=linkage)


def in_free_space(plant: MachineConfig) -> MachineConfig:
    """The plant with nothing to touch: the ground out of reach and the wall beyond the swing's
    stroke (the paper's free grasping experiment is done in the air)."""
    env = replace(plant.environment, ground_z_m=-20.0, wall_swing_stroke_m=5.0)
    return replace(plant, environment=env)


def poses(axis: int, plant: MachineConfig) -> list[tuple[float, ...]]:
    """Initial strokes: the swept axis mid-span, the others at five points of their strokes."""
    strokes = [c.geometry.stroke_m for c in plant.cylinders]
    out = []
    for f in POSE_FRACTIONS:
        pose = [0.5 * s for s in strokes]
        pose[GLOVE] = plant.initial_stroke_m[GLOVE]  # the glove open
        others = {SWING: (BOOM, ARM), BOOM: (ARM,), ARM: (BOOM,)}[axis]
        for k, other in enumerate(others):
            pose[other] = (f if k == 0 else 1.0 - f) * strokes[other]
        pose[axis] = SPAN[0] * strokes[axis]
        out.append(tuple(pose))
    return out


def _runs(axis: int, law: ControlLawConfig, plant: MachineConfig, seed: int, curve: FPreCurve | None,
          model: AxisLaw | None):
    """Every pose, every speed both ways: yields (loop, cycle, steady, the threshold's shift) per
    control cycle."""
    stroke = plant.cylinders[axis].geometry.stroke_m
    dt = PERIOD_S
    lo, hi = SPAN[0] * stroke, SPAN[1] * stroke
    master = None if model is None else replace(law, **{AXES[axis]: model})  # the law the master would run
    for k, pose in enumerate(poses(axis, plant)):
        loop = ClosedLoop(LoopConfig(period_s=dt, law=law, seed=seed * 101 + k,
                                     machine=replace(plant, initial_stroke_m=pose),
                                     axis=axis, f_pre=curve))
        stick = 0.0
        for level in SPEEDS:
            for target, done in ((level, lambda y: y >= hi), (-level, lambda y: y <= lo)):
                started = loop.t_s
                while True:
                    sensed = loop.sense()
                    if done(sensed[0]) or loop.t_s - started > 60.0:
                        break
                    shift = 0.0
                    if master is not None:  # the master's view: gravity off f_s, or into the threshold
                        sensed = (sensed[0], sensed[1], master.work_force_n(axis, sensed[2], loop.strokes), sensed[3])
                        shift = master.threshold_shift_n(axis, loop.strokes)
                    stick = hand_move(stick, target, dt, HAND)
                    cycle = loop.step(stick, sensed, shift)
                    yield loop, cycle, loop.t_s - started > SETTLE_S, shift
                for _ in range(round(REST_S / dt)):  # the stick back to centre, a moment at rest before turning
                    stick = hand_move(stick, 0.0, dt, HAND)
                    loop.step(stick, loop.sense())


def sweep(axis: int, law: ControlLawConfig, plant: MachineConfig, seed: int = 0):
    """Steady samples: velocities, forces and the (boom, arm) strokes at each."""
    v, f, yb, ya = [], [], [], []
    for loop, cycle, steady, _ in _runs(axis, law, plant, seed, None, None):
        if steady:
            v.append(cycle.ydot_s_mps)
            f.append(cycle.f_s_n)
            yb.append(loop.strokes[BOOM])
            ya.append(loop.strokes[ARM])
    return np.array(v), np.array(f), np.array(yb), np.array(ya)


def fit(axis: int, linkage: BoomArm, v, f, y_boom, y_arm, gravity: str) -> tuple[FPreCurve, tuple[float, float], float]:
    """Quadratic per direction, plus gravity's mass moments when compensated (least squares)."""
    up, down = (v >= 0.0).astype(float), (v < 0.0).astype(float)
    if min(up.sum(), down.sum()) < 10:
        raise ValueError(f"too few free-motion samples of the {AXES[axis]} in one direction to fit f_pre")
    cols = [v * v * up, v * up, up, v * v * down, v * down, down]
    names_q: list[str] = []
    if gravity in ("compensated", "pose") and axis in (BOOM, ARM):
        b = np.array([gravity_basis(linkage, axis, p, q) for p, q in zip(y_boom, y_arm)])
        cols += [b[:, 0]] if axis == BOOM else []
        cols += [b[:, 1]]
        names_q = (["q_boom"] if axis == BOOM else []) + ["q_arm"]
    a = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(a, f, rcond=None)
    rms = float(np.sqrt(np.mean((a @ coef - f) ** 2)))
    q = dict(zip(names_q, coef[6:]))
    expand = (float(coef[0]), float(coef[1]), max(0.0, float(coef[2])))
    contract = (float(coef[3]), float(coef[4]), min(0.0, float(coef[5])))
    return FPreCurve(expand_n=expand, contract_n=contract), (float(q.get("q_boom", 0.0)), float(q.get("q_arm", 0.0))), rms


@dataclass(frozen=True, slots=True)
class Trips:
    """Free-motion cycles with T > 0 per branch of the threshold that was in use (Eq. 4's
    quadratic for ẏ ≥ 0 or ẏ < 0), and how far |f_s| went past |f_pre| there. Eq. 3 reacts when
    |f_s| > |f_pre| whatever the sign: lowering the boom with its weight not taken off, f_s is
    the push that holds it up, beyond the (negative) threshold of the retracting branch."""

    expand: int = 0
    contract: int = 0
    excess_expand_n: float = 0.0
    excess_contract_n: float = 0.0

    @property
    def total(self) -> int:
        return self.expand + self.contract


def free_motion_trips(axis: int, law: ControlLawConfig, plant: MachineConfig, curve: FPreCurve,
                      model: AxisLaw | None, seed: int) -> Trips:
    """T over every pose and speed, with the threshold ``curve`` (and gravity taken off with ``model``)."""
    expand = contract = 0
    over_e = over_c = 0.0
    for _, cycle, _, shift in _runs(axis, law, plant, seed, curve, model):
        if cycle.reaction.gain > 0.0:
            excess = abs(cycle.f_s_n) - abs(cycle.reaction.f_pre_n)
            at_rest = abs(cycle.ydot_s_mps) < law.rest_band_mps  # f_pre_n's rule for the branch
            if (cycle.f_s_n - shift >= 0.0) if at_rest else (cycle.ydot_s_mps >= 0.0):
                expand += 1
                over_e = max(over_e, excess)
            else:
                contract += 1
                over_c = max(over_c, excess)
    return Trips(expand, contract, over_e, over_c)


def calibrate_axis(axis: int, law: ControlLawConfig, plant: MachineConfig | None = None, gravity: str = "compensated",
                   seed: int = 0, verify_runs: int = 2, margin_n: float = MARGIN_N,
                   max_iterations: int = 10) -> AxisCalibration:
    if axis not in (SWING, BOOM, ARM):
        raise ValueError("calibrate_axis takes swing, boom or arm (the glove: calibrate.calibrate)")
    if gravity not in ("compensated", "pose", "none"):
        raise ValueError(f"gravity must be compensated, pose or none, got {gravity!r}")
    plant = in_free_space(plant or default_plant())
    law = axis_law(law, plant, axis)
    v, f, yb, ya = sweep(axis, law, plant, seed)
    fitted, (q_boom, q_arm), rms = fit(axis, law.linkage, v, f, yb, ya, gravity)
    # The fit measures the threshold; the axis's readings (noticeable torque, variable gain) are
    # choices, kept as ``law`` has them.
    result = replace(law.axis_law(axis), enabled=True, f_pre=fitted, f_e_max_n=law.f_e_max_n,
                     f_c_max_n=law.f_c_max_n, gravity=gravity, q_boom_kgm=q_boom, q_arm_kgm=q_arm)
    use_model = result if gravity in ("compensated", "pose") and axis in (BOOM, ARM) else None
    curve, trips = fitted, []
    seeds = [seed + 1 + k for k in range(verify_runs)]
    # The verification runs are independent simulations (a seed each): one process per core.
    with ProcessPoolExecutor(max_workers=min(verify_runs, os.cpu_count() or 1)) as pool:
        for _ in range(max_iterations):
            runs = list(pool.map(partial(free_motion_trips, axis, law, plant, curve, use_model), seeds))
            trips.append(sum(r.total for r in runs))
            if trips[-1] == 0:
                return AxisCalibration(axis, fitted, replace(result, f_pre=curve), law.linkage, len(v), tuple(trips),
                                       rms)
            # Raise the branch that tripped past the largest excess seen, plus a step: inertia at the
            # start of a move shows as force, and this reaches the offset in a few runs, not hundreds.
            up = max(r.excess_expand_n for r in runs)
            down = max(r.excess_contract_n for r in runs)
            e, c = curve.expand_n, curve.contract_n
            curve = FPreCurve(expand_n=(e[0], e[1], e[2] + (up + margin_n if up else 0.0)),
                              contract_n=(c[0], c[1], c[2] - (down + margin_n if down else 0.0)))
    raise RuntimeError(f"{AXES[axis]}: T did not settle at 0 in free motion after {max_iterations} offset steps "
                       f"(cycles with T > 0 per step: {', '.join(map(str, trips))})")
