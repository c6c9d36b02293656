"""The browser's sticks as the master's operator device: practice mode's gamepad or keyboard.

The page (``teleforce practice``) reads a gamepad through the Gamepad API, or the keyboard, and
posts one small JSON message per frame; ``WebSticks`` keeps the newest and is read by the master's
loop like any joystick. It is a pure state machine with the clock passed in: the HTTP server that
carries the messages lives in the display (``teleforce.tools.display``).

Safety is the enabling device's: the enable holds only while the page's input is fresh. Input
older than ``stale_s`` (the pad unplugged, the socket closed, the page gone or frozen), or an
input that says the page stopped (the tab hidden), drops the enable and centres the sticks until
the page sends a fresh one; the slave then waits for a re-enable at centre, as with real sticks.
A malformed or out-of-order message is refused, counted by reason, and changes nothing.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass

from common.axes import AXES, GLOVE
from master.operator import LinkStatus, OperatorInput

OBJECTS = ("", "concrete", "tyre", "foam")  # what practice mode may ask the simulated machine to hold


@dataclass(frozen=True, slots=True)
class WebInput:
    """One message from the page. ``y_m``: glove, swing, boom, arm, each in [−1, 1]."""

    seq: int
    y_m: tuple[float, ...]
    enable: bool
    estop: bool
    source: str  # gamepad, keyboard or script (what the page read); stopped: the page hid or left
    object: str  # the object the learner wants between the forks


class BadInput(ValueError):
    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def parse_input(body: bytes) -> WebInput:
    """The page's message, checked field by field (``BadInput`` names the field)."""
    try:
        msg = json.loads(body)
    except (ValueError, UnicodeDecodeError) as exc:
        raise BadInput("not json", str(exc)[:80]) from None
    if not isinstance(msg, dict):
        raise BadInput("not an object")
    seq = msg.get("seq")
    if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
        raise BadInput("bad seq")
    y = msg.get("y_m")
    if (not isinstance(y, list) or len(y) != len(AXES)
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and -1.0 <= v <= 1.0
                       for v in y)):
        raise BadInput("bad y_m", f"need {len(AXES)} numbers in [-1, 1]")
    for name in ("enable", "estop"):
        if not isinstance(msg.get(name), bool):
            raise BadInput(f"bad {name}")
    source, obj = msg.get("source", ""), msg.get("object", "")
    if source not in ("gamepad", "keyboard", "script", "stopped"):
        raise BadInput("bad source")
    if obj not in OBJECTS:
        raise BadInput("bad object", f"one of {', '.join(o or '(none)' for o in OBJECTS)}")
    return WebInput(seq, tuple(float(v) for v in y), msg["enable"], msg["estop"], source, obj)


class WebSticks:
    """An ``OperatorDevice`` fed by the page; see the module docstring."""

    def __init__(self, stale_s: float = 0.25, initial_object: str = "foam") -> None:
        self.stale_s = stale_s
        self._lock = threading.Lock()  # the HTTP thread writes, the master's loop reads
        self._input: WebInput | None = None
        self._at_s = -math.inf
        self._object = initial_object
        self.rejected: dict[str, int] = {}
        self.accepted = 0
        self.drops = 0  # how often fresh input went stale or stopped: the enable dropped
        self._live = False
        self.t_r: tuple[float, ...] = (0.0,) * len(AXES)
        self.status: LinkStatus | None = None

    def on_input(self, now_s: float, body: bytes) -> str | None:
        """Take a message from the page; the reason it was refused, or None."""
        try:
            msg = parse_input(body)
        except BadInput as exc:
            with self._lock:
                self.rejected[exc.reason] = self.rejected.get(exc.reason, 0) + 1
            return str(exc)
        with self._lock:
            if self._input is not None and msg.seq <= self._input.seq and msg.source != "stopped":
                self.rejected["stale seq"] = self.rejected.get("stale seq", 0) + 1
                return "stale seq"
            self._input, self._at_s = msg, now_s
            self._object = msg.object
            self.accepted += 1
        return None

    def fresh(self, now_s: float) -> WebInput | None:
        """The newest input if it still holds: recent, and not the page saying it stopped."""
        with self._lock:
            msg, at = self._input, self._at_s
        ok = msg is not None and msg.source != "stopped" and now_s - at <= self.stale_s
        if self._live and not ok:
            self.drops += 1
        self._live = ok
        return msg if ok else None

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        msg = self.fresh(now_s)
        if msg is None:
            return OperatorInput((0.0,) * len(AXES), enable=False, estop=False)
        return OperatorInput(msg.y_m, enable=msg.enable, estop=msg.estop)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        self.t_r, self.status = t_r, status

    @property
    def done(self) -> bool:
        return False

    @property
    def wanted_object(self) -> str | None:
        return self._object

    def summary(self, now_s: float) -> dict:
        with self._lock:
            msg, age = self._input, now_s - self._at_s
        status = self.status
        return {"source": msg.source if msg else "none", "age_s": age if msg else None,
                "live": self._live, "accepted": self.accepted, "rejected": dict(self.rejected), "drops": self.drops,
                "need_reenable": bool(status and status.need_reenable),
                "awaits_centre": bool(status and status.slave_awaits_centre), "alarm": status.alarm if status else "",
                "t_r_glove": self.t_r[GLOVE]}
