"""The paper's free grasping experiment: fit the free-motion threshold f_pre (``calibrate f-pre``).

1. Sweep: the glove is driven through free space at many steady stick commands, both ways, over
   the whole stroke (many velocities and poses); steady samples (ẏ_s, f_s) are recorded.
2. Fit: one quadratic f = c2·ẏ² + c1·ẏ + c0 per direction (least squares).
3. Offset: a varied free-motion run (sinusoidal sweeps of growing amplitude, full-speed moves) is
   played with the fitted threshold, ``verify_runs`` times with fresh sensor noise; while T rises
   above 0 anywhere, the offset c0 of the branch that tripped is raised by ``offset_step_n`` and
   the runs repeated, until T stays 0 over every whole run. One run alone leaves the threshold on
   the edge of that run's noise; several make it hold for noise it has not seen.

The result is f_pre's coefficients, ready for the control law's config (``[law.f_pre]``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from common.law_config import ControlLawConfig, FPreCurve
from master.operator_sim import FreeMotion, Gesture, Hold, MoveTo, ScriptedOperator
from slave.sim.plant import MachineConfig, default_plant
from teleforce.loop import ClosedLoop, LoopConfig

SWEEP_LEVELS = (0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
OPEN_D_M, CLOSED_D_M = 0.70, 0.05  # sweep between these finger distances, clear of the stops


@dataclass(frozen=True, slots=True)
class Calibration:
    fitted: FPreCurve  # the least-squares fit, before the offset
    curve: FPreCurve  # with the offsets raised until T stays 0 in free motion
    samples: int
    iterations: int
    trips_per_iteration: tuple[int, ...]
    rms_residual_n: tuple[float, float]  # expand, contract


def _play(loop: ClosedLoop, gestures: list[Gesture], settle_s: float = 0.5):
    """Run gestures on the loop; yield (cycle, steady) where steady marks a settled command."""
    op = ScriptedOperator(gestures)
    index, started = -1, 0.0
    while True:
        sensed = loop.sense()
        y_m = op.command(loop.t_s, loop.last_t_r, sensed[3])
        if op.done:
            return
        if op.index != index:
            index, started = op.index, loop.t_s
        cycle = loop.step(y_m, sensed)
        g = op.current
        steady = isinstance(g, MoveTo) and loop.t_s - started > settle_s and abs(y_m - g.y_m) < 1e-9
        yield cycle, steady


def _loop(law: ControlLawConfig, seed: int, plant: MachineConfig | None) -> ClosedLoop:
    return ClosedLoop(LoopConfig(law=law, seed=seed, machine=plant or default_plant()))


def sweep(law: ControlLawConfig, seed: int = 0, plant: MachineConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Steady (ẏ_s, f_s) samples of free motion at every sweep level, both directions."""
    loop = _loop(law, seed, plant)
    gestures: list[Gesture] = [MoveTo("A", 0.6, OPEN_D_M)] if loop.machine.finger_distance_m > OPEN_D_M else []
    for level in SWEEP_LEVELS:
        gestures += [MoveTo("A", level, CLOSED_D_M), Hold("A", 0.3), MoveTo("A", -level, OPEN_D_M), Hold("A", 0.3)]
    v, f = [], []
    for cycle, steady in _play(loop, gestures):
        if steady:
            v.append(cycle.ydot_s_mps)
            f.append(cycle.f_s_n)
    return np.array(v), np.array(f)


def fit(v: np.ndarray, f: np.ndarray) -> tuple[FPreCurve, tuple[float, float]]:
    """Least-squares quadratic per direction; returns the curve and the RMS residuals."""
    curves, residuals = [], []
    for mask in (v >= 0.0, v < 0.0):
        if mask.sum() < 10:
            raise ValueError("too few free-motion samples in one direction to fit f_pre")
        coeffs = np.polyfit(v[mask], f[mask], 2)
        residuals.append(float(np.sqrt(np.mean((np.polyval(coeffs, v[mask]) - f[mask]) ** 2))))
        curves.append(tuple(float(c) for c in coeffs))
    # A fitted offset on the wrong side of zero would make a threshold below rest: clamp it.
    expand = (curves[0][0], curves[0][1], max(0.0, curves[0][2]))
    contract = (curves[1][0], curves[1][1], min(0.0, curves[1][2]))
    return FPreCurve(expand_n=expand, contract_n=contract), (residuals[0], residuals[1])


def free_motion_trips(law: ControlLawConfig, seed: int = 1, plant: MachineConfig | None = None) -> tuple[int, int]:
    """Cycles with T > 0 in a varied free-motion run: (while expanding, while contracting)."""
    loop = _loop(law, seed, plant)
    gestures: list[Gesture] = [
        MoveTo("A", 0.6, 0.45),
        FreeMotion("A", amplitudes=(0.2, 0.4, 0.6, 0.8, 1.0), period_s=3.0),
        MoveTo("A", -0.8, 0.6),  # full-speed moves stop short of the end stops: they are not free
        MoveTo("A", 1.0, 0.3),
        MoveTo("A", -1.0, 0.6),
    ]
    expand = contract = 0
    for cycle, _ in _play(loop, gestures):
        if cycle.reaction.gain > 0.0:
            if cycle.ydot_s_mps >= 0.0:
                expand += 1
            else:
                contract += 1
    return expand, contract


def calibrate(law: ControlLawConfig, seed: int = 0, offset_step_n: float = 20.0,
              verify_runs: int = 3, max_iterations: int = 100, plant: MachineConfig | None = None) -> Calibration:
    v, f = sweep(law, seed, plant)
    fitted, rms = fit(v, f)
    curve = fitted
    trips: list[int] = []
    for _ in range(max_iterations):
        cfg = replace(law, f_pre=curve)
        runs = [free_motion_trips(cfg, seed + 1 + k, plant) for k in range(verify_runs)]
        expand, contract = sum(r[0] for r in runs), sum(r[1] for r in runs)
        trips.append(expand + contract)
        if expand + contract == 0:
            return Calibration(fitted, curve, len(v), len(trips), tuple(trips), rms)
        e, c = curve.expand_n, curve.contract_n
        if expand:
            e = (e[0], e[1], e[2] + offset_step_n)
        if contract:
            c = (c[0], c[1], c[2] - offset_step_n)
        curve = FPreCurve(expand_n=e, contract_n=c)
    raise RuntimeError(f"T did not settle at 0 in free motion after {max_iterations} offset steps")
