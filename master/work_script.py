"""The work scenario: a scripted operator on every stick, and what its run shows.

The same script runs offline (``teleforce experiment work``) and live (``teleforce master
--operator work``, ``teleforce demo --scenario work``). The operator works through:

1. free motion through the workspace: swing, boom and arm each swept back and forth;
2. pressing the glove into the ground (boom down, then held down);
3. swinging into the wall (swing out, then held against it);
4. lifting without a load (boom up and down), then gripping the concrete block and lifting it.

The sticks move at the hand's speed (``OperatorConfig.max_rate_per_s``, as the paper scenario's
operator moves them), never in steps: a stepped stick accelerates the machine so hard that its
inertia reads as force.

``summarise``: ``free_motion_max_T`` (per axis, the largest T while nothing is touched: the
sweeps and the free lift) and ``contacts``, one entry per contact with its axis, whether its T_r
reached the operator's perception threshold (``felt``), the peak |T_r| and how far f_s (gravity
taken off) rose from the phase's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.axes import ARM, AXES, BOOM, GLOVE, SWING
from master.operator_sim import OperatorConfig, hand_move

Sticks = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Segment:
    """The sticks moved to ``y_m`` (per axis) and held there for ``duration_s``, or until
    ``until_felt`` (an axis) feels its reaction."""

    phase: str  # rest, free, ground, wall, grip, block
    label: str
    y_m: Sticks
    duration_s: float
    until_felt: int | None = None


def _axes(**kw: float) -> Sticks:
    return tuple(kw.get(a, 0.0) for a in AXES)  # type: ignore[return-value]


def _sweep(axis: int, amplitude: float, period_s: float) -> list[Segment]:
    """A sine sweep as targets 0.1 s apart (the hand's rate limit smooths them)."""
    n = int(period_s / 0.1)
    return [Segment("free", f"{AXES[axis]} free motion",
                    _axes(**{AXES[axis]: amplitude * math.sin(2.0 * math.pi * (k + 0.5) / n)}), 0.1)
            for k in range(n)]


def work_scenario() -> list[Segment]:
    rest = Segment("rest", "rest", _axes(), 1.0)
    segments = [rest]
    for axis in (SWING, BOOM, ARM):
        segments += _sweep(axis, 0.6, 4.0) + [rest]
    return segments + [
        Segment("ground", "boom down to the ground", _axes(boom=-0.5), 8.0, until_felt=BOOM),
        Segment("ground", "pressing into the ground", _axes(boom=-0.3), 1.5),
        Segment("rest", "boom back up", _axes(boom=0.5), 2.5), rest,
        Segment("wall", "swing out to the wall", _axes(swing=0.5), 8.0, until_felt=SWING),
        Segment("wall", "pushing against the wall", _axes(swing=0.3), 1.5),
        Segment("rest", "swing back", _axes(swing=-0.5), 2.0), rest,
        Segment("free", "lifting, no load", _axes(boom=0.4), 2.0),
        Segment("free", "lowering, no load", _axes(boom=-0.4), 2.0), rest,
        Segment("grip", "closing on the block", _axes(glove=0.6), 8.0, until_felt=GLOVE),
        Segment("grip", "squeezing the block", _axes(glove=0.3), 1.0),
        Segment("block", "lifting the block", _axes(glove=0.3, boom=0.4), 2.0),
        Segment("block", "holding it up", _axes(glove=0.3), 1.0),
        Segment("rest", "setting it down", _axes(glove=0.3, boom=-0.4), 2.0)]


class WorkScript:
    """Plays the segments: ``command`` once per cycle with the time and each axis's T_r.

    A segment that lasts until its axis is felt ends once |T_r| has stayed at the perception
    threshold for ``FELT_FOR_S``: the hand answers a push, not a blip of a few cycles."""

    FELT_FOR_S = 0.05

    def __init__(self, segments: list[Segment] | None = None, cfg: OperatorConfig | None = None) -> None:
        self.segments = segments if segments is not None else work_scenario()
        self.cfg = cfg or OperatorConfig()
        self.index = 0
        self.sticks: Sticks = _axes()
        self._first_grip = next((k for k, s in enumerate(self.segments) if s.phase == "grip"), len(self.segments))
        self._started_s: float | None = None
        self._felt_since_s: float | None = None
        self._t_s: float | None = None

    @property
    def done(self) -> bool:
        return self.index >= len(self.segments)

    @property
    def segment(self) -> Segment:
        return self.segments[min(self.index, len(self.segments) - 1)]

    @property
    def wanted_object(self) -> str | None:
        """The concrete block between the forks from the grip on (the machine places it)."""
        return "concrete" if self.index >= self._first_grip else None

    def command(self, t_s: float, t_r: tuple[float, ...]) -> Sticks:
        dt = 0.0 if self._t_s is None else t_s - self._t_s
        self._t_s = t_s
        while not self.done:
            seg = self.segments[self.index]
            if self._started_s is None:
                self._started_s, self._felt_since_s = t_s, None
            if seg.until_felt is not None and abs(t_r[seg.until_felt]) >= self.cfg.perception_threshold:
                self._felt_since_s = t_s if self._felt_since_s is None else self._felt_since_s
            else:
                self._felt_since_s = None
            felt = self._felt_since_s is not None and t_s - self._felt_since_s >= self.FELT_FOR_S - 1e-9
            if t_s - self._started_s < seg.duration_s - 1e-9 and not felt:
                break
            self.index += 1
            self._started_s = None
        target = _axes() if self.done else self.segments[self.index].y_m
        self.sticks = tuple(hand_move(y, goal, dt, self.cfg) for y, goal in zip(self.sticks, target))  # type: ignore[assignment]
        return self.sticks


def timeline_row(t_s: float, sticks, strokes, ydot, f_s_work, gains, t_r) -> dict:
    """One cycle of the work timeline: per axis the stick, stroke, velocity, f_s with gravity
    taken off, T and T_r (offline from the loop, live from the master's state)."""
    row = {"t_s": round(t_s, 3)}
    for k, a in enumerate(AXES):
        row.update({f"{a}_y_m": sticks[k], f"{a}_y_s_m": strokes[k], f"{a}_ydot_mps": ydot[k],
                    f"{a}_f_s_n": f_s_work[k], f"{a}_T": gains[k], f"{a}_T_r": t_r[k]})
    return row


CONTACTS = (("ground", "ground", BOOM), ("wall", "wall", SWING), ("block", "block", BOOM))


def summarise(rows: list[dict], enabled: list[str], felt_at: float) -> dict:
    """The run's figures from its timeline rows (``{axis}_T``, ``{axis}_T_r``, ``{axis}_f_s_n``,
    ``phase``), ``enabled`` the axes whose law runs."""
    free = [r for r in rows if r["phase"] == "free"]
    out = {"free_motion_max_T": {a: round(max((r[f"{a}_T"] for r in free), default=0.0), 4) for a in AXES},
           "perception_threshold": felt_at, "axes_enabled": enabled}
    contacts = []
    for name, phase, axis in CONTACTS:
        seg = [r for r in rows if r["phase"] == phase]
        if not seg:
            continue
        a = AXES[axis]
        peak = max(abs(r[f"{a}_T_r"]) for r in seg)
        rise = max(abs(r[f"{a}_f_s_n"] - seg[0][f"{a}_f_s_n"]) for r in seg)
        contacts.append({"name": name, "axis": a, "felt": peak >= felt_at, "t_r_peak": round(peak, 4),
                         "f_s_rise_n": round(rise, 1)})
    out["contacts"] = contacts
    return out
