"""The slave's playout buffer: commands applied at the pace they were sent, not as the link delivers them.

An in-order link (Zenoh over TCP) holds commands back behind a late or resent segment and then
delivers them in a burst. Applying only the newest of a burst skips the stick's path between: a
reversal of the stick becomes a step of the valve, and the cylinder's jolt reads as a contact
(Fig. 5 calls it hard). The buffer plays each command at ``sent + transit_min + depth``: the
fastest transit seen (which holds the two clocks' offset, never estimated apart) plus a depth that
follows the measured jitter, the ``quantile`` of each command's lateness over the fastest, over
the last ``window`` commands, at most ``max_depth_s``. On a clean link the lateness is nil, the
depth 0, and every command is applied as it arrives, as without a buffer. A command later than
its play time is applied at once; one overtaken in the buffer by a newer due one is skipped: a
burst held back longer than the depth is applied as without a buffer, its newest command.

A stop is never delayed: a command that releases the enable, asks for an e-stop or gives the
machine up (``urgent``) is applied as it arrives and empties the buffer.

A pure state machine: times in seconds, ``now`` on this clock, ``sent`` on the sender's.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from common.config import bounded, check_bounds
from common.latency import quantile
from common.sliding_min import SlidingMin

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class PlayoutConfig:
    max_depth_s: float = bounded(0.25, 0.0, 2.0)  # the most a command waits in the buffer; 0: no buffer
    quantile: float = bounded(0.9, 0.0, 1.0)  # of the commands' lateness, the depth
    window: int = bounded(500, 10, 100_000)  # commands the transit and the lateness are taken over

    def __post_init__(self) -> None:
        check_bounds(self)


class PlayoutBuffer(Generic[T]):
    """``push`` each accepted command; ``pop`` once per cycle gives the one to apply now (or None)."""

    REDEPTH_EVERY = 25  # commands between two updates of the depth (a quantile over the window)
    TOLERANCE_S = 1e-6  # a play time this close to now is now (the clocks' sums round)

    def __init__(self, cfg: PlayoutConfig | None = None) -> None:
        self.cfg = cfg or PlayoutConfig()
        self._queue: deque[tuple[float, T]] = deque()  # (play time, item), in the order sent
        self._transits: deque[float] = deque(maxlen=self.cfg.window)
        self._transit_min: SlidingMin[float] = SlidingMin(self.cfg.window)  # of the transits, keyed by count
        self._n = 0
        self.depth_s = 0.0
        self.deepest_s = 0.0  # the largest depth so far

    def push(self, now_s: float, sent_s: float, item: T, urgent: bool = False) -> None:
        transit = now_s - sent_s
        self._transits.append(transit)
        transit_min = self._transit_min.push(self._n, transit)
        self._n += 1
        if self._n % self.REDEPTH_EVERY == 0 and self.cfg.max_depth_s > 0.0:
            depth = quantile(np.fromiter(self._transits, float) - transit_min, self.cfg.quantile)
            self.depth_s = min(self.cfg.max_depth_s, depth if depth > self.TOLERANCE_S else 0.0)
            self.deepest_s = max(self.deepest_s, self.depth_s)
        if urgent:
            self._queue.clear()
            self._queue.append((now_s, item))
            return
        self._queue.append((sent_s + transit_min + self.depth_s, item))

    def pop(self, now_s: float) -> T | None:
        """The newest command whose play time has come (None: none new is due)."""
        due = None
        while self._queue and self._queue[0][0] <= now_s + self.TOLERANCE_S:
            due = self._queue.popleft()[1]
        return due

    def __len__(self) -> int:
        return len(self._queue)
