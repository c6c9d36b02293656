"""The operator device the master talks to: stick commands in, reaction torques out.

Real force-feedback joysticks implement the same Protocol. ``ScriptedDevice`` is the simulated
operator playing a scenario (used by the demo); ``LineDevice`` takes its sticks and switches as
text lines (a terminal operator, and what the fail-safe tests drive).
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

from common.axes import AXES, GLOVE
from master.operator_sim import OperatorConfig, ScriptedOperator
from master.scenario import Step
from master.work_script import WorkScript


@dataclass(frozen=True, slots=True)
class OperatorInput:
    y_m: tuple[float, ...]  # non-dimensional stick command per axis
    enable: bool  # deadman held
    estop: bool


@dataclass(frozen=True, slots=True)
class LinkStatus:
    """What the operator device is told each cycle, besides the torque."""

    alarm: str  # "" when the state is fresh
    need_reenable: bool  # the master dropped enable: release the enabling device and press it again
    latency_level: str  # ok, warn, guard, degrade or stop (master.latency_policy)
    estop_latched: bool
    slave_safety: str  # "running", "stopped" or "unknown"
    slave_faults: tuple[str, ...]

    @property
    def slave_awaits_centre(self) -> bool:
        return self.slave_safety == "stopped" and "awaiting re-enable at centre" in self.slave_faults


class OperatorDevice(Protocol):
    def read(self, now_s: float, d_m: float) -> OperatorInput: ...

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        """Reaction torque per axis (units of τ_0r; all zero: centring spring only) and the link's status."""
        ...

    @property
    def done(self) -> bool: ...


@runtime_checkable
class PlacesObjects(Protocol):
    """A device that says which object the simulated machine should hold (a simulated operator,
    practice mode's page); the master passes it on."""

    @property
    def wanted_object(self) -> str | None: ...


class TrainedHand:
    """What every simulated operator does between gestures, like a trained operator: wait for the
    link, re-enable after a stop (release the enabling device, press it again), hold the sticks at
    centre while the slave awaits it, and bring them back over ``RESUME_RAMP_S``, not in one step.
    Subclasses say what the sticks do (``_sticks``), what they feel (``feedback``) and which object
    the machine should hold (``wanted_object``; the demo's simulated machine places it)."""

    RELEASE_S = 0.2  # how long the simulated hand lets the enabling device go to re-enable
    # After a stop the hand brings the stick back over this time, not in one step: a stick stepped
    # from rest to 0.6 accelerates the piston so hard that f_s rises 2 kN in 20 ms, which Fig. 5
    # reads as a hard object although nothing is touched.
    RESUME_RAMP_S = 0.3

    def __init__(self) -> None:
        self._t0: float | None = None
        self._status: LinkStatus | None = None
        self._released_at: float | None = None
        self._resumed_at: float | None = None  # when the stick last came back after a hold

    @property
    def done(self) -> bool:
        raise NotImplementedError

    @property
    def wanted_object(self) -> str | None:
        return None

    def _sticks(self, t_s: float, d_m: float) -> tuple[float, ...]:
        """The sticks at ``t_s`` seconds into the script."""
        raise NotImplementedError

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        status = self._status
        zero = (0.0,) * len(AXES)
        # no state yet, or the machine another's: wait. A state late on a jittery link only takes
        # the torque away; the hand holds on, and lets go when the station drops enable.
        if status is None or status.alarm not in ("", "state stale"):
            self._resumed_at = None
            return OperatorInput(zero, enable=False, estop=False)  # wait for the link
        if status.need_reenable:
            self._resumed_at = None
            if self._released_at is None:
                self._released_at = now_s
            # let go, press; if the station has not taken it (the state stale as it was pressed), again
            pressed = int((now_s - self._released_at) / self.RELEASE_S) % 2 == 1
            return OperatorInput(zero, enable=pressed, estop=False)
        self._released_at = None
        if self._t0 is None:
            self._t0 = now_s  # the script starts once the machine can move
        if status.slave_awaits_centre:
            self._resumed_at = None
            return OperatorInput(zero, enable=True, estop=False)
        if self._resumed_at is None:
            self._resumed_at = now_s
        ramp = min(1.0, (now_s - self._resumed_at) / self.RESUME_RAMP_S)
        return OperatorInput(tuple(ramp * y for y in self._sticks(now_s - self._t0, d_m)), enable=not self.done,
                             estop=False)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        self._status = status


