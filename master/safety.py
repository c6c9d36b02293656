"""The master's side of the fail-safe: what the operator's switches may send (a small latch).

* No fresh state for ``state_timeout_s`` → the reaction torque goes to zero (centring spring
  only), an alarm is raised, and enable is dropped until the operator re-enables: releases the
  enabling device and presses it again, with the state fresh.
* The e-stop input latches: once pressed, every command carries e-stop until the input is
  released and the operator re-enables.
The slave latches too (``slave.safety``) and also wants the sticks at centre before it moves.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Switches:
    enable: bool  # what the command carries
    estop: bool


class OperatorLatch:
    def __init__(self) -> None:
        self.need_reenable = True  # no state yet: the operator enables once the link is up
        self.estop_latched = False
        self._last_enable = True  # an enable already held at start is not a press: release it first
        self.events: list[tuple[str, str]] = []  # (kind, reason), drained by the node

    def update(self, enable_in: bool, estop_in: bool, state_fresh: bool) -> Switches:
        pressed = enable_in and not self._last_enable
        self._last_enable = enable_in
        if not state_fresh and not self.need_reenable:
            self.need_reenable = True
            self.events.append(("alarm", "enable dropped: state stale"))
        if estop_in and not self.estop_latched:
            self.estop_latched = True
            self.events.append(("estop", "e-stop latched"))
        if self.estop_latched and not estop_in and pressed:
            self.estop_latched = False
            self.events.append(("clear", "e-stop released and re-enabled"))
        elif self.need_reenable and state_fresh and pressed and not self.estop_latched:
            self.need_reenable = False
            self.events.append(("clear", "re-enabled"))
        return Switches(enable=enable_in and not self.need_reenable and not self.estop_latched,
                        estop=self.estop_latched)
