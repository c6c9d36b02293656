"""The cylinder's step compiled (``common.jit``): ``slave.sim.hydraulics`` on floats and the
cylinder's figures as a tuple (``CylinderParams.kernel``), nothing else; the physics is described
there. A module of its own, imported at the first step: the nodes that only read a plant (the
slave, the master, the router through the command line) never load numba."""

from __future__ import annotations

import math

from common.jit import jit


@jit
def opening(overlap: float, spool: float) -> float:
    """Spool command in [−1, 1] → orifice opening after the overlap dead band."""
    u = max(-1.0, min(1.0, spool))
    open_ = (abs(u) - overlap) / (1.0 - overlap)
    return math.copysign(open_, u) if open_ > 0.0 else 0.0


@jit
def gravity(k, y_m: float) -> float:
    """``hydraulics.gravity_load``."""
    return k[11] + k[12] * (y_m - 0.5 * k[2])


@jit
def step(k, y_m, v_mps, p_c_pa, p_r_pa, spool, load_n, load_n_per_m, load_ns_per_m, dt_s):
    """``hydraulics.step`` on floats → (y, v, p_c, p_r)."""
    a_c, a_r, supply_pa, tank_pa, valve_k, hold_back_pa, q = k[0], k[1], k[4], k[5], k[6], k[8], k[9]
    u = opening(k[7], spool)
    p_max = 1.5 * supply_pa
    if u == 0.0:
        # Hydraulic lock: the piston stands, the loaded chamber carries the load.
        if load_n >= 0.0:
            p_r = hold_back_pa
            p_c = (load_n + a_r * p_r) / a_c
        else:
            p_c = hold_back_pa
            p_r = (a_c * p_c - load_n) / a_r
        return y_m, 0.0, min(max(p_c, 0.0), p_max), min(max(p_r, 0.0), p_max)

    ku2 = (valve_k * u) ** 2
    r = (a_c**3 + a_r**3) / ku2
    if u > 0.0:  # the sides the pump's flow enters and leaves
        a_in, a_out, sign = a_c, a_r, 1.0
    else:
        a_in, a_out, sign = a_r, a_c, -1.0
    tank_n = a_out * tank_pa
    # The pump side at the relief pressure: the closed-centre valve, or an open centre shut enough.
    v = solve(k, v_mps, sign * (a_in * supply_pa - tank_n), r, 0.0, load_n, load_n_per_m, load_ns_per_m, dt_s)
    pump_pa = supply_pa
    if q > 0.0:
        # Open centre: the pump pressure is what the centre's remaining opening builds from the
        # flow the cylinder does not take, P = c·(Q_p − a·|ẏ|)² with c = P_0/(Q_p·(1 − |u|))²,
        # quadratic in ẏ, so the step stays a closed-form quadratic. The true pressure is the
        # smaller of the two, and so is the velocity.
        c = k[10] / (q * (1.0 - min(abs(u), 0.999))) ** 2
        v_oc = solve(k, v_mps, sign * (a_in * c * q * q - tank_n), r - c * a_in**3, 2.0 * c * q * a_in**2,
                      load_n, load_n_per_m, load_ns_per_m, dt_s)
        if not math.isnan(v_oc) and (math.isnan(v) or sign * v_oc < sign * v):
            v = max(-q / a_in, min(q / a_in, v_oc))
            pump_pa = min(supply_pa, c * (q - a_in * max(sign * v, 0.0)) ** 2)
    if math.isnan(v):
        v = 0.0
    y = y_m + v * dt_s
    flow_term = v * abs(v) / ku2
    if u > 0.0:
        p_c = pump_pa - a_c * a_c * flow_term
        p_r = tank_pa + a_r * a_r * flow_term
    else:
        p_c = tank_pa - a_c * a_c * flow_term
        p_r = pump_pa + a_r * a_r * flow_term
    return y, v, min(max(p_c, 0.0), p_max), min(max(p_r, 0.0), p_max)


@jit
def solve(k, v_mps, f_u, r, r1, load_n, load_n_per_m, load_ns_per_m, dt_s):
    """Velocity at the end of the step for a driving force f_u − r1·|ẏ| − r·ẏ|ẏ| (nan: no root)."""
    mass_kg = k[3]
    push = mass_kg * v_mps + dt_s * (f_u - load_n)
    if push >= 0.0:
        direction, c2, c1, c0 = 1.0, k[13], k[14], k[15]
    else:
        direction, c2, c1, c0 = -1.0, k[16], k[17], k[18]
    if abs(push) <= dt_s * c0:
        return 0.0  # stiction
    a2 = dt_s * (r + c2)
    a1 = mass_kg + dt_s * (c1 + r1 + load_ns_per_m) + dt_s * dt_s * max(load_n_per_m, 0.0)
    a0 = -(abs(push) - dt_s * c0)
    disc = a1 * a1 - 4.0 * a2 * a0
    if disc < 0.0:
        return math.nan
    return direction * (-2.0 * a0) / (a1 + math.sqrt(disc))  # the positive root, stable for any sign of a2


@jit
def free_steps(k, y_m, v_mps, p_c_pa, p_r_pa, spool, command, alpha, n, dt_s, extra_load_n, y_limit_m):
    """``hydraulics.free_steps`` on floats → (still free, y, v, p_c, p_r, spool)."""
    for _ in range(n):
        if not 0.0 <= y_m <= y_limit_m:
            return False, y_m, v_mps, p_c_pa, p_r_pa, spool
        spool += alpha * (command - spool)
        y_m, v_mps, p_c_pa, p_r_pa = step(k, y_m, v_mps, p_c_pa, p_r_pa, spool, gravity(k, y_m) + extra_load_n,
                                           0.0, 0.0, dt_s)
    return True, y_m, v_mps, p_c_pa, p_r_pa, spool


def warm() -> None:
    """Compile (or load from numba's cache) every function for the argument types the simulator
    passes, before any loop runs: compiled at its first free motion instead, a real-time simulated
    machine held its sensors silent for a second, and the slave stopped on it."""
    k = (1e-3, 5e-4, 0.3, 40.0, 9e6, 0.0, 6e-8, 0.02, 3e5, 0.0, 5e5, 0.0, 0.0, 0.0, 4e4, 380.0, 0.0, 4e4, 580.0)
    free_steps(k, 0.1, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1, 0.001, 0.0, 1.0)
    step(k, 0.1, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.001)
    gravity(k, 0.1)
