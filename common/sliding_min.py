"""The least value over a sliding window, in O(1) amortised a value.

Keys rise with each value pushed: a count (the last N values) or a time (the last N seconds). The
deque keeps, oldest first, only the values that can still be the least (each smaller than every
later one), so a push costs no scan of the window. Pure state; the caller gives the keys.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class SlidingMin(Generic[T]):
    """The least of the values whose key lies within ``span`` of the newest key (a value pushed
    with key k stays while the newest key is below k + span)."""

    def __init__(self, span: float) -> None:
        self.span = span
        self._candidates: deque[tuple[float, T]] = deque()  # (key, value), values rising

    def push(self, key: float, value: T) -> T:
        """Add ``value`` at ``key``; the least over the window, ``value`` included."""
        while self._candidates and self._candidates[-1][1] >= value:
            self._candidates.pop()
        self._candidates.append((key, value))
        while self._candidates[0][0] <= key - self.span:
            self._candidates.popleft()
        return self._candidates[0][1]

    @property
    def least(self) -> T | None:
        return self._candidates[0][1] if self._candidates else None

    @property
    def newest_key(self) -> float | None:
        return self._candidates[-1][0] if self._candidates else None

    def clear(self) -> None:
        self._candidates.clear()
