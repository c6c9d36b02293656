"""Exclusive control: the slave grants one master the machine at a time (never the master itself).

::

            M's first enabled, centred command
    FREE ─────────────────────────────────────────────► OWNED by M
      ▲                                                     │
      └─────────────────────────────────────────────────────┘
        M releases (a command with ``release``), M's liveliness token goes,
        or no command from M for ``timeout_s``

While owned, commands of any other master are refused: counted, never applied, and reported
(at most once per ``notice_interval_s`` per master, so a refused station cannot flood the event
key). A master listed in ``takeover_by`` may take the machine from its owner with an enabled,
centred command; the takeover is reported, and the valves stop until the new owner re-enables.
While free, every master's commands go on to the fail-safe latch (which stays stopped: only a
centred, enabled command re-enables it, and that command makes its master the owner first).
Time is injected (monotonic ns).
"""

from __future__ import annotations

from dataclasses import dataclass

from common.messages import Command


@dataclass(frozen=True, slots=True)
class Notice:
    kind: str  # "owner" (granted, released, lost, timed out, taken over) or "refused"
    reason: str


class Ownership:
    def __init__(self, timeout_s: float = 1.0, takeover_by: tuple[str, ...] = (),
                 neutral_band: float = 0.05, notice_interval_s: float = 1.0) -> None:
        self.timeout_ns = int(timeout_s * 1e9)
        self.takeover_by = takeover_by
        self.neutral_band = neutral_band
        self.notice_interval_ns = int(notice_interval_s * 1e9)
        self.owner: str | None = None
        self.refused = 0
        self.notices: list[Notice] = []
        self._last_ns = 0  # the owner's last command
        self._noticed_ns: dict[str, int] = {}  # refused master → when last reported
        self._refused_since: dict[str, int] = {}  # refused master → refusals since that report

    def _centred_enable(self, cmd: Command) -> bool:
        return (cmd.enable and not cmd.estop and not cmd.release
                and all(abs(y) <= self.neutral_band for y in cmd.y_m))

    def admit(self, now_ns: int, cmd: Command) -> tuple[bool, bool]:
        """(apply this command, stop the valves): the ownership check of one valid, new command."""
        if self.owner is None:
            if self._centred_enable(cmd):
                self.notices.append(Notice("owner", f"granted to {cmd.master}"))
                self.owner, self._last_ns = cmd.master, now_ns
            return not cmd.release, False
        if cmd.master == self.owner:
            self._last_ns = now_ns
            if cmd.release:
                self._free(f"released by {cmd.master}")
                return False, True
            return True, False
        if cmd.master in self.takeover_by and self._centred_enable(cmd):
            self.notices.append(Notice("owner", f"taken over by {cmd.master} from {self.owner}"))
            self.owner, self._last_ns = cmd.master, now_ns
            return True, True
        self.refused += 1
        count = self._refused_since.get(cmd.master, 0) + 1
        if now_ns - self._noticed_ns.get(cmd.master, -self.notice_interval_ns) >= self.notice_interval_ns:
            self.notices.append(Notice("refused", f"{cmd.master}: owned by {self.owner} ({count} refused)"))
            self._noticed_ns[cmd.master], count = now_ns, 0
        self._refused_since[cmd.master] = count
        return False, False

    def lost(self, master: str) -> bool:
        """``master``'s liveliness token went; True when it was the owner (the valves must stop)."""
        if master != self.owner:
            return False
        self._free(f"{master} lost (liveliness)")
        return True

    def expire(self, now_ns: int) -> bool:
        """Free an owner silent for the timeout; True when it did."""
        if self.owner is None or now_ns - self._last_ns <= self.timeout_ns:
            return False
        self._free(f"{self.owner} timed out ({self.timeout_ns / 1e9:g} s without a command)")
        return True

    def _free(self, why: str) -> None:
        self.notices.append(Notice("owner", f"free: {why}"))
        self.owner = None
