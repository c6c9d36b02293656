"""The paper's reaction-torque law as pure functions: floats in, float out, or numpy arrays.

Non-dimensional quantities follow the paper: Y_m = y_m / y_0m (joystick), Ẏ_s = ẏ_s / ẏ_0s
(piston velocity), T_r = τ_r / τ_0r (reaction torque, saturated to the motor's [−1, 1]).
The readings of the paper's ambiguities are documented and switched in ``law_config``.

Each equation is written once, for scalars: the loops call it every cycle with floats, where
numpy's per-call overhead would be most of the cost. Arrays (or lists) are taken element by
element, for offline analysis and tests. The loops call the floats-only form, ``fn.scalar``:
looking at every argument for an array was a fifth of the simulated closed loop's time.
"""

from __future__ import annotations

import functools
import inspect
import math
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from common.law_config import ControlLawConfig, FPreCurve

Array = NDArray[np.float64]
_ARRAYS = (np.ndarray, list, tuple)


def _elementwise(fn: Callable[..., float]) -> Callable[..., float | Array]:
    """``fn`` of floats, also applied element by element to array arguments (not ``curve``, ``cfg``)."""
    vec = np.vectorize(fn, otypes=[float], excluded={"curve", "cfg"})
    signature = inspect.signature(fn)

    def vectorised(args, kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        return vec(**bound.arguments)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        # A loop in plain code, not any() over a generator: this check runs on every call of the
        # control loop, and was a third of the law's cost.
        for v in args:
            if isinstance(v, _ARRAYS):
                return vectorised(args, kwargs)
        for v in kwargs.values():
            if isinstance(v, _ARRAYS):
                return vectorised(args, kwargs)
        return fn(*args, **kwargs)

    call.scalar = fn
    return call


def _poly(coeffs: tuple[float, float, float], v: float) -> float:
    c2, c1, c0 = coeffs
    return (c2 * v + c1) * v + c0


def _sign(x: float) -> float:
    return float((x > 0.0) - (x < 0.0))


@_elementwise
def f_pre_n(ydot_s_mps: float, curve: FPreCurve, cfg: ControlLawConfig, f_s_n: float = 0.0) -> float:
    """Free-motion threshold f_pre in N, paper Eq. 4, one quadratic per direction.

    Reading: ẏ_s is taken in m/s unless ``cfg.f_pre_velocity == "normalised"``. Within
    ``cfg.rest_band_mps`` of rest the threshold is the rest value c0 of the direction of
    ``f_s_n`` (see ``law_config``), so estimator noise does not flip the branch.
    """
    if abs(ydot_s_mps) < cfg.rest_band_mps:
        return float(curve.expand_n[2] if f_s_n >= 0.0 else curve.contract_n[2])
    v = ydot_s_mps / cfg.ydot_0s_mps if cfg.f_pre_velocity == "normalised" else float(ydot_s_mps)
    return _poly(curve.expand_n if v >= 0.0 else curve.contract_n, v)


@_elementwise
def overall_gain(f_s_n: float, f_pre: float, cfg: ControlLawConfig) -> float:
    """Master overall gain T, paper Eq. 3, clipped to [0, 1]. T > 0 means grasping.

    T = 0 if |f_s| ≤ |f_pre|; (f_s − f_pre)/(f_e_max − f_pre) if f_s > 0 and f_s > f_pre;
    (f_s − f_pre)/(f_c_max − f_pre) if f_s < 0 and f_s < f_pre.
    """
    if not abs(f_s_n) > abs(f_pre):
        return 0.0
    # A threshold at or beyond the force limit leaves no room: any excess is full gain.
    if f_s_n > 0.0 and f_s_n > f_pre:
        den = cfg.f_e_max_n - f_pre
        gain = (f_s_n - f_pre) / den if den > 0.0 else 1.0
    elif f_s_n < 0.0 and f_s_n < f_pre:
        den = cfg.f_c_max_n - f_pre
        gain = (f_s_n - f_pre) / den if den < 0.0 else 1.0
    else:
        return 0.0
    return min(max(gain, 0.0), 1.0)


@_elementwise
def force_term(f_s_n: float, cfg: ControlLawConfig) -> float:
    """The driving-force term of Eq. 2 for k_tm = 1, in units of τ_0r.

    Reading ``normalised`` (default): F_s = f_s / f_e_max (f_s ≥ 0), f_s / |f_c_max| (f_s < 0).
    Reading ``torque``: k_f·f_s / τ_0r, Eq. 2 taken literally in Nm.
    """
    if cfg.force_term == "torque":
        return cfg.k_f_nm_per_n * f_s_n / cfg.tau_0r_nm
    return f_s_n / cfg.f_e_max_n if f_s_n >= 0.0 else f_s_n / abs(cfg.f_c_max_n)


@_elementwise
def reaction_conventional(gain: float, y_m: float, ydot_s: float, f_s_n: float, k_tm: float,
                          cfg: ControlLawConfig) -> float:
    """Unsaturated conventional reaction, paper Eq. 2: T·{K_p·(Y_m − Ẏ_s) + k_tm·F_s}.

    ``y_m`` and ``ydot_s`` are the non-dimensional Y_m and Ẏ_s. Not clipped, because the
    soft-object gain of Eq. 6 is computed from this raw value; use ``saturate`` for output.
    """
    return gain * (cfg.k_p * (y_m - ydot_s) + k_tm * force_term.scalar(f_s_n, cfg))


@_elementwise
def reaction_improved(gain: float, y_m: float, ydot_s: float, f_s_n: float, k_tm: float,
                      cfg: ControlLawConfig, decided: bool = False) -> float:
    """Unsaturated improved reaction, paper Eq. 5 with the noticeable torque T_s.

    ``decided``: Fig. 5 has classified the grasp (soft or hard). Where T_s enters is
    ``cfg.noticeable_torque`` (law_config):

    - ``classified`` (default): T_r,conv(k_tm), plus sign(f_s)·T_s once the grasp is classified;
    - ``contact``: T_r,conv(k_tm) + sign(f_s)·T_s whenever T > 0, felt at first contact;
    - ``literal``: T·{K_p(Y_m − Ẏ_s) + k_tm·F_s + T_s}, Eq. 5 as printed.
    """
    conv = reaction_conventional.scalar(gain, y_m, ydot_s, f_s_n, k_tm, cfg)
    if cfg.noticeable_torque == "literal":
        return conv + gain * cfg.t_s
    if gain > 0.0 and (decided or cfg.noticeable_torque == "contact"):
        return conv + _sign(f_s_n) * cfg.t_s
    return conv


@_elementwise
def saturate(t_r: float) -> float:
    """The motor's limit: T_r saturated to [−1, 1]."""
    return min(max(float(t_r), -1.0), 1.0)


def soft_gain(t_r_conv_unit: float, cfg: ControlLawConfig) -> int:
    """Variable torque gain for a soft object, paper Eq. 6: max(1, round(T_g / T_r,conv(k_tm = 1))).

    The magnitude of T_r,conv is used so a contracting grasp gets the same gain; a reaction of
    zero (or one so small that the gain would exceed ``cfg.k_tm_max``) gives ``cfg.k_tm_max``: the
    cap keeps a vanishing reaction from turning into an unbounded gain.
    """
    magnitude = abs(float(t_r_conv_unit))
    if magnitude * cfg.k_tm_max <= cfg.t_g:
        return cfg.k_tm_max
    return max(1, min(cfg.k_tm_max, int(math.floor(cfg.t_g / magnitude + 0.5))))


@_elementwise
def joystick_command(y_m_m: float, cfg: ControlLawConfig) -> float:
    """Non-dimensional Y_m = y_m / y_0m, clipped to [−1, 1]."""
    return min(max(y_m_m / cfg.y_0m_m, -1.0), 1.0)
