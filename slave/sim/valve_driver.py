"""The valve drivers' own fail-safe, independent of the slave process (a small state machine).

A real valve driver on the machine must do the same (see docs/protocol.md): it drives its spools
only from fresh, intact commands. The spools go neutral when VALVE_CMD frames stop for
``timeout_s`` (50 ms), when the alive counter stalls (the same counter ``stall_frames`` times in a
row: a hung sender repeating its last frame), when the CRC fails or a spool is out of range. A
hung or killed slave process therefore cannot leave a valve open.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.axes import AXES
from slave.can_codec import CanCodec, FrameError, ValveStatus

NEUTRAL = (0.0,) * len(AXES)


@dataclass(frozen=True, slots=True)
class DriverConfig:
    timeout_s: float = 0.05
    stall_frames: int = 3


class ValveDriver:
    def __init__(self, codec: CanCodec, cfg: DriverConfig | None = None) -> None:
        self.codec = codec
        self.cfg = cfg or DriverConfig()
        self.spools = NEUTRAL
        self.state = "neutral_timeout"  # no command yet
        self.rejected = 0
        self._last_valid_s: float | None = None
        self._last_alive: int | None = None
        self._repeats = 0

    def on_frame(self, now_s: float, data: bytes) -> None:
        try:
            cmd = self.codec.decode_valve_cmd(data)
        except FrameError as exc:
            self.rejected += 1
            self._neutral("neutral_crc" if exc.reason == "bad crc" else "neutral_range")
            return
        if cmd.alive == self._last_alive:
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
        self.spools = NEUTRAL
        self.state = state

    def status(self, actual: tuple[float, ...], alive: int) -> ValveStatus:
        return ValveStatus(tuple(actual), self.state, alive, self.rejected)
