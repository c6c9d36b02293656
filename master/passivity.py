"""Time-domain passivity at the master's torque port: observer and controller (TDPA).

Hannaford and Ryu (2002). The observer sums the energy the port has taken from the hand,
E = Σ −F_m·v·dt (F_m the stick motor's force at the handle, v the handle's velocity), the same
measure as ``master.arm_model.PassivityObserver``. A passive port never lets E fall below zero;
a delayed loop can (the torque pushes the hand back harder than it resisted it). When this
cycle would take E below zero, the controller adds a variable damper α = −E / (v²·dt) opposing
the velocity, just enough to bring E back to zero, within the motor's torque range. It changes
nothing while the port is passive; ``dissipated_j`` is the energy it has taken out.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.config import require


@dataclass(frozen=True, slots=True)
class PassivityConfig:
    tau_0r_nm: float = 0.57  # T_r = 1 at the motor
    lever_m: float = 0.15  # motor torque → force at the handle
    min_speed_mps: float = 1e-4  # below, no damping can act (α would be unbounded)
    reserve_j: float = 0.02  # the port may run this far below zero before the damper acts
    refill_w: float = 0.01  # and a deficit refills at this rate: what the hand's own damping takes

    def __post_init__(self) -> None:
        for name in ("tau_0r_nm", "lever_m", "min_speed_mps"):
            require(getattr(self, name) > 0.0, f"{name} must be > 0")
        require(self.reserve_j >= 0.0 and self.refill_w >= 0.0, "reserve_j and refill_w must be >= 0")


class PassivityController:
    def __init__(self, cfg: PassivityConfig | None = None) -> None:
        self.cfg = cfg or PassivityConfig()
        self.energy_j = 0.0
        self.dissipated_j = 0.0
        self.active_cycles = 0

    def _force_n(self, t_r: float) -> float:
        return -t_r * self.cfg.tau_0r_nm / self.cfg.lever_m

    def step(self, t_r: float, v_mps: float, dt_s: float) -> float:
        """The torque to apply this cycle (units of τ_0r), given the law's ``t_r`` and the handle's velocity."""
        e = self.energy_j - self._force_n(t_r) * v_mps * dt_s
        if e < 0.0:
            e = min(0.0, e + self.cfg.refill_w * dt_s)
        out = t_r
        floor = -self.cfg.reserve_j
        if e < floor and abs(v_mps) > self.cfg.min_speed_mps:
            alpha = (floor - e) / (v_mps * v_mps * dt_s)  # N·s/m
            # The damper's force −α·v at the handle, as torque: F_m = −T·τ_0r/lever.
            out = max(-1.0, min(1.0, t_r + alpha * v_mps * self.cfg.lever_m / self.cfg.tau_0r_nm))
            e_out = e - (self._force_n(out) - self._force_n(t_r)) * v_mps * dt_s
            self.dissipated_j += e_out - e
            self.active_cycles += 1
            e = e_out
        self.energy_j = e
        return out
