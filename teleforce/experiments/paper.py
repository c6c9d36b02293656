"""The paper's grasping experiment re-run on the simulated machine (``teleforce experiment paper``).

The scenario (``master.scenario``) is played by the simulated operator on the in-process loop;
the same scripted operator runs under each control, only the reaction law differs.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

from common.law_config import ControlLawConfig
from master.operator_sim import OperatorConfig, ScriptedOperator
from master.scenario import TIMELINE_COLUMNS as COLUMNS
from master.scenario import GraspRecord, ScenarioConfig, paper_scenario, timeline_row, write_timeline
from slave.sim.machine import MachineConfig
from slave.sim.plant import default_plant
from teleforce.loop import ClosedLoop, LoopConfig

__all__ = ["COLUMNS", "run", "run_control"]


def run_control(control: str, law: ControlLawConfig, seed: int = 0, operator: OperatorConfig | None = None,
                plant: MachineConfig | None = None, scenario: ScenarioConfig | None = None) -> tuple[list[dict], dict]:
    """Run the scenario under one control; returns (timeline rows, per-grasp summary)."""
    plant = plant or default_plant()
    objects = plant.objects()
    loop = ClosedLoop(LoopConfig(law=replace(law, mode=control), seed=seed, machine=plant))
    steps = paper_scenario({name: obj.width_m for name, obj in objects.items()}, scenario)
    op = ScriptedOperator([s.gesture for s in steps], operator)
    record = GraspRecord(op.cfg.perception_threshold)
    rows: list[dict] = []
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
        r = c.reaction
        rows.append(timeline_row(control, step.object, phase, c.t_s, c.y_m, c.y_s_m, c.ydot_s_mps, c.f_s_n,
                                 c.d_m, c.D, r, step.gesture.label))
        record.add(phase, c.t_s, r.t_r, r.k_tm, r.object_class, r.d_star_m, r.f_s_star_n, c.d_m, c.D, c.f_s_n,
                   true_compression_m)
    summary = record.summary()
    summary["sim_time_s"] = round(loop.t_s, 4)
    summary["cycles"] = len(rows)
    return rows, summary


def run(out: Path, controls: list[str], law: ControlLawConfig, seed: int = 0, plot: bool = True,
        plant: MachineConfig | None = None, scenario: ScenarioConfig | None = None) -> dict:
    """Run every control, write timeline.csv, summary.json and the figures into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {}
    all_rows: list[dict] = []
    started = time.perf_counter()
    for control in controls:
        t0 = time.perf_counter()
        rows, s = run_control(control, law, seed, plant=plant, scenario=scenario)
        s["wall_time_s"] = round(time.perf_counter() - t0, 3)
        summary[control] = s
        all_rows += rows
    summary["sim_time_s"] = round(sum(summary[c]["sim_time_s"] for c in controls), 4)
    summary["cycles"] = sum(summary[c]["cycles"] for c in controls)
    summary["wall_time_s"] = round(time.perf_counter() - started, 3)
    write_timeline(out / "timeline.csv", all_rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plot:
        from teleforce.experiments.figures import paper_figure

        for control in controls:
            paper_figure([r for r in all_rows if r["control"] == control], control, law,
                         out / f"fig-{control}.png")
    return summary
