"""Per-cylinder velocity servo and stroke-velocity estimator: the slave's inner loop.

Position-velocity control: the joystick's Y_m is a piston velocity reference
ẏ_s,ref = Y_m·ẏ_0s. The servo turns it into a spool command by feed-forward (the valve's nominal
free speed per direction) plus PI feedback on the estimated velocity, with the spool's overlap
compensated and the integrator clamped and held while the valve is saturated (no wind-up
against an end stop, a hard object or a speed the machine cannot reach).
A reference inside the neutral band gives exactly 0, a neutral valve: a centred joystick must
lock the cylinder, never leave it creeping on an integrator's remainder.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from common.config import bounded, finite, require


@dataclass(frozen=True, slots=True)
class ServoConfig:
    ydot_0s_mps: float = 0.1  # standard piston velocity: Y_m = 1 asks for this
    free_speed_expand_mps: float = 0.12  # piston speed at full opening, for the feed-forward
    free_speed_contract_mps: float = 0.077
    kp_per_mps: float = 4.0  # spool per m/s of velocity error
    ki_per_m: float = 40.0  # spool per m of integrated error
    # largest spool share the integrator may hold: the servo's authority against a load (a slower
    # piston under a pushing object is what Eq. 2's K_p·(Y_m − Ẏ_s) feels); identified with the
    # paper's machine from both runs (slave/sim/paper.toml): a quarter of the spool
    integral_limit: float = bounded(0.24661291311460593, 0.0, 1.0)
    neutral_band: float = 0.02  # |Y_m| below this is a stop
    spool_overlap: float = 0.02  # the valve's dead band, jumped over when moving

    def __post_init__(self) -> None:
        for name in ("ydot_0s_mps", "free_speed_expand_mps", "free_speed_contract_mps", "kp_per_mps",
                     "ki_per_m", "integral_limit", "neutral_band", "spool_overlap"):
            finite(getattr(self, name), name)
            require(getattr(self, name) >= 0.0, f"{name} must be >= 0")
        require(self.ydot_0s_mps > 0.0 and self.free_speed_expand_mps > 0.0 and self.free_speed_contract_mps > 0.0,
                "speeds must be > 0")
        require(self.spool_overlap < 0.5, "spool_overlap must be < 0.5")


class VelocityServo:
    """PI velocity loop of one cylinder; ``update`` once per control period."""

    def __init__(self, cfg: ServoConfig) -> None:
        self.cfg = cfg
        self._integral = 0.0

    def reset(self) -> None:
        self._integral = 0.0

    def update(self, y_m: float, ydot_s_mps: float, dt_s: float) -> float:
        """Spool command in [−1, 1] for joystick command Y_m and estimated piston velocity."""
        spool, self._integral = self._step(y_m, ydot_s_mps, dt_s)
        return spool

    def peek(self, y_m: float, ydot_s_mps: float, dt_s: float) -> float:
        """The spool ``update`` would return, leaving the servo as it is."""
        return self._step(y_m, ydot_s_mps, dt_s)[0]

    def _step(self, y_m: float, ydot_s_mps: float, dt_s: float) -> tuple[float, float]:
        cfg = self.cfg
        if not math.isfinite(y_m) or not math.isfinite(ydot_s_mps) or abs(y_m) < cfg.neutral_band:
            return 0.0, 0.0
        ref = max(-1.0, min(1.0, y_m)) * cfg.ydot_0s_mps
        error = ref - ydot_s_mps
        free = cfg.free_speed_expand_mps if ref > 0.0 else cfg.free_speed_contract_mps
        u_p = ref / free + cfg.kp_per_mps * error
        integral = self._integral
        # Conditional integration: while the valve is already fully open in the error's direction
        # (a reference the machine cannot reach) the integrator holds, so it has nothing to
        # unwind when the operator slows down, and the piston does not run on past the command.
        if not (abs(u_p + integral) >= 1.0 and error * (u_p + integral) > 0.0):
            limit = cfg.integral_limit
            integral = max(-limit, min(limit, integral + cfg.ki_per_m * error * dt_s))
        u = u_p + integral
        if u * ref <= 0.0:
            return 0.0, integral  # never drive against the commanded direction: stop instead
        return math.copysign(cfg.spool_overlap + (1.0 - cfg.spool_overlap) * min(abs(u), 1.0), u), integral


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    baseline_s: float = 0.01  # stroke difference taken over this span, whatever the loop rate
    time_constant_s: float = 0.005  # then a first-order low-pass

    def __post_init__(self) -> None:
        finite(self.baseline_s, "baseline_s")
        finite(self.time_constant_s, "time_constant_s")
        require(self.baseline_s > 0.0 and self.time_constant_s >= 0.0, "baseline_s > 0, time_constant_s >= 0")


class VelocityEstimator:
    """ẏ_s from stroke readings: a difference over ``baseline_s``, then a first-order low-pass.

    The fixed baseline keeps the stroke sensor's quantisation (10 µm) from turning into more
    velocity noise when the loop runs faster: the lag (half the baseline plus the time constant,
    10 ms by default) and the noise are the same at 100 Hz and at 200 Hz.
    """

    def __init__(self, cfg: EstimatorConfig) -> None:
        self.cfg = cfg
        self._history: deque[tuple[float, float]] = deque()
        self._t = 0.0
        self.ydot_mps = 0.0

    def update(self, y_m: float, dt_s: float) -> float:
        self._t += max(dt_s, 0.0)
        self._history.append((self._t, y_m))
        while len(self._history) > 2 and self._t - self._history[1][0] >= self.cfg.baseline_s - 1e-9:
            self._history.popleft()
        t0, y0 = self._history[0]
        if self._t - t0 <= 0.0:
            return self.ydot_mps
        raw = (y_m - y0) / (self._t - t0)
        alpha = dt_s / (dt_s + self.cfg.time_constant_s) if dt_s > 0.0 else 0.0
        self.ydot_mps += alpha * (raw - self.ydot_mps)
        return self.ydot_mps
