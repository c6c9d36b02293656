"""A fixed-rate loop on a monotonic clock, with period statistics and overruns.

Deadlines advance by whole periods from the first wait (what a node sets up before its loop
starts, its sessions and buses, is no overrun); a cycle that finishes after its deadline is an
overrun, and the schedule restarts from now instead of bursting to catch up (a control loop must
never run several cycles back to back on stale inputs).
"""

from __future__ import annotations

import gc
import time
from typing import Callable

from common.latency import Window


class Rate:
    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, window_s: float = 5.0) -> None:
        if not period_s > 0.0:
            raise ValueError("period_s must be > 0")
        self.period_s = period_s
        self._clock = clock
        self._sleep = sleep
        self._next: float | None = None  # the schedule starts at the first wait
        self._last_tick: float | None = None
        self.overruns = 0
        self.cycles = 0
        self.periods_ms = Window(window_s)

    def wait(self) -> float:
        """Sleep until the next deadline; return the time of waking."""
        now = self._clock()
        if self._next is None:
            self._next = now  # the first cycle at once
        elif now > self._next:
            self.overruns += 1
            self._next = now
        else:
            self._sleep(self._next - now)
            now = self._clock()
        self._next += self.period_s
        if self._last_tick is not None:
            self.periods_ms.add(now, (now - self._last_tick) * 1e3)
        self._last_tick = now
        self.cycles += 1
        return now

    def summary(self, now_s: float) -> dict:
        return {"period_ms": self.periods_ms.summary(now_s), "target_ms": self.period_s * 1e3,
                "cycles": self.cycles, "overruns": self.overruns}


def settle() -> None:
    """Call as a process's loop starts: what it has loaded by then lives as long as the run, so it
    is frozen out of the collector's reach. A full collection over a node's start-up objects took
    17-60 ms on a 2-core host, against a loop's 50 ms stall limit; frozen, the collector's passes
    scan only what the loop itself adds."""
    gc.freeze()
