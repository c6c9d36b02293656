"""``teleforce experiment work``: the whole machine felt, in simulated time.

One loop runs what the deployment runs on every axis: the machine, the slave's estimators and
velocity servos, and the master's reaction law on the glove and on each of swing, boom and arm
whose law is enabled, with the linkage's gravity for the measured pose taken off f_s
(``ControlLawConfig.work_force_n``). The operator plays ``master.work_script``'s scenario, the
one the live master plays with ``--operator work``; ``summary.json`` is its ``summarise``.
"""

from __future__ import annotations

import json
from pathlib import Path

from common.axes import ARM, AXES, BOOM, GLOVE, SWING
from common.law_config import ControlLawConfig
from master.reaction import AxisReaction
from master.scenario import write_timeline
from master.work_script import WorkScript, summarise, timeline_row
from slave.sim.plant import MachineConfig, default_plant
from teleforce.loop import DEPLOYED_PERIOD_S as PERIOD_S
from teleforce.loop import SlaveSide

# swing, boom and arm's laws for the default plant, as `teleforce calibrate f-pre --axis` wrote them
AXES_CONFIG = Path(__file__).with_name("axes.toml")


class WorkLoop:
    """Machine + slave + master on all four axes, in simulated time."""

    def __init__(self, law: ControlLawConfig, plant: MachineConfig, seed: int = 0) -> None:
        self.law = law
        self.side = SlaveSide(plant, seed, PERIOD_S)
        self.machine = self.side.machine
        self.reactions = {GLOVE: AxisReaction(law)}
        for axis in (SWING, BOOM, ARM):
            a = law.axis_law(axis)
            if a.enabled:
                self.reactions[axis] = AxisReaction(law.for_axis(axis), variable_gain=a.variable_gain)
        self.t_s = 0.0
        self.t_r = [0.0] * len(AXES)

    def cycle(self, y_m: tuple[float, ...]) -> dict:
        p_c, p_r = self.side.sense()
        strokes, ydot = self.side.strokes, self.side.ydot
        d = self.machine.cfg.linkage.finger_distance_m(strokes[GLOVE])
        f_work, gains = [], []
        for axis, cyl in enumerate(self.machine.cfg.cylinders):
            f_s = self.law.work_force_n(axis, cyl.geometry.driving_force_n(float(p_c[axis]), float(p_r[axis])),
                                        strokes)
            reaction = self.reactions.get(axis)
            if reaction is not None:
                s = reaction.step(self.t_s, y_m[axis], ydot[axis], f_s, d,
                                  f_pre_shift_n=self.law.threshold_shift_n(axis, strokes))
                self.t_r[axis], gain = s.t_r, s.gain
            else:
                self.t_r[axis], gain = 0.0, 0.0
            f_work.append(f_s)
            gains.append(gain)
        row = timeline_row(self.t_s, y_m, strokes, ydot, f_work, gains, self.t_r)
        row.update(ground_n=self.machine.ground_normal_n, payload_kg=self.machine.payload_kg)
        self.side.drive(y_m)
        self.t_s += PERIOD_S
        return row


def run_work(law: ControlLawConfig, plant: MachineConfig | None = None, seed: int = 0) -> tuple[list[dict], dict]:
    plant = plant or default_plant()
    loop = WorkLoop(law, plant, seed)
    script = WorkScript()
    rows: list[dict] = []
    while not script.done:
        sticks = script.command(loop.t_s, loop.t_r)
        if script.wanted_object == "concrete" and loop.machine.object is None:
            loop.machine.place_object(plant.concrete)
        seg = script.segment
        row = loop.cycle(sticks)
        row.update(segment=script.index, phase=seg.phase, label=seg.label)
        rows.append(row)
    enabled = [a for i, a in enumerate(AXES) if i == GLOVE or law.axis_law(i).enabled]
    return rows, summarise(rows, enabled, script.cfg.perception_threshold)


def write_work(out: Path, rows: list[dict], summary: dict, plots: bool = True) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    write_timeline(out / "timeline.csv", rows, list(rows[0]))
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
