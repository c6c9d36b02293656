"""``teleforce identify``: prior → fit → plant file, report and figure."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from common.config import ConfigError
from master.scenario import ScenarioConfig
from slave.sim.plant import PAPER_PRIOR, load_plant, plant_or_default
from teleforce.identify import recording as rec
from teleforce.identify import report
from teleforce.identify.fit import fit
from teleforce.identify.params import Model, apply, resolve, with_values
from teleforce.identify.objective import TargetsObjective, run_scenario
from teleforce.identify.targets import load_targets, simulated

RECORDING_FREE = ("glove.valve_k", "glove.friction")


def _free(model: Model, names) -> list:
    names = list(names)
    if not names:
        raise ConfigError("no parameters to fit: give --free NAME,... (or a targets file's free list)")
    if len(set(names)) != len(names):
        raise ConfigError(f"--free names a parameter twice: {', '.join(names)}")
    return [resolve(model, n) for n in names]


def from_targets(path: Path, out: Path, prior_path: Path | None, free_names, workers: int | None,
                 max_iterations: int, progress: Callable[[str], None], starts: int = 0,
                 start: Path | None = None, start_values: dict[str, float] | None = None) -> dict:
    """Fit to a targets file from the prior (``prior_path``'s plant, the file's operator, law and
    servo), or from an earlier identification (``start``); ``start_values`` sets paths apart."""
    targets = load_targets(path)
    prior = Model(load_plant(prior_path or PAPER_PRIOR), targets.scenario, targets.law, targets.servo)
    if start is not None:
        if prior_path is not None:
            raise ConfigError("--start takes the plant from the earlier identification: give it or --plant, not both")
        prior = report.start_of(start, prior)
    prior = with_values(prior, start_values or {})
    free = _free(prior, free_names or targets.free)
    result = fit(TargetsObjective(targets, prior, tuple(free)), free, noise_residuals=False, workers=workers,
                 max_iterations=max_iterations, progress=progress, starts=starts)
    fitted = apply(prior, free, list(result.factors))
    runs = run_scenario(targets, fitted.plant, fitted.scenario, fitted.law, fitted.servo)
    prior_runs = run_scenario(targets, prior.plant, prior.scenario, prior.law, prior.servo)
    rows = []
    for t, r in zip(targets.target, result.residuals):
        sim = simulated(targets, t, runs)
        rows.append({"label": t.name, "control": targets.control_of(t), "target": t.value,
                     "prior": simulated(targets, t, prior_runs),
                     "simulated": sim, "tolerance": t.scale,
                     "residual": float(r), "within": bool(sim is not None and abs(r) <= 1.0 + 1e-9)})
    began = {"from": str(start or prior_path or PAPER_PRIOR), "at": dict(start_values or {})}
    body = report.write(out, str(path), result, prior, fitted, rows,
                        {"controls": list(targets.controls), "start": began})
    _target_figure(out / "fit.png", rows)
    return body


def from_recordings(paths: list[Path], out: Path, prior_path: Path | None, free_names, workers: int | None,
                    max_iterations: int, progress: Callable[[str], None], starts: int = 0) -> dict:
    prior = Model(plant_or_default(prior_path), ScenarioConfig())
    free = _free(prior, free_names or RECORDING_FREE)
    others = [f.path for f in free if prior.root(f.path)[0] != "plant"]
    if others:  # the replay drives the valves with the recorded commands: no operator, law or servo in it
        raise ConfigError(f"--from replays the recorded valve commands, so only the plant's parameters can be "
                          f"fitted from it, not {', '.join(others)} (those need --targets)")
    recordings = tuple(rec.load_recording(p) for p in paths)
    for r in recordings:
        if not r.segments():
            raise ConfigError(f"{r.source}: no stretch of the run with the machine running to compare")
    objective = rec.RecordingObjective(recordings, prior, tuple(free))
    result = fit(objective, free, noise_residuals=True, workers=workers, max_iterations=max_iterations,
                 progress=progress, starts=starts)
    fitted = apply(prior, free, list(result.factors))
    rows, first = [], {}  # first: the first recording's replays, for the figure
    for r in recordings:
        for label, plant in (("prior", prior.plant), ("fitted", fitted.plant)):
            idx, ys, fs = replayed = rec.replay(plant, r)
            if r is recordings[0]:
                first[label] = replayed
            rows.append({"label": f"{Path(r.source).name} ({label})", "samples": len(idx),
                         "stroke_rms_m": float(np.sqrt(np.mean((ys - r.y_m[idx]) ** 2))),
                         "f_s_rms_n": float(np.sqrt(np.mean((fs - r.f_s_n[idx]) ** 2))),
                         "f_s_max_abs_n": float(np.max(np.abs(fs - r.f_s_n[idx])))})
    body = report.write(out, ", ".join(str(p) for p in paths), result, prior, fitted, rows,
                        {"segment_s": rec.SEGMENT_S})
    _recording_figure(out / "fit.png", recordings[0], first)
    return body


def _target_figure(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 0.45 * len(rows) + 1.5))
    for i, r in enumerate(rows):
        scale = abs(r["target"]) or r["tolerance"]
        lo, hi = (r["target"] - r["tolerance"]) / scale, (r["target"] + r["tolerance"]) / scale
        ax.plot([lo, hi], [i, i], color="0.8", lw=8, solid_capstyle="butt")
        ax.plot(r["target"] / scale, i, "k|", ms=14, label="reported" if i == 0 else None)
        if r["prior"] is not None:
            ax.plot(r["prior"] / scale, i, "o", mfc="none", color="tab:gray", label="prior" if i == 0 else None)
        if r["simulated"] is not None:
            ax.plot(r["simulated"] / scale, i, "o", color="tab:red" if not r["within"] else "tab:blue",
                    label="identified" if i == 0 else None)
    ax.set_yticks(range(len(rows)), [r["label"] for r in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("value / reported value (grey band: tolerance)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _recording_figure(path: Path, r: rec.Recording, replays: dict) -> None:
    """Measured against simulated: ``replays`` maps prior and fitted to (indices, stroke, f_s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t0 = r.t_s[0]
    a1.plot(r.t_s - t0, r.y_m, "k", lw=1, label="measured")
    a2.plot(r.t_s - t0, r.f_s_n / 1e3, "k", lw=1, label="measured")
    for key, name, style in (("prior", "prior", ":"), ("fitted", "identified", "-")):
        idx, ys, fs = replays[key]
        a1.plot(r.t_s[idx] - t0, ys, style, lw=0.8, label=name)
        a2.plot(r.t_s[idx] - t0, fs / 1e3, style, lw=0.8, label=name)
    a1.set_ylabel("glove stroke y_s (m)")
    a2.set_ylabel("driving force f_s (kN)")
    a2.set_xlabel(f"time (s); replayed in segments of {rec.SEGMENT_S:g} s from the measured state")
    a1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
