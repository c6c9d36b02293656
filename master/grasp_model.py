"""Model-mediated reflection: the grasp as the master's own commands make it now.

A state reaches the master half a round trip old, and it shows the command the slave had applied
then (its echo, ``cmd_seq``); the commands sent since are still to act. The master's local model
of the glove and of the object between the forks, learnt online from the states:

- the closing rate per unit stick, g = ḋ / Y_m, from free motion;
- in contact, the predicted finger distance d̂ = d + g·Σ Y_m·dt over the commands the state has
  not seen (at most ``horizon_s`` of them): where the glove will be when the command sent now
  acts. A command the slave held past its turn (the stream stalled on the way up) moved the
  glove in place of those that came late, and the slave's playout skips them when they come:
  they leave the sum (``_HeldFor``). When a contact is first measured, the commands sent before
  it are dropped from the sum: the master asks for the slave's grasp guard, which holds them at
  the contact (under the law's default reading of Eq. 5 the guard holds only past Fig. 5's
  decision, so they stay). In free motion d̂ = d: there is nothing to feel ahead, and Fig. 5's d*
  must be where the contact began;
- the object, once ``confirm_states`` states in a row show a contact that began on a closing
  glove and the slave's guard, which sees every cycle, confirms it (a single state past f_pre in
  free motion is noise, as is a dip of the velocity estimate the master happens to see three
  states of; a reaction that begins as the piston starts to close, from rest or from opening, is
  its own acceleration, as is one that begins as the applied command steps up, a stall's burst
  skipping the stick's ramp: all are rendered as measured and never remembered): where it began, the
  deepest squeeze measured and the force excess there, e = f_s − f_pre(ẏ_s) (Eq. 4: what the
  object adds to free motion), and its local stiffness k = −∂e/∂d, learnt from the states in
  contact. It is kept while the glove is held on the object (by the guard, or the operator:
  held still, a soft object's static force falls below f_pre, which must not end the grasp) and
  forgotten when the measurement says it is gone: the glove reopened past the contact, or
  closing on well past the deepest squeeze with no force.

The predicted excess: ê = e + k·(d − d̂) closing further than measured, and at least the deepest
squeeze's excess (plus k beyond it) once d̂ is past it; without an object ê = e, the measurement.
The master runs the reaction law (Eq. 2–6, Fig. 5) every cycle on d̂ and f̂_s = f_s + (ê − e), so
the operator feels the squeeze as they make it. Each state re-anchors the prediction; what the
model adds to the measurement, ê − e, is rendered at most ``max_rate_n_per_s`` from one cycle to
the next, so a correction never jumps, and a measurement that disagrees wins within
(ê − e) / max_rate (under 0.5 s over the whole force range). Without an object it adds nothing:
free motion is rendered exactly as measured, and a contact is first felt from a measured state.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from common import control_law as law
from common.config import require
from common.glove import D_CLOSED_M, D_OPEN_M
from common.law_config import ControlLawConfig
from common.sliding_min import SlidingMin


@dataclass(frozen=True, slots=True)
class ModelConfig:
    # The most command history the prediction integrates. Over a 300 ms link with bursty loss a
    # command is pending 0.7-0.9 s, more in a stall; 1 s let the oldest fall out, and the station's
    # glove stood still while the real one closed on (docs/latency.md).
    horizon_s: float = 2.0
    rate_baseline_s: float = 0.04  # states at least this far apart give a closing-rate sample
    stiffness_step_m: float = 0.002  # closing between two stiffness samples
    learn: float = 0.3  # weight of a new sample in the running estimates
    reopen_m: float = 0.005  # the glove this far open of the contact: the object is let go
    pass_through_m: float = 0.03  # closing this far past the deepest squeeze, moving, no force: no object
    moving_mps: float = 0.005  # piston speed that counts as moving
    confirm_states: int = 3  # consecutive states in contact before the model holds an object (a blip is noise)
    # The applied command rising more than jolt_y within jolt_s before a contact began: the
    # reaction is the piston's jolt (the scripted hand's ramp, 2 per s, rises 0.1 in 0.05 s; a
    # ramp a stall's burst skipped stepped 0.29 in one state, live).
    jolt_y: float = 0.2
    jolt_s: float = 0.05
    hold_window_s: float = 2.0  # the least lag of the states over this long is a command's turn (_HeldFor)
    max_rate_n_per_s: float = 40_000.0  # bound on the rendered force excess's change

    def __post_init__(self) -> None:
        for name in ("horizon_s", "rate_baseline_s", "stiffness_step_m", "max_rate_n_per_s", "reopen_m",
                     "pass_through_m", "moving_mps", "jolt_y", "jolt_s", "hold_window_s"):
            require(getattr(self, name) > 0.0, f"{name} must be > 0")
        require(0.0 < self.learn <= 1.0, "learn must be in (0, 1]")
        require(self.confirm_states >= 1, "confirm_states must be >= 1")


@dataclass(frozen=True, slots=True)
class Prediction:
    d_m: float  # d̂
    f_s_n: float  # the force rendered: the measured one and what the model adds to it
    added_n: float  # what the model adds, rate-bounded
    f_measured_n: float
    d_measured_m: float
    age_s: float  # of the measurement the prediction stands on
    stiffness_n_per_m: float
    contact: bool  # the model holds an object between the forks


class _HeldFor:
    """How long past its turn the slave has held the command a state echoes: the state's stamp
    less the command's send stamp, over the least of that in the last ``window_s`` (the uplink's
    transit and the playout's depth, and the two clocks' offset, which cancels)."""

    def __init__(self, window_s: float) -> None:
        self._lags: SlidingMin[float] = SlidingMin(window_s)  # keyed by the states' stamps

    def update(self, stamp_s: float, lag_s: float) -> float:
        newest = self._lags.newest_key
        if newest is not None and stamp_s < newest:
            self._lags.clear()  # the slave's clock went back (its host restarted)
        return lag_s - self._lags.push(stamp_s, lag_s)


@dataclass(slots=True)
class _Object:
    contact_m: float  # d where the contact was first measured
    deepest_m: float  # the smallest d measured in contact
    excess_n: float  # e there


class GraspModel:
    def __init__(self, law_cfg: ControlLawConfig, cfg: ModelConfig | None = None) -> None:
        self.cfg = cfg or ModelConfig()
        self.law = law_cfg
        self.rate_m_per_s = 0.0  # g: ḋ per unit Y_m (negative: the stick's + closes)
        self.stiffness_n_per_m = 0.0
        self.object: _Object | None = None
        self._cmds: deque[tuple[int, float, float]] = deque()  # (seq, Y_m, dt) not yet seen applied
        self._pending_s = 0.0  # Σ dt over _cmds
        self._pending_y_s = 0.0  # Σ Y_m·dt over _cmds
        self._skipped_n, self._skipped_y_s = 0, 0.0  # the oldest of _cmds, stood for by a held command
        self._held = _HeldFor(self.cfg.hold_window_s)
        self._applied = (-1, 0.0)  # (seq, Y_m) of the newest command a state showed applied
        self._meas: tuple[float, float, float, float, float] | None = None  # (t, d, f, ẏ, f_pre)
        self._meas_rx_s = 0.0
        self._rate_ref: tuple[float, float, float] | None = None  # (t, d, Y_m applied)
        self._stiff_ref: tuple[float, float] | None = None  # (d, e)
        self._added = 0.0  # the force the model adds to the measurement, rendered (rate-bounded)
        self._in_contact = 0  # consecutive states in contact
        self._approached = False  # the latest contact began with the glove closing, and no jolt
        self._recent_y: deque[tuple[float, float]] = deque()  # (stamp, Y_m applied) over the last jolt_s
        self._onset: tuple[float, float] | None = None  # (d, e) of the first state of the latest contact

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
        if self._skipped_n:  # it was one of those the held command stood for
            self._skipped_n -= 1
            self._skipped_y_s -= c[1] * c[2]
        return c

    def _clear_pending(self) -> None:
        self._cmds.clear()
        self._pending_s = self._pending_y_s = 0.0
        self._skipped_n, self._skipped_y_s = 0, 0.0

    def _skip_held(self, held_s: float) -> None:
        """The oldest pending commands within ``held_s`` of the echoed one: the slave held that one
        in their place, and the measured d already holds their time."""
        self._skipped_n, self._skipped_y_s, t = 0, 0.0, 0.0
        for _, y, dt in self._cmds:
            t += dt
            if t > held_s:
                break
            self._skipped_n += 1
            self._skipped_y_s += y * dt

    @property
    def _ahead_y_s(self) -> float:
        """Σ Y_m·dt over the commands still to act."""
        return self._pending_y_s - self._skipped_y_s

    def on_state(self, rx_s: float, stamp_s: float, cmd_seq: int, d_m: float, f_s_n: float,
                 ydot_s_mps: float, guard_holding: bool = False, slave_contact: bool = True,
                 cmd_stamp_s: float = 0.0) -> None:
        """A measured state: re-anchor, and learn the closing rate, the object and its stiffness.
        ``slave_contact``: the state shows a contact the slave's guard confirmed (``State.contact_d_m``);
        ``cmd_stamp_s``: the echoed command's send stamp on this clock (0: unknown)."""
        self._skipped_n, self._skipped_y_s = 0, 0.0
        while self._cmds and self._cmds[0][0] <= cmd_seq:
            seq, y, _ = self._drop()
            if seq == cmd_seq:
                self._applied = (seq, y)
        if not self._cmds:
            self._clear_pending()  # no rounding drift
        elif cmd_seq >= 0 and cmd_stamp_s > 0.0:
            self._skip_held(self._held.update(stamp_s, stamp_s - cmd_stamp_s))
        y_applied = self._applied[1] if self._applied[0] == cmd_seq else None
        if y_applied is not None:
            self._recent_y.append((stamp_s, y_applied))
        while self._recent_y and self._recent_y[0][0] < stamp_s - self.cfg.jolt_s:
            self._recent_y.popleft()
        f_pre = float(law.f_pre_n.scalar(ydot_s_mps, self.law.f_pre, self.law, f_s_n))
        excess = f_s_n - f_pre
        contact = float(law.overall_gain.scalar(f_s_n, f_pre, self.law)) > 0.0 and f_s_n > 0.0
        self._in_contact = self._in_contact + 1 if contact else 0
        if contact:
            if self._in_contact == 1:  # closing (ẏ_s > 0, Eq. 4's expanding branch) in the state before
                closing = self._meas is not None and self._meas[3] > self.cfg.moving_mps
                self._approached = closing and not self._jolted()
            self._onset = self._onset or (d_m, excess)
            confirmed = self._in_contact >= self.cfg.confirm_states and self._approached and slave_contact
            if self.object is not None or confirmed:
                self._squeezed(d_m, excess)  # (before that, rendered as measured)
        elif guard_holding and self.object is None:
            self._squeezed(*(self._onset or (d_m, 1.0)))  # the slave's guard stopped the glove on it: an object
        elif self.object is not None and self._left(d_m, ydot_s_mps):
            self.object, self._stiff_ref, self.stiffness_n_per_m = None, None, 0.0
        elif self.object is None and y_applied is not None:
            self._onset = None
            self._learn_rate(stamp_s, d_m, y_applied)
        self._meas = (stamp_s, d_m, f_s_n, ydot_s_mps, f_pre)
        self._meas_rx_s = rx_s

    def _squeezed(self, d_m: float, excess_n: float) -> None:
        """A measured contact, pushing: remember the object and learn its stiffness."""
        self._rate_ref = None
        if self.object is None:
            self.object = _Object(d_m, d_m, excess_n)
            if self.law.noticeable_torque != "classified":
                self._clear_pending()  # sent before the master saw the contact: the guard holds them
            # (under reading classified the guard lets the glove close on to Fig. 5's decision)
        elif d_m <= self.object.deepest_m:
            self.object.deepest_m, self.object.excess_n = d_m, excess_n
        if self._stiff_ref is None:
            self._stiff_ref = (d_m, excess_n)
        elif self._stiff_ref[0] - d_m >= self.cfg.stiffness_step_m:
            d0, e0 = self._stiff_ref
            slope = max(0.0, (excess_n - e0) / (d0 - d_m))
            self.stiffness_n_per_m += self.cfg.learn * (slope - self.stiffness_n_per_m)
            self._stiff_ref = (d_m, excess_n)

    def _jolted(self) -> bool:
        """The applied command stepped up in the last ``jolt_s``: the valve's step jolts the piston."""
        return bool(self._recent_y) and self._recent_y[-1][1] - min(y for _, y in self._recent_y) > self.cfg.jolt_y

    def _left(self, d_m: float, ydot_s_mps: float) -> bool:
        """The measurement says the object is not there (any more)."""
        if d_m > self.object.contact_m + self.cfg.reopen_m:
            return True
        return d_m < self.object.deepest_m - self.cfg.pass_through_m and abs(ydot_s_mps) > self.cfg.moving_mps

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
        _, d, f, _, f_pre = self._meas
        e = e_hat = f - f_pre
        obj, k = self.object, self.stiffness_n_per_m
        d_hat = d  # free motion: nothing to feel ahead, and Fig. 5's d* must be where contact began
        if obj is not None:
            d_hat = d + self.rate_m_per_s * self._ahead_y_s
            if d_hat < d:
                e_hat = e + k * (d - d_hat)
            if d_hat <= obj.deepest_m:
                e_hat = max(e_hat, obj.excess_n + k * (obj.deepest_m - d_hat))
        # Only what the model adds to the measurement is rate-bounded: the measurement itself passes
        # as improved control would render it, so free motion stays exactly as measured.
        step = self.cfg.max_rate_n_per_s * dt_s
        self._added = float(np.clip(e_hat - e, self._added - step, self._added + step))
        f_render = f + self._added
        if self._added:  # the model's force stays within what the cylinder can drive
            f_render = float(np.clip(f_render, self.law.f_c_max_n, self.law.f_e_max_n))
        return Prediction(d_hat, f_render, self._added, f, d, now_s - self._meas_rx_s, k, obj is not None)

    def view_d_m(self) -> float | None:
        """The glove now, as the station draws it: the measured d moved on by the commands the
        state has not seen (g·ΣY_m·dt), in free motion too, so the operator slows on the approach
        when the glove is there, not half a round trip later. (Fig. 5's d̂ stays the measurement in
        free motion; None before the first state.)"""
        if self._meas is None:
            return None
        return min(max(self._meas[1] + self.rate_m_per_s * self._ahead_y_s, D_CLOSED_M), D_OPEN_M)

    @property
    def applied_y_m(self) -> float | None:
        """The command the newest state showed applied (None: not one sent from here)."""
        return self._applied[1] if self._applied[0] >= 0 else None

    @property
    def measured_ydot_mps(self) -> float:
        return self._meas[3] if self._meas is not None else 0.0
