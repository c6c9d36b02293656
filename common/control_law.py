"""The paper's reaction-torque law as pure, vectorised functions (numpy arrays or floats in).

Non-dimensional quantities follow the paper: Y_m = y_m / y_0m (joystick), Ẏ_s = ẏ_s / ẏ_0s
(piston velocity), T_r = τ_r / τ_0r (reaction torque, saturated to the motor's [−1, 1]).
The readings of the paper's ambiguities are documented and switched in ``law_config``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.law_config import ControlLawConfig, FPreCurve

Array = NDArray[np.float64]


def _poly(coeffs: tuple[float, float, float], v: Array) -> Array:
    c2, c1, c0 = coeffs
    return (c2 * v + c1) * v + c0


def f_pre_n(ydot_s_mps: ArrayLike, curve: FPreCurve, cfg: ControlLawConfig,
            f_s_n: ArrayLike = 0.0) -> Array:
    """Free-motion threshold f_pre in N, paper Eq. 4, one quadratic per direction.

    Reading: ẏ_s is taken in m/s unless ``cfg.f_pre_velocity == "normalised"``. Within
    ``cfg.rest_band_mps`` of rest the threshold is the rest value c0 of the direction of
    ``f_s_n`` (see ``law_config``), so estimator noise does not flip the branch.
    """
    v_mps = np.asarray(ydot_s_mps, dtype=float)
    v = v_mps / cfg.ydot_0s_mps if cfg.f_pre_velocity == "normalised" else v_mps
    moving = np.where(v >= 0.0, _poly(curve.expand_n, v), _poly(curve.contract_n, v))
    at_rest = np.where(np.asarray(f_s_n, dtype=float) >= 0.0, curve.expand_n[2], curve.contract_n[2])
    return np.where(np.abs(v_mps) < cfg.rest_band_mps, at_rest, moving)


def overall_gain(f_s_n: ArrayLike, f_pre: ArrayLike, cfg: ControlLawConfig) -> Array:
    """Master overall gain T, paper Eq. 3, clipped to [0, 1]. T > 0 means grasping.

    T = 0 if |f_s| ≤ |f_pre|; (f_s − f_pre)/(f_e_max − f_pre) if f_s > 0 and f_s > f_pre;
    (f_s − f_pre)/(f_c_max − f_pre) if f_s < 0 and f_s < f_pre.
    """
    f_s = np.asarray(f_s_n, dtype=float)
    f_pre = np.asarray(f_pre, dtype=float)
    active = np.abs(f_s) > np.abs(f_pre)
    expand = active & (f_s > 0.0) & (f_s > f_pre)
    contract = active & (f_s < 0.0) & (f_s < f_pre)
    den_e = cfg.f_e_max_n - f_pre
    den_c = cfg.f_c_max_n - f_pre
    with np.errstate(divide="ignore", invalid="ignore"):
        # A threshold at or beyond the force limit leaves no room: any excess is full gain.
        t_e = np.where(den_e > 0.0, (f_s - f_pre) / den_e, 1.0)
        t_c = np.where(den_c < 0.0, (f_s - f_pre) / den_c, 1.0)
    gain = np.where(expand, t_e, np.where(contract, t_c, 0.0))
    return np.clip(gain, 0.0, 1.0)


def force_term(f_s_n: ArrayLike, cfg: ControlLawConfig) -> Array:
    """The driving-force term of Eq. 2 for k_tm = 1, in units of τ_0r.

    Reading ``normalised`` (default): F_s = f_s / f_e_max (f_s ≥ 0), f_s / |f_c_max| (f_s < 0).
    Reading ``torque``: k_f·f_s / τ_0r, Eq. 2 taken literally in Nm.
    """
    f_s = np.asarray(f_s_n, dtype=float)
    if cfg.force_term == "torque":
        return cfg.k_f_nm_per_n * f_s / cfg.tau_0r_nm
    return np.where(f_s >= 0.0, f_s / cfg.f_e_max_n, f_s / abs(cfg.f_c_max_n))


def reaction_conventional(gain: ArrayLike, y_m: ArrayLike, ydot_s: ArrayLike, f_s_n: ArrayLike,
                          k_tm: ArrayLike, cfg: ControlLawConfig) -> Array:
    """Unsaturated conventional reaction, paper Eq. 2: T·{K_p·(Y_m − Ẏ_s) + k_tm·F_s}.

    ``y_m`` and ``ydot_s`` are the non-dimensional Y_m and Ẏ_s. Not clipped, because the
    soft-object gain of Eq. 6 is computed from this raw value; use ``saturate`` for output.
    """
    g = np.asarray(gain, dtype=float)
    velocity = cfg.k_p * (np.asarray(y_m, dtype=float) - np.asarray(ydot_s, dtype=float))
    return g * (velocity + np.asarray(k_tm, dtype=float) * force_term(f_s_n, cfg))


def reaction_improved(gain: ArrayLike, y_m: ArrayLike, ydot_s: ArrayLike, f_s_n: ArrayLike,
                      k_tm: ArrayLike, cfg: ControlLawConfig) -> Array:
    """Unsaturated improved reaction, paper Eq. 5 with the noticeable torque T_s.

    Reading ``step`` (default): T_r = T_r,conv(k_tm) + sign(f_s)·T_s when T > 0, else 0, so the
    start of a grasp is felt at once. Reading ``literal``: T·{K_p(Y_m − Ẏ_s) + k_tm·F_s + T_s},
    Eq. 5 as printed, which scales T_s by T and keeps it unnoticeable at the start of a grasp.
    """
    g = np.asarray(gain, dtype=float)
    conv = reaction_conventional(g, y_m, ydot_s, f_s_n, k_tm, cfg)
    if cfg.noticeable_torque == "literal":
        return conv + g * cfg.t_s
    return np.where(g > 0.0, conv + np.sign(np.asarray(f_s_n, dtype=float)) * cfg.t_s, 0.0)


def saturate(t_r: ArrayLike) -> Array:
    """The motor's limit: T_r saturated to [−1, 1]."""
    return np.clip(np.asarray(t_r, dtype=float), -1.0, 1.0)


def soft_gain(t_r_conv_unit: float, cfg: ControlLawConfig) -> int:
    """Variable torque gain for a soft object, paper Eq. 6: max(1, round(T_g / T_r,conv(k_tm = 1))).

    The magnitude of T_r,conv is used so a contracting grasp gets the same gain; a reaction of
    zero (or one so small that the gain would exceed ``cfg.k_tm_max``) gives ``cfg.k_tm_max``: the
    cap keeps a vanishing reaction from turning into an unbounded gain.
    """
    magnitude = abs(float(t_r_conv_unit))
    if magnitude * cfg.k_tm_max <= cfg.t_g:
        return cfg.k_tm_max
    return max(1, min(cfg.k_tm_max, int(np.floor(cfg.t_g / magnitude + 0.5))))


def joystick_command(y_m_m: ArrayLike, cfg: ControlLawConfig) -> Array:
    """Non-dimensional Y_m = y_m / y_0m, clipped to [−1, 1]."""
    return np.clip(np.asarray(y_m_m, dtype=float) / cfg.y_0m_m, -1.0, 1.0)

