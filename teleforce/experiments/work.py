"""``teleforce experiment work``: the whole machine felt, in simulated time.

One loop runs what the deployment runs on every axis: the machine, the slave's estimators and
velocity servos, and the master's reaction law on the glove and on each of swing, boom and arm
whose law is enabled, with the linkage's gravity for the measured pose taken off f_s
(``AxisLaw.gravity_n``). A scripted operator works through:

1. free motion through the workspace: swing, boom and arm each swept back and forth;
2. pressing the glove into the ground (boom down, then held down);
3. swinging into the wall (swing out, then held against it);
4. lifting without a load (boom up and down), then gripping the concrete block and lifting it.

``summary.json``: ``free_motion_max_T`` (per axis, the largest T while nothing is touched: the
sweeps and the free lift) and ``contacts``, one entry per contact with its axis, whether its T_r
reached the operator's perception threshold (``felt``), the peak |T_r| and how far f_s (gravity
taken off) rose from the phase's start.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from common.axes import ARM, AXES, BOOM, GLOVE, SWING
from common.law_config import ControlLawConfig
from master.operator_sim import OperatorConfig
from master.reaction import AxisReaction
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo
from slave.sim.machine import MachineConfig, SimulatedMachine
from slave.sim.plant import default_plant

PERIOD_S = 0.01
# swing, boom and arm's laws for the default plant, as `teleforce calibrate f-pre --axis` wrote them
AXES_CONFIG = Path(__file__).with_name("axes.toml")


@dataclass(frozen=True, slots=True)
class Segment:
    """The sticks held at ``y_m`` (per axis) for ``duration_s``, or until ``until`` says so."""

    phase: str  # free, ground, wall, lift, block
    label: str
    y_m: tuple[float, float, float, float]
    duration_s: float
    until: str = ""  # "felt:<axis>": stop early once that axis's T_r is felt


def _sweep(axis: int, amplitude: float, period_s: float) -> list[Segment]:
    """A sine sweep as steps of 0.1 s (the operator's hand, coarsely)."""
    out = []
    n = int(period_s / 0.1)
    for k in range(n):
        y = [0.0] * 4
        y[axis] = amplitude * math.sin(2.0 * math.pi * (k + 0.5) / n)
        out.append(Segment("free", f"{AXES[axis]} free motion", tuple(y), 0.1))
    return out


def _axes(**kw: float) -> tuple[float, float, float, float]:
    return tuple(kw.get(a, 0.0) for a in AXES)  # type: ignore[return-value]


def work_scenario() -> list[Segment]:
    rest = Segment("rest", "rest", _axes(), 1.0)
    segments = [rest]
    for axis in (SWING, BOOM, ARM):
        segments += _sweep(axis, 0.6, 4.0) + [rest]
    segments += [Segment("ground", "boom down to the ground", _axes(boom=-0.5), 8.0, until=f"felt:{BOOM}"),
                 Segment("ground", "pressing into the ground", _axes(boom=-0.3), 1.5),
                 Segment("rest", "boom back up", _axes(boom=0.5), 2.5), rest,
                 Segment("wall", "swing out to the wall", _axes(swing=0.5), 8.0, until=f"felt:{SWING}"),
                 Segment("wall", "pushing against the wall", _axes(swing=0.3), 1.5),
                 Segment("rest", "swing back", _axes(swing=-0.5), 2.0), rest,
                 Segment("free", "lifting, no load", _axes(boom=0.4), 2.0),
                 Segment("free", "lowering, no load", _axes(boom=-0.4), 2.0), rest,
                 Segment("grip", "closing on the block", _axes(glove=0.6), 8.0, until=f"felt:{GLOVE}"),
                 Segment("grip", "squeezing the block", _axes(glove=0.3), 1.0),
                 Segment("block", "lifting the block", _axes(glove=0.3, boom=0.4), 2.0),
                 Segment("block", "holding it up", _axes(glove=0.3), 1.0),
                 Segment("rest", "setting it down", _axes(glove=0.3, boom=-0.4), 2.0)]
    return segments


class WorkLoop:
    """Machine + slave + master on all four axes, in simulated time."""

    def __init__(self, law: ControlLawConfig, plant: MachineConfig, seed: int = 0) -> None:
        self.law = law
        self.machine = SimulatedMachine(plant, seed=seed)
        self.servos = [VelocityServo(ServoConfig()) for _ in AXES]
        self.estimators = [VelocityEstimator(EstimatorConfig()) for _ in AXES]
        self.reactions = {GLOVE: AxisReaction(law)}
        for axis in (SWING, BOOM, ARM):
            a = law.axis_law(axis)
            if a.enabled:
                self.reactions[axis] = AxisReaction(law.for_axis(axis), variable_gain=a.variable_gain)
        self.t_s = 0.0
        self.t_r = [0.0] * len(AXES)

    def cycle(self, y_m: tuple[float, ...]) -> dict:
        stroke, p_c, p_r = self.machine.sense()
        ydot = [est.update(float(y), PERIOD_S) for est, y in zip(self.estimators, stroke)]
        strokes = [float(y) for y in stroke]
        d = self.machine.cfg.linkage.finger_distance_m(strokes[GLOVE])
        row = {"t_s": round(self.t_s, 3)}
        for axis, cyl in enumerate(self.machine.cfg.cylinders):
            f_s = self.law.work_force_n(axis, cyl.geometry.driving_force_n(float(p_c[axis]), float(p_r[axis])),
                                        strokes)
            reaction = self.reactions.get(axis)
            if reaction is not None:
                s = reaction.step(self.t_s, y_m[axis], ydot[axis], f_s, d)
                self.t_r[axis], gain = s.t_r, s.gain
            else:
                self.t_r[axis], gain = 0.0, 0.0
            name = AXES[axis]
            row.update({f"{name}_y_m": y_m[axis], f"{name}_y_s_m": strokes[axis], f"{name}_ydot_mps": ydot[axis],
                        f"{name}_f_s_n": f_s, f"{name}_T": gain, f"{name}_T_r": self.t_r[axis]})
        row.update(ground_n=self.machine.ground_normal_n, payload_kg=self.machine.payload_kg)
        self.machine.command([servo.update(y, v, PERIOD_S) for servo, y, v in zip(self.servos, y_m, ydot)])
        self.machine.advance(PERIOD_S)
        self.t_s += PERIOD_S
        return row


def run_work(law: ControlLawConfig, plant: MachineConfig | None = None, seed: int = 0) -> tuple[list[dict], dict]:
    plant = plant or default_plant()
    loop = WorkLoop(law, plant, seed)
    felt_at = OperatorConfig().perception_threshold
    rows: list[dict] = []
    for k, seg in enumerate(work_scenario()):
        if seg.phase == "grip" and loop.machine.object is None:
            loop.machine.place_object(plant.concrete)
        started = loop.t_s
        while loop.t_s - started < seg.duration_s - 1e-9:
            row = loop.cycle(seg.y_m)
            row.update(segment=k, phase=seg.phase, label=seg.label)
            rows.append(row)
            if seg.until.startswith("felt:") and abs(loop.t_r[int(seg.until[5:])]) >= felt_at:
                break
    return rows, summarise(rows, law, felt_at)


CONTACTS = (("ground", "ground", BOOM), ("wall", "wall", SWING), ("block", "block", BOOM))


def summarise(rows: list[dict], law: ControlLawConfig, felt_at: float) -> dict:
    free = [r for r in rows if r["phase"] == "free"]
    out = {"free_motion_max_T": {a: round(max((r[f"{a}_T"] for r in free), default=0.0), 4) for a in AXES},
           "perception_threshold": felt_at,
           "axes_enabled": [a for i, a in enumerate(AXES) if i == GLOVE or law.axis_law(i).enabled]}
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


def write_work(out: Path, rows: list[dict], summary: dict, plots: bool = True) -> None:
    import csv

    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    with (out / "timeline.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    if plots:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axs = plt.subplots(len(AXES), 1, figsize=(10, 9), sharex=True)
        t = [r["t_s"] for r in rows]
        for ax, a in zip(axs, AXES):
            ax.plot(t, [r[f"{a}_T_r"] for r in rows], label="$T_r$")
            ax.plot(t, [r[f"{a}_f_s_n"] / 1e4 for r in rows], lw=0.8, label="$f_s$ − gravity (10 kN)")
            ax.axhline(summary["perception_threshold"], color="k", lw=0.5, ls=":")
            ax.axhline(-summary["perception_threshold"], color="k", lw=0.5, ls=":")
            ax.set_ylabel(a)
            ax.legend(loc="upper right", fontsize=7)
        axs[-1].set_xlabel("t (s)")
        fig.suptitle("The work scenario: free motion, the ground, the wall, lifting")
        fig.tight_layout()
        fig.savefig(out / "work.png", dpi=100)
        plt.close(fig)
