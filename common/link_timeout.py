"""A stream's timeout, lengthened while the link is merely jittery, never while it is silent.

Two streams need one: the slave's commands (no command renewed for the timeout: the valves go
neutral) and the master's states (none fresh: enable drops until the operator re-enables). An
in-order link (Zenoh over TCP or QUIC) turns jitter into head-of-line blocking: a late or resent
segment holds back the messages behind it, which then arrive in a burst. On a cellular or
satellite link such gaps reach 0.2–0.3 s every second or so, and a lost segment holds the stream
about a round trip; a fixed 0.1 s timeout stops the machine at every one of them. ``LinkTimeout``
learns the gaps between arriving messages over the last ``window_s`` and allows ``margin`` times
the largest, and ``rtt_margin`` times the path's round trip, within [``base_s``, ``max_s``]. The
path's round trip is the least the master reported over the last ``rtt_window_s``: a round trip
that a stall itself lengthened (a loss held the stream, the master froze) must not allow longer
stalls, and on an in-order link a lost segment holds the stream about one round trip of the path
(fast retransmit), a lost copy about 2.25 (RACK), plus the jitter: three in all. On a clean link,
or one that merely loses a lot, the path's round trip is a millisecond and adds nothing.

- two configured safe maxima bound it: ``blind_run_s``, the most the machine may move on a
  command not renewed, as seconds at full speed (at the glove's 0.12 m/s, 0.5 s is 60 mm of
  stroke): the commanded speed (the largest |Y_m| of the axes, 1 at full stick) is integrated
  from the last message, so a slow grasp rides out a longer gap than a fast swing, over the same
  distance; and ``max_s``, the longest gap allowed at all, the machine moving or not.
  ``max_s`` = ``base_s`` keeps the fixed timeout;
- the timeout changes only when a message arrives, never during a silence: a cut link stops the
  machine after the timeout in force when it went silent;
- a gap is learned only if the link made it and the timeout allowed it: the two messages' own
  send stamps (the sender's clock) lie within ``base_s`` of each other, so the sender kept
  sending and the link held its messages back, and the gap did not stop the machine. A frozen or
  restarted sender leaves a gap in its stamps too and teaches nothing; a gap that stopped the
  machine was a fault (a delay spike's onset looks like a stall) and teaches nothing either, so
  one fault never slows the detection of the next. The caller may also say a gap teaches
  nothing (``learn``): the slave's commands teach only while the machine runs, once it has run,
  for the gaps that follow a stop are the fault's own (20 % segment loss, twenty trials within
  the window: the stop went from 116 ms in the first trial to 811 ms by the seventh while they
  taught). The timeout grows by steps, each gap allowed teaching a longer one;
- on a clean link the gaps are one period, the round trip a millisecond, and the timeout stays
  ``base_s``: the silent-link bounds (cut, blackout, frozen master, a fault campaign's repeated
  faults) are those of the fixed timeout.

A pure state machine: times come from the caller's clock, in seconds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from common.config import bounded, check_bounds, require


@dataclass(frozen=True, slots=True)
class LinkTimeoutConfig:
    base_s: float = bounded(0.1, 0.005, 5.0)  # the timeout on a clean link, and the least it ever is
    max_s: float = bounded(1.0, 0.005, 5.0)  # the longest a jittery link may lengthen it to
    blind_run_s: float = bounded(0.5, 0.005, 5.0)  # the most motion on a command not renewed: s at full speed
    window_s: float = bounded(30.0, 0.1, 600.0)  # the gaps learned from: those of the last window_s
    margin: float = bounded(2.0, 1.0, 10.0)  # the timeout allows this times the largest learned gap
    rtt_margin: float = bounded(3.0, 0.0, 10.0)  # and this times the path's round trip (0: the gaps alone)
    rtt_window_s: float = bounded(5.0, 0.0, 60.0)  # the path's round trip: the least of the last rtt_window_s

    def __post_init__(self) -> None:
        check_bounds(self)
        require(self.max_s >= self.base_s, f"max_s ({self.max_s}) must be >= base_s ({self.base_s})")
        require(self.blind_run_s >= self.base_s,
                f"blind_run_s ({self.blind_run_s}) must be >= base_s ({self.base_s}): a clean link's gap at full speed")


class LinkTimeout:
    """``on_message`` at each message accepted; ``expired(now, speed)`` every cycle."""

    def __init__(self, cfg: LinkTimeoutConfig | None = None) -> None:
        self.cfg = cfg or LinkTimeoutConfig()
        self.last_rx_s: float | None = None
        self._last_sent_s: float | None = None
        self._gaps: deque[tuple[float, float]] = deque()  # (time, gap): each gap larger than all later ones
        self._rtts: deque[tuple[float, float]] = deque()  # (time, round trip): each smaller than all later ones
        self.timeout_s = self.cfg.base_s
        self.longest_s = self.cfg.base_s  # the longest the timeout has been
        self.blind_s = 0.0  # the motion since the last message, in seconds at full speed
        self._checked_s = 0.0  # the last ``expired`` (or message) and the speed it was given
        self._speed = 0.0
        self._stopped = False  # the silence since the last message stopped the machine

    def on_message(self, now_s: float, sent_s: float, rtt_s: float = 0.0, learn: bool = True) -> None:
        """A message accepted at ``now_s`` (this clock), sent at ``sent_s`` (the sender's clock),
        with the round trip the master measured last (``rtt_s``; 0 or less: none yet); with
        ``learn`` off its gap teaches nothing (the round trip still counts)."""
        cfg = self.cfg
        if learn and self.last_rx_s is not None and self._last_sent_s is not None:
            gap = now_s - self.last_rx_s
            # the link's gap (not the sender's), and one the timeout allowed: a gap that stopped the
            # machine was a fault, never taught (a delay spike's onset looks like a stall)
            if not self._stopped and gap <= self.timeout_s and sent_s - self._last_sent_s <= cfg.base_s:
                _keep_extreme(self._gaps, now_s, gap, cfg.window_s)
        self.last_rx_s, self._last_sent_s = now_s, sent_s
        self.blind_s, self._checked_s, self._stopped = 0.0, now_s, False
        # the least round trip: the sliding maximum of −rtt
        _keep_extreme(self._rtts, now_s, -rtt_s if rtt_s > 0.0 else None, cfg.rtt_window_s)
        _keep_extreme(self._gaps, now_s, None, cfg.window_s)
        largest = self._gaps[0][1] if self._gaps else 0.0
        path_rtt_s = -self._rtts[0][1] if self._rtts else 0.0
        self.timeout_s = min(cfg.max_s, max(cfg.base_s, cfg.margin * largest, cfg.rtt_margin * path_rtt_s))
        self.longest_s = max(self.longest_s, self.timeout_s)

    def expired(self, now_s: float, speed: float = 1.0) -> bool:
        """No message yet, none for longer than the timeout, or more motion since the last one than
        ``blind_run_s`` allows; ``speed`` is the commanded speed now, 1 at full stick (the default:
        the bound in time alone). Each interval since the last call counts at the larger of its two
        ends' speeds."""
        if self.last_rx_s is None:
            return True
        if now_s > self._checked_s:
            self.blind_s += max(self._speed, abs(speed)) * (now_s - self._checked_s)
            self._checked_s = now_s
        self._speed = abs(speed)
        expired = now_s - self.last_rx_s > self.timeout_s or self.blind_s > self.cfg.blind_run_s
        self._stopped = self._stopped or expired
        return expired


def _keep_extreme(values: deque[tuple[float, float]], now_s: float, value: float | None, window_s: float) -> None:
    """A sliding maximum: ``value`` (None: none) added at ``now_s``, those older than ``window_s``
    dropped; each kept value is larger than all later ones, so the first is the largest (of
    negated values: the least)."""
    if value is not None:
        while values and values[-1][1] <= value:
            values.pop()
        values.append((now_s, value))
    while values and values[0][0] < now_s - window_s:
        values.popleft()
