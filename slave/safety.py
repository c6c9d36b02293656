"""The slave's fail-safe: a latching state machine that puts every valve neutral (stop category 0).

::

                 any fault (level or edge)
      RUNNING ───────────────────────────────► STOPPED (latched; reasons published)
         ▲                                        │
         └────────────────────────────────────────┘
           a fresh command, newer than the stop, with enable held, no e-stop,
           every axis inside the neutral band |Y_m| ≤ 0.05, and no fault active

Level faults are checked every cycle: ``cmd_timeout`` (no valid command for cmd_timeout_s),
``estop``, ``enable_released`` (the deadman), ``sensor_timeout`` (stroke or pressure frames
missing for sensor_timeout_s), ``sensor_range``, ``valve_driver_silent`` (no VALVE_STATUS
frame for sensor_timeout_s: drivers without power or off the bus), ``rtt_budget`` (the
master's measured round trip above the stop budget). Edge faults are reported once:
``owner_lost`` (the owning master's liveliness token disappeared, or it fell silent),
``released`` (the owner gave the machine up), ``takeover`` (a configured master took it),
``valve_driver`` (the valve drivers report they went neutral on their own), ``loop_stall`` (the
slave's own loop did not run for longer than the drivers' timeout). A joystick held off-centre
when the link comes back cannot move the machine: only a centred, enabled command clears the
latch, and commands held or stale from before the stop do not count.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.messages import Command

RUNNING, STOPPED = "running", "stopped"


@dataclass(frozen=True, slots=True)
class Transition:
    state: str  # the new state
    reasons: tuple[str, ...]


class SafetyLatch:
    def __init__(self, neutral_band: float = 0.05) -> None:
        self.neutral_band = neutral_band
        self.state = STOPPED
        self.reasons: tuple[str, ...] = ("startup",)
        self._stopped_after = -1  # a re-enable needs a command accepted after this one
        self._pending_edges: list[str] = []
        self._waiting = False  # faults gone, waiting for an enabled, centred command

    def trigger(self, reason: str) -> None:
        """An edge fault (owner lost): stops at the next ``update``."""
        self._pending_edges.append(reason)

    def update(self, active: tuple[str, ...], cmd: Command | None, cmd_number: int) -> Transition | None:
        """One cycle: ``active`` level faults, the newest applied command and its number.

        ``cmd_number`` counts the commands the slave accepted (from any master, so a new owner's
        own sequence numbers do not matter); −1 for none."""
        faults = tuple(dict.fromkeys(self._pending_edges + list(active)))
        self._pending_edges.clear()
        if self.state == RUNNING:
            if faults:
                self.state, self.reasons = STOPPED, faults
                self._stopped_after = cmd_number
                return Transition(STOPPED, faults)
            return None
        if faults:
            self._waiting = False
            new = tuple(r for r in faults if r not in self.reasons)
            if new:
                self.reasons = self.reasons + new
            return None
        if self._can_resume(cmd, cmd_number):
            self.state, self.reasons, self._waiting = RUNNING, (), False
            return Transition(RUNNING, ())
        self._waiting = True
        return None

    def _can_resume(self, cmd: Command | None, cmd_number: int) -> bool:
        return (cmd is not None and cmd_number > self._stopped_after and cmd.enable and not cmd.estop
                and all(abs(y) <= self.neutral_band for y in cmd.y_m))

    @property
    def stopped_from_running(self) -> bool:
        """Stopped by a fault after it had run (not the start's latch, which has not run yet)."""
        return self.state == STOPPED and self.reasons[:1] != ("startup",)

    @property
    def faults(self) -> tuple[str, ...]:
        """What the state reports: the latched reasons, and what it waits for once they are gone."""
        if self.state == RUNNING:
            return ()
        return self.reasons + (("awaiting re-enable at centre",) if self._waiting else ())
