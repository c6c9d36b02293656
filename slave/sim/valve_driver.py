"""The valve drivers' own fail-safe, independent of the slave process (a small state machine).

A real valve driver on the machine must do the same (see docs/protocol.md): it drives its spools
only from fresh, intact commands. The spools go neutral when its command frames stop for
``timeout_s`` (the machine profile's ``driver_timeout_s``, 50 ms in teleforce's own), when the
alive counter stalls (the same counter ``stall_frames`` times in a row: a hung sender repeating
its last frame; where the frame has a counter), when the CRC fails or a spool is out of range. A
hung or killed slave process therefore cannot leave a valve open. One driver reads one command
frame, however many spools it carries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from slave.can_codec import FrameError, ValveCommand


@dataclass(frozen=True, slots=True)
class DriverConfig:
    timeout_s: float = 0.05
    stall_frames: int = 3


class DriverStates:
    """What a machine's valve drivers report as a whole, from ``states`` (each axis's driver state)."""

    states: list[str]

    @property
    def active(self) -> bool:
        return all(s == "active" for s in self.states)

    @property
    def state(self) -> str:
        """The first driver state that is not active ("active" when all are)."""
        return next((s for s in self.states if s != "active"), "active")


class ValveDriver:
    """``decode``: the command frame's bytes to its spools and alive counter (FrameError if bad)."""

    def __init__(self, decode: Callable[[bytes], ValveCommand], n_spools: int,
                 cfg: DriverConfig | None = None) -> None:
        self._decode = decode
        self.cfg = cfg or DriverConfig()
        self.neutral = (0.0,) * n_spools
        self.spools = self.neutral
        self.state = "neutral_timeout"  # no command yet
        self.rejected = 0
        self._last_valid_s: float | None = None
        self._last_alive: int | None = None
        self._repeats = 0

    def on_frame(self, now_s: float, data: bytes) -> None:
        try:
            cmd = self._decode(data)
        except FrameError as exc:
            self.rejected += 1
            self._neutral("neutral_crc" if exc.reason == "bad crc" else "neutral_range")
            return
        if cmd.alive is not None and cmd.alive == self._last_alive:
            self._repeats += 1
            if self._repeats >= self.cfg.stall_frames - 1:
                self._neutral("neutral_alive")
                return
        else:
            self._repeats = 0
        self._last_alive = cmd.alive
        if self.state == "neutral_alive" and self._repeats:
            return  # still stalled
        self._last_valid_s = now_s
        self.spools = cmd.spools
        self.state = "active"

    def tick(self, now_s: float) -> tuple[float, ...]:
        """The spools to drive now (neutral once commands are older than the timeout)."""
        if self.state == "active" and (self._last_valid_s is None or now_s - self._last_valid_s > self.cfg.timeout_s):
            self._neutral("neutral_timeout")
        return self.spools

    def _neutral(self, state: str) -> None:
        self.spools = self.neutral
        self.state = state
