"""What the master does as the measured round trip grows: warn, degrade, stop.

| level   | RTT (default)   | action                                                            |
|---------|-----------------|-------------------------------------------------------------------|
| ok      | < 100 ms        | none                                                              |
| warn    | 100–200 ms      | shown in the status and an event: operators notice delay here     |
| degrade | 200–250 ms      | stick command and reaction torque scaled by ``degrade_scale``: a  |
|         |                 | slower machine and a softer force loop stay stable under delay    |
| stop    | ≥ 250 ms        | enable dropped (the slave's own RTT budget stops it too); the      |
|         |                 | operator re-enables once the link is back under the threshold     |

A level rises at once and falls back only when the RTT is 10 % under its threshold, so a link
near a threshold does not flap.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.config import require

LEVELS = ("ok", "warn", "degrade", "stop")


@dataclass(frozen=True, slots=True)
class LatencyPolicyConfig:
    warn_ms: float = 100.0
    degrade_ms: float = 200.0
    stop_ms: float = 250.0
    degrade_scale: float = 0.5
    hysteresis: float = 0.1

    def __post_init__(self) -> None:
        require(0.0 < self.warn_ms <= self.degrade_ms <= self.stop_ms, "need 0 < warn_ms <= degrade_ms <= stop_ms")
        require(0.0 < self.degrade_scale <= 1.0, "degrade_scale must lie in (0, 1]")
        require(0.0 <= self.hysteresis < 0.5, "hysteresis must lie in [0, 0.5)")


class LatencyPolicy:
    def __init__(self, cfg: LatencyPolicyConfig | None = None) -> None:
        self.cfg = cfg or LatencyPolicyConfig()
        self.level = "ok"

    def update(self, rtt_ms: float) -> str:
        """The level for this round trip (−1: unknown, keeps the level)."""
        if rtt_ms < 0.0:
            return self.level
        c = self.cfg
        thresholds = (c.warn_ms, c.degrade_ms, c.stop_ms)
        raw = sum(rtt_ms >= t for t in thresholds)
        current = LEVELS.index(self.level)
        if raw < current:  # fall back only once clearly under the threshold of the current level
            floor = sum(rtt_ms >= t * (1.0 - c.hysteresis) for t in thresholds)
            raw = max(raw, min(current, floor))
        self.level = LEVELS[raw]
        return self.level

    @property
    def scale(self) -> float:
        """Factor on the stick command and the reaction torque."""
        return self.cfg.degrade_scale if self.level == "degrade" else 1.0

    @property
    def stop(self) -> bool:
        return self.level == "stop"
