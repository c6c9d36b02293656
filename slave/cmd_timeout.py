"""The command timeout, lengthened while the link is merely jittery, never while it is silent.

An in-order link (Zenoh over TCP or QUIC) turns jitter into head-of-line blocking: a late or
resent segment holds back the commands behind it, which then arrive in a burst. On a cellular or
satellite link such gaps reach 0.2–0.3 s every second or so, and a fixed 0.1 s timeout stops the
machine at every one of them. ``CommandTimeout`` learns the gaps between arriving commands over
the last ``window_s`` and allows ``margin`` times the largest, within [``base_s``, ``max_s``]:

- two configured safe maxima bound it: ``blind_run_s``, the most the machine may move on a
  command not renewed, as seconds at full speed (at the glove's 0.12 m/s, 0.5 s is 60 mm of
  stroke): the commanded speed (the largest |Y_m| of the axes, 1 at full stick) is integrated
  from the last command, so a slow grasp rides out a longer gap than a fast swing, over the same
  distance; and ``max_s``, the longest gap allowed at all, the machine moving or not.
  ``max_s`` = ``base_s`` keeps the fixed timeout;
- the timeout changes only when a command arrives, never during a silence: a cut link stops the
  machine after the timeout in force when it went silent;
- a gap is learned only if the link made it and the timeout allowed it: the two commands' own
  send stamps (the master's clock) lie within ``base_s`` of each other, so the master kept sending
  and the link held its commands back, and the gap did not stop the machine. A frozen or restarted
  master leaves a gap in its stamps too and teaches nothing; a gap that stopped the machine was a
  fault (a delay spike's onset looks like a stall) and teaches nothing either, so one fault never
  slows the detection of the next. The timeout grows by steps, each gap allowed teaching a
  longer one: a link whose gaps spread evenly is learned; one whose gaps are one period or a
  round trip and nothing between keeps stopping at the long ones;
- on a clean link the gaps are one period and the timeout stays ``base_s``: the silent-link
  bounds (cut, blackout, frozen master, a fault campaign's repeated faults) are those of the
  fixed timeout.

A pure state machine: times come from the caller's clock, in seconds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from common.config import bounded, check_bounds, require


@dataclass(frozen=True, slots=True)
class CommandTimeoutConfig:
    base_s: float = bounded(0.1, 0.005, 5.0)  # the timeout on a clean link, and the least it ever is
    max_s: float = bounded(1.0, 0.005, 5.0)  # the longest a jittery link may lengthen it to
    blind_run_s: float = bounded(0.5, 0.005, 5.0)  # the most motion on a command not renewed: s at full speed
    window_s: float = bounded(30.0, 0.1, 600.0)  # the gaps learned from: those of the last window_s
    margin: float = bounded(2.0, 1.0, 10.0)  # the timeout allows this times the largest learned gap
    rtt_margin: float = bounded(2.0, 0.0, 10.0)  # and this times the master's round trip (0: the gaps alone)

    def __post_init__(self) -> None:
        check_bounds(self)
        require(self.max_s >= self.base_s, f"max_s ({self.max_s}) must be >= base_s ({self.base_s})")
        require(self.blind_run_s >= self.base_s,
                f"blind_run_s ({self.blind_run_s}) must be >= base_s ({self.base_s}): a clean link's gap at full speed")


class CommandTimeout:
    """``on_command`` at each command accepted; ``expired(now, speed)`` every cycle."""

    def __init__(self, cfg: CommandTimeoutConfig | None = None) -> None:
        self.cfg = cfg or CommandTimeoutConfig()
        self.last_rx_s: float | None = None
        self._last_sent_s: float | None = None
        self._gaps: deque[tuple[float, float]] = deque()  # (time, gap): each gap larger than all later ones
        self.timeout_s = self.cfg.base_s
        self.longest_s = self.cfg.base_s  # the longest the timeout has been
        self.blind_s = 0.0  # the motion since the last command, in seconds at full speed
        self._checked_s: float | None = None  # the last ``expired`` and the speed it was given
        self._speed = 0.0
        self._stopped = False  # the silence since the last command stopped the machine

    def on_command(self, now_s: float, sent_s: float, rtt_s: float = 0.0) -> None:
        """A command accepted at ``now_s`` (this clock), sent at ``sent_s`` (the sender's clock),
        with the round trip the master measured last (``rtt_s``; 0 or less: none yet)."""
        cfg = self.cfg
        if self.last_rx_s is not None and self._last_sent_s is not None:
            gap = now_s - self.last_rx_s
            # the link's gap (not the sender's), and one the timeout allowed: a gap that stopped the
            # machine was a fault, never taught (a delay spike's onset looks like a stall)
            if not self._stopped and gap <= self.timeout_s and sent_s - self._last_sent_s <= cfg.base_s:
                while self._gaps and self._gaps[-1][1] <= gap:
                    self._gaps.pop()
                self._gaps.append((now_s, gap))
        self.last_rx_s, self._last_sent_s = now_s, sent_s
        self.blind_s, self._checked_s, self._stopped = 0.0, now_s, False
        while self._gaps and self._gaps[0][0] < now_s - cfg.window_s:
            self._gaps.popleft()
        largest = self._gaps[0][1] if self._gaps else 0.0
        self.timeout_s = min(cfg.max_s, max(cfg.base_s, cfg.margin * largest, cfg.rtt_margin * rtt_s))
        self.longest_s = max(self.longest_s, self.timeout_s)

    def expired(self, now_s: float, speed: float = 1.0) -> bool:
        """No command yet, none for longer than the timeout, or more motion since the last one than
        ``blind_run_s`` allows; ``speed`` is the commanded speed now, 1 at full stick (the default:
        the bound in time alone). Each interval since the last call counts at the larger of its two
        ends' speeds."""
        if self.last_rx_s is None:
            return True
        if self._checked_s is not None and now_s > self._checked_s:
            self.blind_s += max(self._speed, abs(speed)) * (now_s - self._checked_s)
        self._checked_s = now_s if self._checked_s is None else max(now_s, self._checked_s)
        self._speed = abs(speed)
        expired = now_s - self.last_rx_s > self.timeout_s or self.blind_s > self.cfg.blind_run_s
        self._stopped = self._stopped or expired
        return expired
