"""Latency statistics: pure state machines fed with times from an injected monotonic clock.

Round trip from the echo (one host's clock, the other's hold time subtracted); a one-way estimate
from a minimum-RTT clock-offset filter, which assumes the path is symmetric at that sample; loss,
reordering and duplicates by sequence number; state age; inter-arrival jitter; loop periods.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from common.sliding_min import SlidingMin

ONE_WAY_ASSUMPTION = "symmetric path at the minimum-RTT sample (clock offset from that sample)"


_QUANTILES = (0.50, 0.95, 0.99)


def percentiles(values) -> dict:
    """n, p50, p95, p99 and max of a collection of numbers ({"n": 0} when empty).

    numpy's default ("linear") percentiles, from one partial sort: ``np.percentile``'s own checks
    and dispatch cost more than the sort on the few thousand values of a window, and the latency
    reports ask for six windows twice a second."""
    n = len(values)
    if not n:
        return {"n": 0}
    a = np.fromiter(values, float, count=n)
    ranks = [q * (n - 1) for q in _QUANTILES]
    below = [int(r) for r in ranks]
    a.partition(sorted({*below, *(min(i + 1, n - 1) for i in below), n - 1}))
    out = {"n": n}
    for name, r, i in zip(("p50", "p95", "p99"), ranks, below):
        out[name] = round(_lerp(float(a[i]), float(a[min(i + 1, n - 1)]), r - i), 4)
    out["max"] = round(float(a[n - 1]), 4)
    return out


def quantile(values, q: float) -> float:
    """numpy's default ("linear") quantile ``q`` of a non-empty collection, from one partial sort.
    A loop's own: ``np.quantile``'s first call imports ``numpy.ma`` (15-50 ms here, three of the
    slave's cycles)."""
    a = np.array(values, dtype=float)  # a copy: the partial sort is in place
    r = q * (len(a) - 1)
    i = int(r)
    j = min(i + 1, len(a) - 1)
    a.partition(sorted({i, j}))
    return _lerp(float(a[i]), float(a[j]), r - i)


def _lerp(lo: float, hi: float, t: float) -> float:
    """numpy's lerp, from the nearer end (so the figures are numpy's to the bit)."""
    return hi - (hi - lo) * (1.0 - t) if t >= 0.5 else lo + (hi - lo) * t


class Window:
    """Values of the last ``window_s`` seconds: p50/p95/p99/max over them."""

    def __init__(self, window_s: float = 5.0, max_samples: int = 20000) -> None:
        self.window_s = window_s
        self._t: deque[float] = deque(maxlen=max_samples)
        self._v: deque[float] = deque(maxlen=max_samples)

    def add(self, now_s: float, value: float) -> None:
        self._t.append(now_s)
        self._v.append(value)

    def _trim(self, now_s: float) -> None:
        while self._t and self._t[0] < now_s - self.window_s:
            self._t.popleft()
            self._v.popleft()

    def summary(self, now_s: float) -> dict:
        self._trim(now_s)
        return percentiles(self._v)


class Lifetime:
    """Every value since the start, in bounded memory: counts on log-spaced bins (0.5 % wide, from
    1 µs to 10⁶ s in the values' unit), so a shift's percentiles cost the same 33 kB as a minute's.
    p50/p95/p99 are the geometric centre of their bin (within 0.25 %); n, min and max are exact."""

    LOW = 1e-3
    RATIO = 1.005
    BINS = int(math.log(1e9 / LOW) / math.log(RATIO)) + 2

    def __init__(self) -> None:
        self._counts = np.zeros(self.BINS, dtype=np.int64)  # bin 0: at or below LOW
        self.n = 0
        self._min = math.inf
        self._max = -math.inf

    def add(self, value: float, weight: int = 1) -> None:
        """One value, or ``weight`` of it (a chunk of that many bytes, each delayed alike)."""
        i = 0 if value <= self.LOW else min(self.BINS - 1, 1 + int(math.log(value / self.LOW) / _LOG_RATIO))
        self._counts[i] += weight
        self.n += weight
        self._min, self._max = min(self._min, value), max(self._max, value)

    def summary(self) -> dict:
        if not self.n:
            return {"n": 0}
        cum = np.cumsum(self._counts)
        out = {"n": self.n}
        for name, q in (("p50", 0.50), ("p95", 0.95), ("p99", 0.99)):
            i = int(np.searchsorted(cum, q * self.n, side="left"))
            centre = self.LOW * self.RATIO ** (i - 0.5) if i > 0 else self._min
            out[name] = round(float(min(max(centre, self._min), self._max)), 4)
        out["max"] = round(float(self._max), 4)
        return out


_LOG_RATIO = math.log(Lifetime.RATIO)


class Histogram:
    """Lifetime histogram on fixed, roughly logarithmic edges (ms)."""

    EDGES_MS = (0.0, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)

    def __init__(self) -> None:
        self.counts = [0] * len(self.EDGES_MS)  # last bin: at or above the last edge

    def add(self, value_ms: float) -> None:
        self.counts[max(0, bisect.bisect_right(self.EDGES_MS, value_ms) - 1)] += 1

    def summary(self) -> dict:
        return {"edges_ms": list(self.EDGES_MS), "counts": list(self.counts)}


class SequenceTracker:
    """Loss, reordering and duplicates of a stream by sequence number; ``accept`` says newest.

    Loss counts over the tracker's whole life, across ``restart``s of the source; duplicates are
    recognised among the last ``memory`` sequence numbers.
    """

    def __init__(self, memory: int = 1024) -> None:
        self.highest: int | None = None
        self.lowest: int | None = None
        self.received = self.duplicates = self.reordered = self.restarts = 0
        self._seen: deque[int] = deque(maxlen=memory)
        self._seen_set: set[int] = set()
        self._lost_before = self._received_before = 0  # of the runs before the last restart

    def restart(self) -> None:
        """The source started again, numbering from the start: forget its numbers, keep the counts."""
        self._lost_before, self._received_before = self.lost, self.received
        self.highest = self.lowest = None
        self._seen.clear()
        self._seen_set.clear()
        self.restarts += 1

    def accept(self, seq: int) -> bool:
        """Record seq; True only if it is newer than everything before (the one to apply)."""
        if seq in self._seen_set:
            self.duplicates += 1
            return False
        if len(self._seen) == self._seen.maxlen:
            self._seen_set.discard(self._seen[0])
        self._seen.append(seq)
        self._seen_set.add(seq)
        self.received += 1
        self.lowest = seq if self.lowest is None else min(self.lowest, seq)
        if self.highest is not None and seq < self.highest:
            self.reordered += 1
            return False
        self.highest = seq
        return True

    @property
    def lost(self) -> int:
        """Sequence numbers never seen between the first and the highest (reordered ones count as seen)."""
        if self.highest is None:  # (lowest is set with it)
            return self._lost_before
        return self._lost_before + max(0, (self.highest - self.lowest + 1) - (self.received - self._received_before))

    def summary(self) -> dict:
        expected = self.received + self.lost
        return {"received": self.received, "lost": self.lost, "reordered": self.reordered,
                "duplicates": self.duplicates, "restarts": self.restarts, "loss_ratio": round(self.lost / expected, 6) if expected else 0.0}


class ClockOffset:
    """Minimum-RTT filter over the last ``window`` exchanges: remote clock − local clock, in s
    (a sliding minimum, ``common.sliding_min``: O(1) amortised, not a scan of the window per state).
    """

    def __init__(self, window: int = 500) -> None:
        self.window = window
        self._n = 0
        self._least: SlidingMin[tuple[float, float]] = SlidingMin(window)  # (rtt, offset), keyed by count

    def add(self, t1: float, t2: float, t3: float, t4: float) -> tuple[float, float]:
        """t1 local send, t2 remote receive, t3 remote send, t4 local receive → (rtt, offset)."""
        rtt = (t4 - t1) - (t3 - t2)
        offset = ((t2 - t1) + (t3 - t4)) / 2.0
        self._least.push(self._n, (rtt, offset))
        self._n += 1
        return rtt, offset

    @property
    def offset_s(self) -> float | None:
        least = self._least.least
        return least[1] if least is not None else None


class Jitter:
    """RFC 3550 inter-arrival jitter, J += (|D| − J) / 16, D the change in transit time."""

    def __init__(self) -> None:
        self.jitter_s = 0.0
        self._last_transit: float | None = None

    def add(self, sent_s: float, received_s: float) -> None:
        transit = received_s - sent_s
        if self._last_transit is not None:
            self.jitter_s += (abs(transit - self._last_transit) - self.jitter_s) / 16.0
        self._last_transit = transit


class LinkMonitor:
    """Everything the master measures on the command/state link: fed each command sent
    (``on_command``) and each state received (``on_state``).

    The round trip is measured once per command, from the first state the slave sent after the
    command arrived: the time since it was sent, less how long before that state it arrived,
    which each state lists for the commands since the one before (``State.recent_seqs``). Taken from
    the echoed command alone, it would sample only the commands that came through fastest:
    after a stall on an in-order link the newest command of the burst, sent last, waited least,
    and over a reordering link the newest is most often the one that overtook the others; and a
    command superseded before any state was sent would count the slave's wait for the next one
    as link time.
    """

    def __init__(self, window_s: float = 5.0, recent: int = 16) -> None:
        self.rtt = Window(window_s)
        self.rtt_hist = Histogram()
        self.rtt_lifetime = Lifetime()
        self.one_way_up = Window(window_s)  # master → slave
        self.one_way_down = Window(window_s)  # slave → master
        self.age = Window(window_s)
        self.inter_arrival = Window(window_s)
        self.states = SequenceTracker()
        self.offset = ClockOffset()
        self.jitter = Jitter()
        self._last_rx: float | None = None
        self._unacked: dict[int, float] = {}  # seq → sent_s, oldest first
        self._acked_through = -1  # the newest command measured
        self._recent = recent  # how many arrivals a state reports at most
        self.last_rtt_ms: float = -1.0

    UNACKED = 4096  # commands awaiting their round trip: 8 s at 500 Hz; older ones (lost) are forgotten

    def on_command(self, seq: int, sent_s: float) -> None:
        """A command sent: its round trip is measured from the state that reports its arrival."""
        self._unacked[seq] = sent_s
        if len(self._unacked) > self.UNACKED:
            del self._unacked[next(iter(self._unacked))]

    def on_state(self, now_s: float, cmd_seq: int, cmd_sent_s: float, cmd_rx_remote_s: float,
                 state_sent_remote_s: float, echo_valid: bool,
                 recent: tuple[tuple[int, float], ...]) -> list[float]:
        """A state received, echoing command ``cmd_seq`` (sent at ``cmd_sent_s``, received and the
        state sent at the remote times given); ``echo_valid``: the echo is of our own command;
        ``recent``: (seq, s before this state it arrived) of our commands that reached the slave
        since its previous state, oldest arrival first (``State.recent_seqs``). Returns the round
        trips (ms) it measured."""
        if self._last_rx is not None:
            self.inter_arrival.add(now_s, (now_s - self._last_rx) * 1e3)
        self._last_rx = now_s
        self.jitter.add(state_sent_remote_s, now_s)
        if not echo_valid:
            return []
        self.offset.add(cmd_sent_s, cmd_rx_remote_s, state_sent_remote_s, now_s)
        measured: list[float] = []
        before = self._acked_through
        for seq, hold_s in recent:  # each reported command with its own wait at the slave
            sent_s = self._unacked.pop(seq, None)
            if sent_s is not None:
                self._measured(now_s, sent_s, hold_s, seq, measured)
        # Commands this state could not list, which came with the oldest it lists: more arrived
        # since the previous state than a state lists (a burst after a stall on an in-order link).
        # Others never listed were lost (or the state that listed them was): not measured.
        if len(recent) >= self._recent:
            through, hold_s = min(seq for seq, _ in recent) - 1, recent[0][1]
            while self._unacked:
                seq, sent_s = next(iter(self._unacked.items()))
                if seq > min(through, cmd_seq) or sent_s > cmd_sent_s + 1e-9:
                    break
                del self._unacked[seq]
                if seq > before:  # one older than a command measured before was lost: no round trip
                    self._measured(now_s, sent_s, hold_s, seq, measured)
        theta = self.offset.offset_s
        if theta is not None:
            self.one_way_up.add(now_s, ((cmd_rx_remote_s - cmd_sent_s) - theta) * 1e3)
            self.one_way_down.add(now_s, ((now_s - state_sent_remote_s) + theta) * 1e3)
        return measured

    def _measured(self, now_s: float, sent_s: float, hold_s: float, seq: int, out: list[float]) -> None:
        rtt_ms = (now_s - sent_s - hold_s) * 1e3
        if rtt_ms < 0.0:  # clocks that disagree with the echo: not a round trip
            return
        out.append(rtt_ms)
        self.last_rtt_ms = rtt_ms
        self.rtt.add(now_s, rtt_ms)
        self.rtt_hist.add(rtt_ms)
        self.rtt_lifetime.add(rtt_ms)
        self._acked_through = max(self._acked_through, seq)

    def on_use(self, now_s: float, age_s: float) -> None:
        self.age.add(now_s, age_s * 1e3)

    def summary(self, now_s: float) -> dict:
        return {"rtt_ms": self.rtt.summary(now_s), "rtt_lifetime_ms": self.rtt_lifetime.summary(),
                "rtt_histogram": self.rtt_hist.summary(),
                "one_way_ms": {"up": self.one_way_up.summary(now_s), "down": self.one_way_down.summary(now_s),
                               "assumption": ONE_WAY_ASSUMPTION},
                "state_age_ms": self.age.summary(now_s), "inter_arrival_ms": self.inter_arrival.summary(now_s),
                "jitter_ms": round(self.jitter.jitter_s * 1e3, 4), "states": self.states.summary()}
