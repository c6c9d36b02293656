"""What the master does as the measured round trip grows: warn, guard, degrade, stop.

| level   | RTT (default)   | action                                                            |
|---------|-----------------|-------------------------------------------------------------------|
| ok      | < 100 ms        | none                                                              |
| warn    | 100–150 ms      | shown in the status and an event: operators notice delay here     |
| guard   | 150–200 ms      | the slave's grasp guard asked for, whatever the control: a contact |
|         |                 | the operator has not felt yet stops the closing (``slave.grasp_guard``); |
|         |                 | it costs nothing in free motion, so it comes before slowing down  |
| degrade | 200–250 ms      | and stick command and reaction torque scaled by ``degrade_scale``: |
|         |                 | a slower machine and a softer force loop stay stable under delay  |
| stop    | ≥ 250 ms        | enable dropped (the slave's own RTT budget stops it too); the      |
|         |                 | operator re-enables once the link is back under the threshold     |

The level is decided on the RTT ahead: the measured one, plus its rise over the last
``trend_window_s`` (least-squares slope, rises only) carried ``trend_horizon_s`` forward, so a
link that is getting worse is met before it is bad. A level rises at once and falls back only
when the RTT is ``hysteresis`` (10 %) under its threshold, so a link near a threshold does not flap.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from common.config import require

LEVELS = ("ok", "warn", "guard", "degrade", "stop")


@dataclass(frozen=True, slots=True)
class LatencyPolicyConfig:
    warn_ms: float = 100.0
    guard_ms: float = 150.0
    degrade_ms: float = 200.0
    stop_ms: float = 250.0
    degrade_scale: float = 0.5
    hysteresis: float = 0.1
    trend_window_s: float = 2.0
    trend_horizon_s: float = 0.5  # 0: the measured RTT alone

    def __post_init__(self) -> None:
        require(0.0 < self.warn_ms <= self.guard_ms <= self.degrade_ms <= self.stop_ms,
                "need 0 < warn_ms <= guard_ms <= degrade_ms <= stop_ms")
        require(0.0 < self.degrade_scale <= 1.0, "degrade_scale must lie in (0, 1]")
        require(0.0 <= self.hysteresis < 0.5, "hysteresis must lie in [0, 0.5)")
        require(self.trend_window_s > 0.0 and self.trend_horizon_s >= 0.0,
                "trend_window_s must be > 0 and trend_horizon_s >= 0")


class LatencyPolicy:
    SAMPLE_S = 0.05  # the trend keeps one RTT sample per 50 ms

    def __init__(self, cfg: LatencyPolicyConfig | None = None) -> None:
        self.cfg = cfg or LatencyPolicyConfig()
        self.level = "ok"
        self.ahead_ms = -1.0  # the RTT the level was decided on
        self._samples: deque[tuple[float, float]] = deque()
        self._slope: float | None = None  # of the samples as they are; None: to be computed

    def slope_ms_per_s(self) -> float:
        """The RTT's least-squares rise over the trend window (0 with fewer than 3 samples)."""
        n = len(self._samples)
        if n < 3:
            return 0.0
        mt = sum(t for t, _ in self._samples) / n
        mr = sum(r for _, r in self._samples) / n
        var = sum((t - mt) ** 2 for t, _ in self._samples)
        return sum((t - mt) * (r - mr) for t, r in self._samples) / var if var > 0.0 else 0.0

    def update(self, rtt_ms: float, now_s: float | None = None) -> str:
        """The level for this round trip (−1: unknown, keeps the level); ``now_s`` feeds the trend."""
        if rtt_ms < 0.0:
            return self.level
        c = self.cfg
        ahead = rtt_ms
        if now_s is not None and c.trend_horizon_s > 0.0:
            if not self._samples or now_s - self._samples[-1][0] >= self.SAMPLE_S:
                self._samples.append((now_s, rtt_ms))
                self._slope = None
            while self._samples and now_s - self._samples[0][0] > c.trend_window_s:
                self._samples.popleft()
                self._slope = None
            if self._slope is None:  # the samples change every 50 ms, the loop runs every 2 ms
                self._slope = self.slope_ms_per_s()
            ahead = rtt_ms + max(0.0, self._slope) * c.trend_horizon_s
        self.ahead_ms = ahead
        thresholds = (c.warn_ms, c.guard_ms, c.degrade_ms, c.stop_ms)
        raw = sum(ahead >= t for t in thresholds)
        current = LEVELS.index(self.level)
        if raw < current:  # fall back only once clearly under the threshold of the current level
            floor = sum(ahead >= t * (1.0 - c.hysteresis) for t in thresholds)
            raw = max(raw, min(current, floor))
        self.level = LEVELS[raw]
        return self.level

    @property
    def scale(self) -> float:
        """Factor on the stick command and the reaction torque."""
        return self.cfg.degrade_scale if self.level == "degrade" else 1.0

    @property
    def guard(self) -> bool:
        """Whether the commands ask for the slave's grasp guard."""
        return LEVELS.index(self.level) >= LEVELS.index("guard")

    @property
    def stop(self) -> bool:
        return self.level == "stop"
