"""Bounded nonlinear least squares over the free parameters (scipy.optimize.least_squares).

The unknowns are log factors x = ln(value / prior), bounded by the parameters' physical bounds.
Every residual evaluation is a simulation, so the Jacobian is taken by forward differences in
x, evaluated in parallel worker processes. A simulated event such as "T_r reached 0.17" moves
in 10 ms steps, so the residuals are a fine staircase: a first pass with 10 % steps finds the
valley across it, a second with 3 % steps refines from there (``DIFF_STEPS``). A staircase also
holds local minima, so the descent starts from the best of the prior and ``starts`` points of a
scrambled Sobol sequence (scipy.stats.qmc, seeded: the same fit every run) spread over factors
1/``START_FACTOR`` to ``START_FACTOR`` of the priors, within the bounds. A parameter that no
residual moves where the descent ended may sit on a flat tread (a limit that is never reached,
such as a servo's authority above what any load asks of it): it is probed at ``PROBES`` points
over the same spread, the others held, and the descent resumes from a probe that lowers the cost.

Uncertainty: the covariance of x is s²·(JᵀJ)⁻¹ at the solution, with s² the residual variance
per degree of freedom when residuals are noise (a recording) or 1 when they are in units of
each target's tolerance (reported figures: σ is then the change that moves the fit by one
tolerance). A parameter is *determined* when its relative σ is at most ``DETERMINED_REL``, its
Jacobian column is not null and it did not end on a bound.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import qmc

from teleforce.identify.params import Free

DIFF_STEPS = (0.1, 0.03)  # coarse first (over the staircase), then fine from where it ended
DETERMINED_REL = 0.05
START_FACTOR = 5.0
PROBES = 8
_objective = None  # the worker process's objective (set by the pool's initializer)


class Objective(Protocol):
    def __call__(self, x: np.ndarray) -> np.ndarray: ...


def _init(objective) -> None:
    global _objective
    _objective = objective


def _eval(x: np.ndarray) -> np.ndarray:
    return _objective(x)


@dataclass(frozen=True)
class FitResult:
    free: list[Free]
    x: np.ndarray  # log factors
    residuals: np.ndarray
    prior_residuals: np.ndarray
    sigma_x: np.ndarray  # standard deviation of x (≈ relative σ of the value)
    determined: list[bool]
    why: list[str]  # why a parameter is not determined ("" if it is)
    evaluations: int
    wall_s: float
    message: str

    @property
    def factors(self) -> np.ndarray:
        return np.exp(self.x)

    @property
    def values(self) -> list[float]:
        return [f.prior * math.exp(x) for f, x in zip(self.free, self.x)]


def start_points(lo: np.ndarray, hi: np.ndarray, starts: int) -> np.ndarray:
    """``starts`` seeded Sobol points in log factor space around the priors, inside the bounds."""
    if starts <= 0:
        return np.empty((0, len(lo)))
    width = math.log(START_FACTOR)
    a, b = np.maximum(lo, -width), np.minimum(hi, width)
    unit = qmc.Sobol(d=len(lo), scramble=True, seed=0).random(starts)
    return a + unit * (b - a)


def fit(objective: Objective, free: list[Free], noise_residuals: bool, workers: int | None = None,
        max_iterations: int = 30, progress: Callable[[str], None] = lambda s: None, starts: int = 0) -> FitResult:
    """Least squares over ``free`` from the priors (x = 0), or from the best of ``starts`` points."""
    n = len(free)
    lo = np.array([f.log_bounds[0] for f in free])
    hi = np.array([f.log_bounds[1] for f in free])
    x0 = np.clip(np.zeros(n), lo, hi)
    workers = workers or min(n + 1, os.cpu_count() or 1)
    started = time.monotonic()
    evaluations = 0
    with ProcessPoolExecutor(max_workers=workers, initializer=_init, initargs=(objective,)) as pool:

        def fun(x: np.ndarray) -> np.ndarray:
            nonlocal evaluations
            evaluations += 1
            return np.asarray(pool.submit(_eval, x).result(), dtype=float)

        def jac(x: np.ndarray, f0: np.ndarray, step: float) -> np.ndarray:
            nonlocal evaluations
            steps = []
            for i in range(n):
                h = step if x[i] + step <= hi[i] else -step  # stay inside the bounds
                xi = x.copy()
                xi[i] += h
                steps.append((xi, h))
            cols = list(pool.map(_eval, [s[0] for s in steps]))
            evaluations += n
            progress(f"{evaluations} simulations, cost {0.5 * float(f0 @ f0):.4g}, "
                     f"factors {', '.join(f'{math.exp(v):.3f}' for v in x)}")
            return np.column_stack([(np.asarray(c) - f0) / h for c, (_, h) in zip(cols, steps)])

        r0 = fun(x0)
        cache: dict[bytes, np.ndarray] = {x0.tobytes(): r0}

        def fun_cached(x: np.ndarray) -> np.ndarray:
            key = x.tobytes()
            if key not in cache:
                cache[key] = fun(x)
            return cache[key]

        x = x0
        candidates = start_points(lo, hi, starts)
        if len(candidates):
            rs = [np.asarray(r, dtype=float) for r in pool.map(_eval, list(candidates))]
            costs = [float(r @ r) for r in rs]
            evaluations += len(candidates)
            best = int(np.argmin(costs))
            cache[candidates[best].tobytes()] = rs[best]  # the descent starts there: not simulated again
            progress(f"{evaluations} simulations, best of {len(candidates)} starts: cost {0.5 * costs[best]:.4g} "
                     f"(prior {0.5 * float(r0 @ r0):.4g})")
            if costs[best] < float(r0 @ r0):
                x = candidates[best]

        def descend(x: np.ndarray):
            for step in DIFF_STEPS:
                result = least_squares(fun_cached, x, jac=lambda x, step=step: jac(x, fun_cached(x), step),
                                       bounds=(lo, hi), method="trf", x_scale=1.0, max_nfev=max_iterations)
                x = result.x
            return result, jac(result.x, result.fun, DIFF_STEPS[-1])

        result, final_jac = descend(x)
        probed: set[int] = set()
        while flat := [i for i in range(n) if i not in probed and np.linalg.norm(final_jac[:, i]) < 1e-9]:
            i = flat[0]
            probed.add(i)
            width = math.log(START_FACTOR)
            points = [result.x.copy() for _ in range(PROBES)]
            for p, v in zip(points, np.linspace(max(lo[i], -width), min(hi[i], width), PROBES)):
                p[i] = v
            rs = [np.asarray(r, dtype=float) for r in pool.map(_eval, points)]
            evaluations += PROBES
            best = int(np.argmin([float(r @ r) for r in rs]))
            progress(f"{evaluations} simulations, {free[i].path} flat: probed {PROBES} values, best "
                     f"{free[i].prior * math.exp(points[best][i]):.4g} at cost {0.5 * float(rs[best] @ rs[best]):.4g}")
            if float(rs[best] @ rs[best]) < float(result.fun @ result.fun):
                cache[points[best].tobytes()] = rs[best]
                result, final_jac = descend(points[best])
    m = len(result.fun)
    s2 = float(result.fun @ result.fun) / max(m - n, 1) if noise_residuals else 1.0
    sigma, determined, why = _uncertainty(final_jac, s2, result.x, lo, hi)
    return FitResult(free, result.x, result.fun, r0, sigma, determined, why, evaluations,
                     time.monotonic() - started, result.message)


def _uncertainty(j: np.ndarray, s2: float, x: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    n = j.shape[1]
    jtj = j.T @ j
    sigma = np.full(n, math.inf)
    try:
        cov = np.linalg.pinv(jtj) * s2
        diag = np.diag(cov)
        sigma = np.where(diag > 0, np.sqrt(np.abs(diag)), math.inf)
    except np.linalg.LinAlgError:
        pass
    determined, why = [], []
    col_norm = np.linalg.norm(j, axis=0)
    for i in range(n):
        reason = ""
        if col_norm[i] < 1e-9:
            reason = (f"no residual moved at a {100 * DIFF_STEPS[-1]:.0f} % step of it (the data do not depend on it "
                      "there, or only in steps coarser than that)")
        elif x[i] - lo[i] < 1e-3 or hi[i] - x[i] < 1e-3:
            reason = "ended on a physical bound"
        elif not sigma[i] <= DETERMINED_REL:
            reason = f"σ {100 * sigma[i]:.0f} % > {100 * DETERMINED_REL:.0f} % (the data leave it loose or tied to another)"
        determined.append(not reason)
        why.append(reason)
    return sigma, determined, why
