"""The paper's grasping experiment re-run on the simulated machine (``teleforce experiment paper``).

Scenario, as in the paper's Figs. 9 and 10: A, the stick moved in free space; B, the glove
closing on the first object; C1–C3, the concrete block, the tyre and the foam grasped slowly in
turn until the operator feels the reaction, then released (the next object is put between the
open forks); C4, a stepwise squeeze of the foam until the largest reaction is felt; D, release.
The same scripted operator runs under each control; only the reaction law differs.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

from master.law_config import ControlLawConfig
from master.operator_sim import (FreeMotion, GraspUntilFelt, Gesture, Hold, MoveTo, OperatorConfig,
                                 ScriptedOperator, StepwiseSqueeze)
from slave.sim.objects import GraspObject, paper_objects
from teleforce.loop import ClosedLoop, Cycle, LoopConfig

COLUMNS = ("control", "object", "phase", "t_s", "Y_m", "y_s_m", "ydot_s_mps", "f_s_n", "f_pre_n", "T",
           "T_r", "k_tm", "d_m", "D", "object_class")
GRASPS = {"C1": "concrete", "C2": "tyre", "C3": "foam", "C4": "foam_stepwise"}


@dataclass(frozen=True, slots=True)
class Step:
    object: str | None  # what lies between the forks during this gesture
    gesture: Gesture


def scenario(objects: dict[str, GraspObject]) -> list[Step]:
    """The experiment's script: object placements and the operator's gestures."""
    open_d = 0.70  # fully open enough to swap objects
    steps: list[Step] = [  # free motion about mid stroke, clear of the end stops
        Step(None, MoveTo("A", 0.6, 0.5, label="to mid stroke")),
        Step(None, FreeMotion("A")),
        Step(None, MoveTo("A", -0.6, open_d, label="open")),
        Step(None, Hold("A", 0.5)),
    ]
    for phase, name in (("C1", "concrete"), ("C2", "tyre"), ("C3", "foam")):
        approach = objects[name].width_m + 0.04
        close_phase = "B" if phase == "C1" else phase
        steps += [
            Step(name, MoveTo(close_phase, 0.6, approach, label="close on the object")),
            Step(name, GraspUntilFelt(phase)),
            Step(name, Hold(phase, 0.5)),
            Step(name, MoveTo(phase, -0.6, open_d, label="release")),
            Step(name, Hold(phase, 0.3)),
        ]
    foam = objects["foam"]
    steps += [
        Step("foam", MoveTo("C4", 0.6, foam.width_m + 0.04, label="close on the object")),
        Step("foam", StepwiseSqueeze("C4")),
        Step("foam", MoveTo("D", -0.6, open_d, label="release")),
        Step("foam", Hold("D", 0.5)),
    ]
    return steps


def run_control(control: str, law: ControlLawConfig, seed: int = 0,
                operator: OperatorConfig | None = None) -> tuple[list[dict], dict]:
    """Run the scenario under one control; returns (timeline rows, per-grasp summary)."""
    objects = paper_objects()
    loop = ClosedLoop(LoopConfig(law=replace(law, mode=control), seed=seed))
    steps = scenario(objects)
    op = ScriptedOperator([s.gesture for s in steps], operator)
    rows: list[dict] = []
    felt: dict[str, dict] = {}
    classes: dict[str, tuple[int, str]] = {}
    placed: str | None = None
    while not op.done:
        step = steps[op.index]
        if step.object != placed:
            loop.machine.place_object(objects[step.object] if step.object else None)
            placed = step.object
        sensed = loop.sense()
        y_m = op.command(loop.t_s, loop.last_t_r, sensed[3])
        if op.done:
            break
        step = steps[op.index]
        phase = step.gesture.phase
        true_compression_m = loop.machine.object_compression_m()  # the sensed state's truth
        c = loop.step(y_m, sensed)
        rows.append(_row(control, step.object, phase, c))
        grasp = GRASPS.get(phase)
        r = c.reaction
        if grasp and r.object_class.value != "none":
            classes[grasp] = (r.k_tm, r.object_class.value)
        if grasp and grasp not in felt and abs(r.t_r) >= op.cfg.perception_threshold:
            felt[grasp] = {"t_s": round(c.t_s, 4), "compression_m": r.d_star_m - c.d_m, "D": c.D,
                           "f_s_n": c.f_s_n, "f_s_rise_n": c.f_s_n - r.f_s_star_n,
                           "object_compression_m": true_compression_m}
    summary = {}
    for grasp in GRASPS.values():
        k_tm, cls = classes.get(grasp, (1, "none"))
        summary[grasp] = {"felt_at": felt.get(grasp), "k_tm": k_tm, "class": cls}
    summary["sim_time_s"] = round(loop.t_s, 4)
    summary["cycles"] = len(rows)
    return rows, summary


def _row(control: str, obj: str | None, phase: str, c: Cycle) -> dict:
    r = c.reaction
    return {"control": control, "object": obj or "none", "phase": phase, "t_s": round(c.t_s, 4),
            "Y_m": c.y_m, "y_s_m": c.y_s_m, "ydot_s_mps": c.ydot_s_mps, "f_s_n": c.f_s_n,
            "f_pre_n": r.f_pre_n, "T": r.gain, "T_r": r.t_r, "k_tm": r.k_tm, "d_m": c.d_m, "D": c.D,
            "object_class": r.object_class.value}


def run(out: Path, controls: list[str], law: ControlLawConfig, seed: int = 0,
        plot: bool = True) -> dict:
    """Run every control, write timeline.csv, summary.json and the figures into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {}
    all_rows: list[dict] = []
    started = time.perf_counter()
    for control in controls:
        t0 = time.perf_counter()
        rows, s = run_control(control, law, seed)
        s["wall_time_s"] = round(time.perf_counter() - t0, 3)
        summary[control] = s
        all_rows += rows
    summary["sim_time_s"] = round(sum(summary[c]["sim_time_s"] for c in controls), 4)
    summary["cycles"] = sum(summary[c]["cycles"] for c in controls)
    summary["wall_time_s"] = round(time.perf_counter() - started, 3)
    with (out / "timeline.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for row in all_rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plot:
        from teleforce.experiments.figures import paper_figure

        for control in controls:
            paper_figure([r for r in all_rows if r["control"] == control], control, law,
                         out / f"fig-{control}.png")
    return summary
