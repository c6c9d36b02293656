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
from slave.servo import ServoConfig
from slave.sim.plant import MachineConfig, default_plant
from teleforce.identify.targets import load_targets, simulated
from teleforce.loop import ClosedLoop, LoopConfig

__all__ = ["COLUMNS", "PAPER_K_TM", "paper_rows", "run", "run_control"]

# The gains the paper reports for the improved run (Fig. 10(d), Section 5): the prediction, never a
# target of the identification.
PAPER_K_TM = {"concrete": 1, "tyre": 5, "foam": 25, "foam_stepwise": 22}
TARGETS = Path(__file__).resolve().parent.parent / "identify" / "paper-targets.toml"


def run_control(control: str, law: ControlLawConfig, seed: int = 0, operator: OperatorConfig | None = None,
                plant: MachineConfig | None = None, scenario: ScenarioConfig | None = None,
                servo: ServoConfig | None = None) -> tuple[list[dict], dict]:
    """Run the scenario under one control (``servo``: the slave's velocity servo, its default
    unless given); returns (timeline rows, per-grasp summary)."""
    plant = plant or default_plant()
    objects = plant.objects()
    loop = ClosedLoop(LoopConfig(law=replace(law, mode=control), seed=seed, machine=plant,
                                 servo=servo or ServoConfig()))
    steps = paper_scenario({name: obj.width_m for name, obj in objects.items()}, scenario, control)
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
    if set(controls) == {"conventional", "improved"}:
        rows = paper_rows(summary, all_rows)
        lines = ["| run | figure | paper | teleforce |", "|---|---|---:|---:|"]
        lines += [f"| {r['control']} | {r['figure']} | {r['paper']} | {r['teleforce']} |" for r in rows]
        (out / "paper.md").write_text("\n".join(lines) + "\n")
    if plot:
        from teleforce.experiments.figures import paper_figure

        for control in controls:
            paper_figure([r for r in all_rows if r["control"] == control], control, law,
                         out / f"fig-{control}.png")
    return summary


def _fmt(metric: str, value) -> str:
    if value is None:
        return "not felt"
    if metric in ("f_s_rise_n", "f_s_n"):
        return f"{value / 1e3:.2f} kN"
    if metric == "compression_m":
        return f"{value * 1e3:.1f} mm"
    return f"{value:.3g}"


def paper_rows(summary: dict, rows: list[dict]) -> list[dict]:
    """Every figure the paper reports beside this run's (both controls in ``summary``): the forces
    and closings of ``paper-targets.toml``, then the improved run's k_tm."""
    targets = load_targets(TARGETS)
    runs = {c: (summary[c], max((float(r["T"]) for r in rows if r["control"] == c and r["phase"] == "A"),
                                default=0.0)) for c in ("conventional", "improved")}
    out = [{"control": targets.control_of(t), "figure": t.name.removeprefix("improved, "),
            "paper": _fmt(t.metric, t.value), "teleforce": _fmt(t.metric, simulated(targets, t, runs))}
           for t in targets.target]
    improved = summary["improved"]
    concrete = improved["concrete"]["peak"] or {}
    out += [  # reported, and not targets: "the same as Fig. 9(c)", and D, which is each run's placement
        {"control": "improved", "figure": "concrete, completely grasped: d* - d (as conventional)", "paper": "11.0 mm",
         "teleforce": _fmt("compression_m", concrete.get("compression_m"))},
        {"control": "improved", "figure": "concrete, completely grasped: f_s - f_s* (as conventional)",
         "paper": "8.50 kN", "teleforce": _fmt("f_s_rise_n", concrete.get("f_s_rise_n"))},
        *({"control": "improved", "figure": f"{obj}, when felt: D (the run's own placement)", "paper": d,
           "teleforce": _fmt("D", (improved[obj]["felt_at"] or {}).get("D"))} for obj, d in (("tyre", "0.55"),
                                                                                               ("foam", "0.19"))),
        {"control": "improved", "figure": "free motion: T stays 0", "paper": "0",
         "teleforce": _fmt("max_T", runs["improved"][1])}]
    for obj, k in PAPER_K_TM.items():
        out.append({"control": "improved", "figure": f"{obj.replace('_', ' ')}: k_tm", "paper": str(k),
                    "teleforce": str(summary["improved"][obj]["k_tm"])})
    return out
