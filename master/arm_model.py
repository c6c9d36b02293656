"""The operator's hand on the stick, for latency experiments: mass, spring, damper, reaction delay.

The hand holds the handle through a compliant grip: it pulls the handle towards where the
operator means it to be, as a spring k_h and damper b_h on the hand–stick mass m, with the
operator's intention arriving ``reaction_s`` late; the device's centring spring k_c pulls to
centre; the stick motor pushes back with the reaction torque. At the handle (lever ``lever_m``)::

    m·ẍ = k_h·(x_int(t − τ) − x) − b_h·ẋ − k_c·x − (T_r·τ_0r / lever)

x is the handle displacement (Y_m = x / y_0m). Figures for a relaxed grip on a small joystick:
k_h = 200 N/m, b_h = 4 N·s/m, m = 0.3 kg (4 Hz, damping ratio 0.26). With a stiff grip the stick
follows the intention and the torque is felt but does not move it; the softer the grip, the more
the torque moves the stick, which is how delay turns force feedback into oscillation.

``PassivityObserver`` integrates the power at the master's torque port (Hannaford and Ryu, 2002):
the energy the device has taken from the hand. Negative means the port has generated energy, a
sign the delayed loop is active and may go unstable.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from common.config import require


@dataclass(frozen=True, slots=True)
class ArmConfig:
    mass_kg: float = 0.3
    grip_n_per_m: float = 200.0
    grip_ns_per_m: float = 4.0
    centring_n_per_m: float = 20.0
    reaction_s: float = 0.15
    lever_m: float = 0.15
    y_0m_m: float = 0.06
    tau_0r_nm: float = 0.57

    def __post_init__(self) -> None:
        require(min(self.mass_kg, self.grip_n_per_m, self.lever_m, self.y_0m_m, self.tau_0r_nm) > 0.0,
                "arm parameters must be > 0")
        require(self.grip_ns_per_m >= 0.0 and self.centring_n_per_m >= 0.0 and self.reaction_s >= 0.0,
                "damping, centring and reaction must be >= 0")


class ArmModel:
    """Semi-implicit Euler at the caller's step; ``step`` returns the stick command Y_m."""

    def __init__(self, cfg: ArmConfig, dt_s: float) -> None:
        self.cfg = cfg
        self.dt_s = dt_s
        self.x_m = 0.0
        self.v_mps = 0.0
        self._intent: deque[float] = deque([0.0] * (int(round(cfg.reaction_s / dt_s)) + 1))

    def step(self, y_intent: float, t_r: float) -> float:
        c = self.cfg
        self._intent.append(y_intent * c.y_0m_m)
        target = self._intent.popleft()
        motor_n = t_r * c.tau_0r_nm / c.lever_m
        force = c.grip_n_per_m * (target - self.x_m) - c.centring_n_per_m * self.x_m - motor_n
        # the damper implicit: stable at any step for these figures
        self.v_mps = (self.v_mps + self.dt_s * force / c.mass_kg) / (1.0 + self.dt_s * c.grip_ns_per_m / c.mass_kg)
        self.x_m = float(np.clip(self.x_m + self.dt_s * self.v_mps, -c.y_0m_m, c.y_0m_m))
        if abs(self.x_m) >= c.y_0m_m:
            self.v_mps = 0.0  # the stick's mechanical stop
        return self.x_m / c.y_0m_m

    def motor_force_n(self, t_r: float) -> float:
        return -t_r * self.cfg.tau_0r_nm / self.cfg.lever_m


class PassivityObserver:
    """E(t) = ∫ −F_motor·v dt: energy absorbed at the torque port (J); ``min_j`` < 0 is activity."""

    def __init__(self) -> None:
        self.energy_j = 0.0
        self.min_j = 0.0

    def add(self, motor_force_n: float, velocity_mps: float, dt_s: float) -> None:
        self.energy_j += -motor_force_n * velocity_mps * dt_s
        self.min_j = min(self.min_j, self.energy_j)


def oscillation_energy(y: np.ndarray, dt_s: float, cutoff_hz: float = 1.5) -> float:
    """Mean power of the stick command above ``cutoff_hz`` (the operator's own motion is slower):
    the stability measure. Computed on the spectrum of the detrended signal."""
    if len(y) < 8:
        return 0.0
    y = np.asarray(y, float) - np.mean(y)
    spectrum = np.fft.rfft(y * np.hanning(len(y)))
    freqs = np.fft.rfftfreq(len(y), dt_s)
    power = np.abs(spectrum) ** 2
    total = power.sum()
    return float(power[freqs > cutoff_hz].sum() / len(y) ** 2 * 2.0) if total > 0 else 0.0
