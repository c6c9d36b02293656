"""Model-mediated reflection: the grasp as the master's own commands make it now.

A state reaches the master half a round trip old, and it shows the command the slave had applied
then (its echo, ``cmd_seq``); the commands sent since are still to act. The master's local model
of the glove and the object it holds:

- the closing rate per unit stick, g = ḋ / Y_m, learnt online in free motion from the states;
- the predicted finger distance d̂ = d + g·Σ Y_m·dt over the commands the state has not seen
  (at most ``horizon_s`` of them): where the glove will be when the command sent now acts;
- the object's local stiffness k = −∂f_s/∂d, learnt online from the states in contact (T > 0),
  forgotten when the contact ends (T = 0 measured);
- the predicted driving force f̂_s = f_s + k·(d − d̂) while closing further on it (clipped to the
  cylinder's force range), f_s while opening or free.

The master runs the reaction law (Eq. 2–6, Fig. 5) on (d̂, f̂_s) every cycle instead of on the
delayed state, so the operator feels the squeeze as they make it. Each state re-anchors the
prediction on the measurement; the force rendered follows the prediction at most
``max_rate_n_per_s``, so a correction never jumps, and a measurement that disagrees with the model
wins within |f̂_s − f_s| / max_rate (0.3 s for the largest force). Before any contact has been
measured the model adds nothing but motion: a contact is first felt from a measured state.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from common import control_law as law
from common.config import require
from common.law_config import ControlLawConfig


@dataclass(frozen=True, slots=True)
class ModelConfig:
    horizon_s: float = 1.0  # the most command history the prediction integrates
    rate_baseline_s: float = 0.04  # states at least this far apart give a closing-rate sample
    stiffness_step_m: float = 0.002  # closing between two stiffness samples
    learn: float = 0.3  # weight of a new sample in the running estimates
    reopen_m: float = 0.005  # the glove this far open of the contact: the object is let go
    pass_through_m: float = 0.03  # closing this far past the deepest squeeze with no force: no object (the guard lets 0.01)
    moving_mps: float = 0.005  # piston speed that counts as moving
    max_rate_n_per_s: float = 40_000.0  # bound on the rendered force's change

    def __post_init__(self) -> None:
        for name in ("horizon_s", "rate_baseline_s", "stiffness_step_m", "max_rate_n_per_s", "reopen_m",
                     "pass_through_m", "moving_mps"):
            require(getattr(self, name) > 0.0, f"{name} must be > 0")
        require(0.0 < self.learn <= 1.0, "learn must be in (0, 1]")


@dataclass(frozen=True, slots=True)
class Prediction:
    d_m: float  # d̂
    f_s_n: float  # the force rendered: f̂_s, rate-bounded
    f_measured_n: float
    d_measured_m: float
    age_s: float  # of the measurement the prediction stands on
    stiffness_n_per_m: float
    contact: bool  # the model holds an object between the forks


class GraspModel:
    def __init__(self, law_cfg: ControlLawConfig, cfg: ModelConfig | None = None) -> None:
        self.cfg = cfg or ModelConfig()
        self.law = law_cfg
        self.rate_m_per_s = 0.0  # g: ḋ per unit Y_m (negative: the stick's + closes)
        self.stiffness_n_per_m = 0.0
        self._cmds: deque[tuple[int, float, float]] = deque()  # (seq, Y_m, dt) not yet seen applied
        self._pending_s = 0.0  # Σ dt over _cmds
        self._pending_y_s = 0.0  # Σ Y_m·dt over _cmds
        self._applied = (-1, 0.0)  # (seq, Y_m) of the newest command a state showed applied
        self._meas: tuple[float, float, float, float] | None = None  # (t, d, f, ydot)
        self._meas_rx_s = 0.0
        self._contact = False
        self._rate_ref: tuple[float, float, float] | None = None  # (t, d, Y_m applied)
        self._stiff_ref: tuple[float, float] | None = None  # (d, f)
        self._object: tuple[float, float, float] | None = None  # (contact at, deepest squeeze, force there)
        self._f_render: float | None = None

    def on_command(self, seq: int, y_m: float, dt_s: float) -> None:
        self._cmds.append((seq, y_m, dt_s))
        self._pending_s += dt_s
        self._pending_y_s += y_m * dt_s
        while self._pending_s > self.cfg.horizon_s + dt_s:
            self._drop()

    def _drop(self) -> tuple[int, float, float]:
        c = self._cmds.popleft()
        self._pending_s -= c[2]
        self._pending_y_s -= c[1] * c[2]
        return c

    def on_state(self, rx_s: float, stamp_s: float, cmd_seq: int, d_m: float, f_s_n: float,
                 ydot_s_mps: float) -> None:
        """A measured state: re-anchor, and learn the closing rate and the stiffness."""
        while self._cmds and self._cmds[0][0] <= cmd_seq:
            seq, y, _ = self._drop()
            if seq == cmd_seq:
                self._applied = (seq, y)
        if not self._cmds:
            self._pending_s = self._pending_y_s = 0.0  # no rounding drift
        y_applied = self._applied[1] if self._applied[0] == cmd_seq else None
        f_pre = float(law.f_pre_n(ydot_s_mps, self.law.f_pre, self.law, f_s_n))
        self._contact = float(law.overall_gain(f_s_n, f_pre, self.law)) > 0.0
        if self._contact:
            self._squeezed(d_m, f_s_n)
        elif self._object is not None and self._left(d_m, ydot_s_mps):
            self._object, self._stiff_ref, self.stiffness_n_per_m = None, None, 0.0
        if self._object is None and not self._contact and y_applied is not None:
            self._learn_rate(stamp_s, d_m, y_applied)
        self._meas = (stamp_s, d_m, f_s_n, ydot_s_mps)
        self._meas_rx_s = rx_s

    def _squeezed(self, d_m: float, f_s_n: float) -> None:
        """A measured contact: remember the object (where it pushed back, how hard) and its stiffness."""
        self._rate_ref = None
        if self._object is None:
            self._object = (d_m, d_m, f_s_n)  # (contact at, deepest squeeze, force there)
        contact_m, deepest_m, f_deep = self._object
        if d_m <= deepest_m:
            self._object = (contact_m, d_m, f_s_n)
        if self._stiff_ref is None:
            self._stiff_ref = (d_m, f_s_n)
        elif self._stiff_ref[0] - d_m >= self.cfg.stiffness_step_m:
            d0, f0 = self._stiff_ref
            slope = max(0.0, (f_s_n - f0) / (d0 - d_m))
            self.stiffness_n_per_m += self.cfg.learn * (slope - self.stiffness_n_per_m)
            self._stiff_ref = (d_m, f_s_n)

    def _left(self, d_m: float, ydot_s_mps: float) -> bool:
        """The measurement says the object is not there (any more): the glove reopened past the
        contact, or it is closing past the deepest squeeze with no force. A glove held still in
        contact (the slave's guard, or the operator) keeps the object."""
        contact_m, deepest_m, _ = self._object
        if d_m > contact_m + self.cfg.reopen_m:
            return True
        return d_m < deepest_m - self.cfg.pass_through_m and abs(ydot_s_mps) > self.cfg.moving_mps

    def _learn_rate(self, stamp_s: float, d_m: float, y_applied: float) -> None:
        """g from two free-motion states at least ``rate_baseline_s`` apart under one command."""
        ref = self._rate_ref
        if ref is None or abs(ref[2] - y_applied) > 0.05:
            self._rate_ref = (stamp_s, d_m, y_applied)
        elif stamp_s - ref[0] >= self.cfg.rate_baseline_s:
            if abs(ref[2]) > 0.1:
                g = (d_m - ref[1]) / (stamp_s - ref[0]) / ref[2]
                self.rate_m_per_s += self.cfg.learn * (g - self.rate_m_per_s)
            self._rate_ref = (stamp_s, d_m, y_applied)

    def predict(self, now_s: float, dt_s: float) -> Prediction | None:
        """d̂ and the force to render this cycle (None before the first state)."""
        if self._meas is None:
            return None
        _, d, f, _ = self._meas
        d_hat = d + self.rate_m_per_s * self._pending_y_s
        f_hat = f
        if self._object is not None:
            _, deepest_m, f_deep = self._object
            k = self.stiffness_n_per_m
            # Closing further than measured: along the object's curve from the measurement, and
            # never less than the object gave at its deepest squeeze once the glove is past it.
            if d_hat < d:
                f_hat = f + k * (d - d_hat)
            if d_hat <= deepest_m:
                f_hat = max(f_hat, f_deep + k * (deepest_m - d_hat))
            f_hat = float(np.clip(f_hat, self.law.f_c_max_n, self.law.f_e_max_n))
        step = self.cfg.max_rate_n_per_s * dt_s
        prev = self._f_render if self._f_render is not None else f_hat
        self._f_render = float(np.clip(f_hat, prev - step, prev + step))
        return Prediction(d_hat, self._f_render, f, d, now_s - self._meas_rx_s, self.stiffness_n_per_m,
                          self._object is not None)

    @property
    def measured_ydot_mps(self) -> float:
        return self._meas[3] if self._meas is not None else 0.0