class ScriptedDevice(TrainedHand):
    """The simulated operator on the glove axis, playing the paper's scenario; the other sticks
    rest at centre, deadman held. ``wanted_object``: the object between the forks now."""

    def __init__(self, steps: list[Step], cfg: OperatorConfig | None = None,
                 repeat: Callable[[], list[Step]] | None = None, pause_s: tuple[float, float] = (1.0, 10.0),
                 seed: int = 0) -> None:
        """``repeat``: a fresh scenario each time one ends, after a pause drawn from ``pause_s``
        (the soak's operator works the shift through); None: the scenario runs once."""
        super().__init__()
        self.steps = steps
        self.cfg = cfg
        self.op = ScriptedOperator([s.gesture for s in steps], cfg)
        self.runs = 1
        self._repeat, self._pause_s, self._rng = repeat, pause_s, random.Random(seed)
        self._t_r = 0.0

    @property
    def step(self) -> Step:
        return self.steps[min(self.op.index, len(self.steps) - 1)]

    @property
    def done(self) -> bool:
        return self.op.done and self._repeat is None

    @property
    def wanted_object(self) -> str | None:
        return self.step.object

    def _sticks(self, t_s: float, d_m: float) -> tuple[float, ...]:
        if self.op.done and self._repeat is not None:
            self._again(t_s)
            t_s = 0.0
        y_m = [0.0] * len(AXES)
        y_m[GLOVE] = self.op.command(t_s, self._t_r, d_m)
        return tuple(y_m)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        self._t_r = t_r[GLOVE]
        self._status = status

    def _again(self, t_s: float) -> None:
        """The next run of the scenario, after a pause with the stick at centre and the glove open."""
        from master.operator_sim import Hold

        steps = self._repeat()
        pause = Step(None, Hold("A", self._rng.uniform(*self._pause_s), label="pause"))
        self.steps = [pause, *steps]
        self.op = ScriptedOperator([s.gesture for s in self.steps], self.cfg)
        self._t0 = (self._t0 or 0.0) + t_s
        self.runs += 1


class WorkDevice(TrainedHand):
    """The simulated operator on every stick, playing the work scenario (``master.work_script``)."""

    def __init__(self, script: WorkScript | None = None) -> None:
        super().__init__()
        self.script = script or WorkScript()
        self._t_r: tuple[float, ...] = (0.0,) * len(AXES)

    @property
    def done(self) -> bool:
        return self.script.done

    @property
    def wanted_object(self) -> str | None:
        return self.script.wanted_object

    def _sticks(self, t_s: float, d_m: float) -> tuple[float, ...]:
        return self.script.command(t_s, self._t_r)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        self._t_r = t_r
        self._status = status


class LineDevice:
    """Sticks and switches from text lines, one command per line, read on a thread:

    ``stick Y`` (glove axis), ``axes G S B A`` (all four), ``enable 0|1``, ``estop 0|1``,
    ``quit``. Values are the non-dimensional Y_m in [−1, 1]. Unknown lines are reported on the
    error stream and ignored.
    """

    def __init__(self, lines, errors=None) -> None:
        import sys
        import threading

        self._lock = threading.Lock()
        self._y = [0.0] * len(AXES)
        self._enable = False
        self._estop = False
        self._quit = False
        self._errors = errors or sys.stderr
        self._thread = threading.Thread(target=self._read, args=(lines,), daemon=True)
        self._thread.start()

    def _read(self, lines) -> None:
        for line in lines:
            words = line.split()
            if not words:
                continue
            try:
                self._apply(words)
            except (ValueError, IndexError) as exc:
                print(f"operator: ignored {line.strip()!r}: {exc}", file=self._errors, flush=True)
        with self._lock:
            self._quit = True

    def _apply(self, words: list[str]) -> None:
        cmd, args = words[0], words[1:]
        with self._lock:
            if cmd == "stick":
                self._y[GLOVE] = _unit(args[0])
            elif cmd == "axes":
                if len(args) != len(AXES):
                    raise ValueError(f"axes needs {len(AXES)} values")
                self._y = [_unit(a) for a in args]
            elif cmd in ("enable", "estop"):
                if args[0] not in ("0", "1"):
                    raise ValueError("expected 0 or 1")
                setattr(self, f"_{cmd}", args[0] == "1")
            elif cmd == "quit":
                self._quit = True
            else:
                raise ValueError("unknown command (stick, axes, enable, estop, quit)")

    @property
    def done(self) -> bool:
        with self._lock:
            return self._quit

    def read(self, now_s: float, d_m: float) -> OperatorInput:
        with self._lock:
            return OperatorInput(tuple(self._y), enable=self._enable, estop=self._estop)

    def feedback(self, now_s: float, t_r: tuple[float, ...], status: LinkStatus) -> None:
        pass


def _unit(text: str) -> float:
    value = float(text)
    if not -1.0 <= value <= 1.0:
        raise ValueError("stick values lie in [-1, 1]")
    return value
