"""One hydraulic cylinder driven by a proportional valve: the simulated machine's plant step.

Physics (a pure function of the state, stepped in simulated time):

* **Valve.** A critically lapped 4/3 proportional spool with an overlap dead band u_ov, whose
  position follows the driver's command as a first-order lag (a mobile proportional valve's
  bandwidth of a few Hz; ``spool_time_constant_s``). For an
  opening u > 0 the cap side connects to supply p_s and the rod side to tank p_t (u < 0 the other
  way round). Each land is a turbulent orifice, Q = K·|u|·√Δp (Merritt, *Hydraulic Control
  Systems*, 1967, ch. 3), so the flow depends on the spool opening and the pressure drop.
* **Supply.** Either a constant pressure p_s (closed centre, ``pump_flow_m3ps`` = 0), or a mini
  excavator's open-centre circuit: a fixed pump flow Q_p passes through the spool's centre to
  tank, through an opening that closes as the spool opens (1 − |u|), so the pump pressure is
  P = P_0·((Q_p − a·|ẏ|)/Q_p)²/(1 − |u|)² (P_0 the standby pressure at neutral), capped by the
  relief p_s. At a small opening the pressure, and so the force the cylinder can push with, is
  small: the piston slows under load until the opening grows, which is how an operator of such
  a machine sees a load in its speed (the velocity term of paper Eq. 2).
* **Oil.** Taken as incompressible: the piston velocity equals the flow over the area on each
  side. Eliminating the flows gives the pressures p_c = p_s − a_c²·ẏ|ẏ|/(K·u)²,
  p_r = p_t + a_r²·ẏ|ẏ|/(K·u)² (u > 0), and the valve's driving force
  f_s = a_c·p_c − a_r·p_r = F_u − R·ẏ|ẏ|, with F_u the stall force and R = (a_c³ + a_r³)/(K·u)².
  A closed valve locks the piston (hydraulic lock); the chambers then carry the load.
  Chamber pressures are clipped to [0, p_max] for the sensors (cavitation, relief).
* **Piston.** m·ÿ + b·ẏ + f = f_s (paper Sec. 2), where b·ẏ plus the quadratic and Coulomb terms
  form the free-motion friction curve (``FrictionCurve``) and f is the external load: gravity,
  the object's reaction, the end stops.
* **Integration.** Linearly implicit Euler: friction, the valve's R·ẏ|ẏ| and the load's
  stiffness and damping are taken at the end of the step, so the step is stable for stiff
  contacts (a concrete block, an end stop) at any step size; the velocity comes from a
  quadratic in |ẏ| solved in closed form. Coulomb stiction holds the piston when the net push
  over the step is below the static friction.

The step is written on floats and a tuple of the cylinder's figures (``CylinderParams.kernel``) in
``slave.sim.cylinder_kernel``, so that numba compiles it (``common.jit``): the same arithmetic, many
times faster than the interpreter, which a sweep of thousands of simulated seconds and the
simulated machine's node on a small board both feel. It is imported at the first step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from common.config import bounded, check_bounds, require
from slave.geometry import CylinderGeometry


@dataclass(frozen=True, slots=True)
class FrictionCurve:
    """Free-motion friction magnitude c2·w² + c1·w + c0 (N) at piston speed w = |ẏ| in m/s.

    Defaults are the paper's fork-glove curve (Eq. 4) with its offsets brought 0.3 kN towards
    zero: f_pre is "the largest driving force seen in free motion plus a margin", so the machine
    the paper measured sat about that far below it.
    """

    expand_n: tuple[float, float, float] = bounded((-150e3, 46e3, 380.0), -1e6, 1e6)
    contract_n: tuple[float, float, float] = bounded((-1.1e3, 38.7e3, 580.0), -1e6, 1e6)

    def __post_init__(self) -> None:
        check_bounds(self)  # finite, and within bounds
        for coeffs in (self.expand_n, self.contract_n):
            require(len(coeffs) == 3, "friction curves need three coefficients (c2, c1, c0)")
            require(coeffs[1] >= 0.0 and coeffs[2] >= 0.0, "friction c1 and c0 must be >= 0")

    def magnitude_n(self, v_mps: float) -> float:
        c2, c1, c0 = self.expand_n if v_mps >= 0.0 else self.contract_n
        w = abs(v_mps)
        return (c2 * w + c1) * w + c0


@dataclass(frozen=True, slots=True)
class CylinderParams:
    """One axis of the machine: cylinder, valve, moving mass, friction and loads."""

    geometry: CylinderGeometry
    mass_kg: float = bounded(40.0, 1.0, 5000.0)  # moving mass reflected to the piston
    supply_pa: float = bounded(9.31e6, 1e6, 35e6)  # relief setting; with the glove's areas 11.7 / −6.8 kN stall
    tank_pa: float = bounded(0.0, 0.0, 1e6)  # gauge
    valve_k: float = bounded(6.57e-8, 1e-9, 1e-5)  # m³/s per √Pa at full opening (3.9 L/min at 1 MPa per land)
    spool_overlap: float = bounded(0.02, 0.0, 0.3)  # dead band of the spool, fraction of full opening
    spool_time_constant_s: float = bounded(0.02, 0.0, 0.5)  # the spool follows its command as a first-order lag
    friction: FrictionCurve = field(default_factory=FrictionCurve)
    gravity_n: float = bounded(0.0, -1e5, 1e5)  # load force resisting extension at mid stroke (boom, arm)
    gravity_slope_n_per_m: float = bounded(0.0, -1e6, 1e6)  # its change per metre of stroke
    hold_back_pa: float = bounded(0.3e6, 0.0, 5e6)  # pressure left in the unloaded chamber when the valve locks
    # Open centre: a fixed pump flow passes through the spool's centre to tank, so the pump
    # pressure, and with it the force the cylinder can push with, grows with the opening.
    # 0 gives the closed-centre valve on a constant pressure supply_pa.
    pump_flow_m3ps: float = bounded(0.0, 0.0, 0.01)
    standby_pa: float = bounded(0.5e6, 1e4, 5e6)  # pump pressure at neutral, all flow through the centre
    end_stop_n_per_m: float = bounded(5e7, 1e5, 1e10)
    end_stop_ns_per_m: float = bounded(2e5, 0.0, 1e8)
    # the figures the compiled step reads, in ``cylinder_kernel``'s order (derived, not configured)
    kernel: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_bounds(self)
        require(self.supply_pa > self.tank_pa, "need supply_pa > tank_pa")
        g = self.geometry
        # The valve's R must dominate a negative quadratic friction term at full opening,
        # or the velocity quadratic would have no positive root.
        r_full = (g.a_c_m2**3 + g.a_r_m2**3) / self.valve_k**2
        require(r_full + min(self.friction.expand_n[0], self.friction.contract_n[0]) > 0.0,
                "valve too large for the friction curve's negative quadratic term")
        object.__setattr__(self, "kernel", tuple(float(x) for x in (
            g.a_c_m2, g.a_r_m2, g.stroke_m, self.mass_kg, self.supply_pa, self.tank_pa, self.valve_k,
            self.spool_overlap, self.hold_back_pa, self.pump_flow_m3ps, self.standby_pa, self.gravity_n,
            self.gravity_slope_n_per_m, *self.friction.expand_n, *self.friction.contract_n)))

    def stall_force_n(self, spool: float) -> float:
        """F_u: the driving force at zero flow for an opening of this sign."""
        g = self.geometry
        if spool > 0.0:
            return g.a_c_m2 * self.supply_pa - g.a_r_m2 * self.tank_pa
        return g.a_c_m2 * self.tank_pa - g.a_r_m2 * self.supply_pa


class CylinderState(NamedTuple):
    """Stroke, velocity and chamber pressures (a tuple: one is made every simulation step)."""

    y_m: float = 0.0
    v_mps: float = 0.0
    p_c_pa: float = 0.0
    p_r_pa: float = 0.0

    def driving_force_n(self, geometry: CylinderGeometry) -> float:
        return geometry.driving_force_n(self.p_c_pa, self.p_r_pa)


def step(p: CylinderParams, s: CylinderState, spool: float, load_n: float,
         load_n_per_m: float, load_ns_per_m: float, dt_s: float) -> CylinderState:
    """Advance one step of dt_s.

    ``load_n`` is the elastic part of the external force f resisting extension at the current
    stroke (gravity, object, end stops); ``load_n_per_m`` is its stiffness and ``load_ns_per_m``
    the load's damping, both taken at the end of the step by the implicit update.
    """
    return CylinderState(*_kernel().step(p.kernel, s.y_m, s.v_mps, s.p_c_pa, s.p_r_pa, spool, load_n,
                                         load_n_per_m, load_ns_per_m, dt_s))


def end_stop_load(p: CylinderParams, y_m: float) -> tuple[float, float, float]:
    """(spring force, stiffness, damping) of the end stops at stroke y, past 0 or the stroke."""
    if y_m > p.geometry.stroke_m:
        return p.end_stop_n_per_m * (y_m - p.geometry.stroke_m), p.end_stop_n_per_m, p.end_stop_ns_per_m
    if y_m < 0.0:
        return p.end_stop_n_per_m * y_m, p.end_stop_n_per_m, p.end_stop_ns_per_m
    return 0.0, 0.0, 0.0


def gravity_load(p: CylinderParams, y_m: float) -> float:
    """The weight the cylinder carries, as a force resisting extension (boom, arm)."""
    return _kernel().gravity(p.kernel, y_m)


def free_steps(p: CylinderParams, s: CylinderState, spool: float, command: float, alpha: float, n: int,
               dt_s: float, extra_load_n: float, y_limit_m: float) -> tuple[CylinderState, float] | None:
    """``n`` steps of ``step`` for an axis in free motion, with the spool's lag towards
    ``command``, in one loop: without the machine's per-step look for contacts, which was most
    of the simulator's time. The load is ``gravity_load`` plus ``extra_load_n`` (the linkage's,
    constant over the steps), with no stiffness or damping. None as soon as the piston leaves
    [0, ``y_limit_m``], where an end stop or a contact would load it: the caller then steps it
    one step at a time."""
    free, y, v, p_c, p_r, spool = _kernel().free_steps(p.kernel, s.y_m, s.v_mps, s.p_c_pa, s.p_r_pa, spool,
                                                       command, alpha, n, dt_s, extra_load_n, y_limit_m)
    return (CylinderState(y, v, p_c, p_r), spool) if free else None


_KERNEL = None


def _kernel():
    """``slave.sim.cylinder_kernel``, imported (and numba with it) and compiled when a cylinder
    first steps: a simulated machine's first settling step, before its loop starts."""
    global _KERNEL
    if _KERNEL is None:
        from slave.sim import cylinder_kernel

        cylinder_kernel.warm()
        _KERNEL = cylinder_kernel
    return _KERNEL
