"""``teleforce bench sim``: the simulator's speed and the paper experiment's figures, this code beside
another revision's.

Each round runs, in a fresh interpreter per side (this code, then the ``--against`` revision's
source tree as ``bench cpu`` exports it), the plant alone with all four axes moving, the closed
loop on the glove, and the paper experiment under both controls on each side's default plant and
law; alternating, so both sides see the same machine in the same minutes. The figures are the
medians over the rounds and the ratios this/against; the paper experiment's figures (k_tm, the
closing and the force rise when each grasp was felt) come from the first round, seed 0, so that
a change meant to leave the physics alone can be seen to.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import tempfile
from pathlib import Path

from teleforce.bench import rates
from teleforce.bench.cpu import _check_runs_there, export_revision

SPEEDS = ("simulator_x_real_time", "closed_loop_x_real_time", "paper_x_real_time")
# the first 0.1 s of both the machine and the loop, untimed above: numba's cache loaded (or, in a
# fresh tree, the kernel compiled), the interpreter's imports done
FIRST_CALL = "warm_up_s"

# Run in the side's own tree: only what both this code and older revisions have (the bench's
# two speed functions, run_control with its summary).
SIDE = """
import json, sys, time
from common.law_config import ControlLawConfig
from teleforce.bench import _loop_speed, _machine_speed
from teleforce.experiments.paper import run_control

sim_s = float(sys.argv[1])
started = time.perf_counter()  # both sides alike: a first short run (compiled code loaded or built) untimed
_machine_speed(0.1), _loop_speed(0.1)
warm_up_s = time.perf_counter() - started
out = {"simulator_x_real_time": _machine_speed(sim_s), "closed_loop_x_real_time": _loop_speed(sim_s),
       "warm_up_s": warm_up_s}
figures, sim_total, started = {}, 0.0, time.perf_counter()
for control in ("conventional", "improved"):
    _, summary = run_control(control, ControlLawConfig())
    sim_total += summary["sim_time_s"]
    for name in ("concrete", "tyre", "foam", "foam_stepwise"):
        grasp = summary.get(name) or {}
        felt = grasp.get("felt_at") or {}
        figures[f"{control} {name}"] = {
            "k_tm": grasp.get("k_tm"),
            "closing_mm": None if felt.get("compression_m") is None else round(1e3 * felt["compression_m"], 2),
            "f_s_rise_kn": None if felt.get("f_s_rise_n") is None else round(1e-3 * felt["f_s_rise_n"], 3)}
out["paper_x_real_time"] = sim_total / (time.perf_counter() - started)
out["paper_figures"] = figures
print(json.dumps(out))
"""


def _side(code_dir: Path | None, sim_s: float) -> dict:
    ps = rates.Processes(code_dir)
    proc = subprocess.run([rates.BASE[0], "-c", SIDE, str(sim_s)], env=ps.env, cwd=ps.cwd, capture_output=True,
                          text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"the simulator bench failed in {code_dir or 'this code'}: {proc.stderr.strip()[-400:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(against: str | None = None, rounds: int = 3, sim_s: float = 60.0, progress=lambda line: None) -> dict:
    if rounds < 1 or sim_s <= 0.0:
        raise ValueError("rounds must be at least 1 and the simulated time > 0")
    with tempfile.TemporaryDirectory(prefix="teleforce-bench-") as tmp:
        old_dir, old_rev = (Path(tmp), export_revision(against, Path(tmp))) if against else (None, None)
        if old_dir is not None:
            _check_runs_there(old_dir)
        sides: dict[str, list[dict]] = {"this": [], **({"against": []} if against else {})}
        for k in range(rounds):
            for side in sides:
                progress(f"round {k + 1}/{rounds}: {'this code' if side == 'this' else old_rev[:10]}")
                sides[side].append(_side(old_dir if side == "against" else None, sim_s))
    result: dict = {"rounds": rounds, "simulated_s_per_speed_figure": sim_s,
                    "note": "medians over the rounds, each side in its own interpreter, alternating; the paper "
                            "experiment on each side's default plant and law, seed 0"}
    for side, runs in sides.items():
        result[side] = {**({"revision": old_rev} if side == "against" else {}),
                        **{key: round(statistics.median(r[key] for r in runs), 1) for key in SPEEDS},
                        FIRST_CALL: [round(r[FIRST_CALL], 3) for r in runs],
                        "paper_figures": runs[0]["paper_figures"]}
    if against:
        result["speed_ratio_this_over_against"] = {key: round(result["this"][key] / result["against"][key], 2)
                                                   for key in SPEEDS}
    return result
