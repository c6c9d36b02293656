"""The identification's report: the plant written, report.json, report.md and a figure."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from common.config import ConfigError
from slave.sim.plant import load_plant, write_plant
from teleforce.identify.fit import FitResult
from teleforce.identify.params import Model, value_of


def parameter_rows(result: FitResult, prior: Model, fitted: Model) -> list[dict]:
    rows = []
    for f, x, s, ok, why in zip(result.free, result.x, result.sigma_x, result.determined, result.why):
        rows.append({"name": f.path, "group": f.group, "prior": value_of(prior, f.path), "value": value_of(fitted, f.path),
                     "factor": math.exp(x), "bounds": [f.lo, f.hi] if not f.group else None,
                     "factor_bounds": [f.lo, f.hi] if f.group else None,
                     "sigma_rel": float(s) if math.isfinite(s) else None, "determined": ok, "why": why})
    return rows


def write(out: Path, source: str, result: FitResult, prior: Model, fitted: Model, residual_rows: list[dict],
          extra: dict | None = None) -> dict:
    """Write plant.toml, report.json and report.md into ``out``; returns the report."""
    out.mkdir(parents=True, exist_ok=True)
    params = parameter_rows(result, prior, fitted)
    header = (f"# identified by `teleforce identify` from {source}\n"
              f"# free: {', '.join(p['name'] for p in params)}; see report.md\n"
              f"# the scenario's operator (not part of the plant): grasp_stick = {fitted.scenario.grasp_stick:.3f}, "
              f"improved_grasp_stick = {fitted.scenario.improved_grasp_stick:.3f}\n"
              f"# the law's velocity-error gain (not part of the plant): k_p = {fitted.law.k_p:.3f}\n"
              f"# the slave's velocity servo (not part of the plant): integral_limit = {fitted.servo.integral_limit:.3f}\n")
    write_plant(out / "plant.toml", fitted.plant, header)
    report = {"source": source, "parameters": params, "residuals": residual_rows,
              "scenario": {"grasp_stick": fitted.scenario.grasp_stick,
                           "improved_grasp_stick": fitted.scenario.improved_grasp_stick}, "law": {"k_p": fitted.law.k_p},
              "servo": {"integral_limit": fitted.servo.integral_limit},
              "cost": {"prior": 0.5 * float(result.prior_residuals @ result.prior_residuals),
                       "fit": 0.5 * float(result.residuals @ result.residuals)},
              "simulations": result.evaluations, "wall_time_s": round(result.wall_s, 1),
              "optimiser": result.message, **(extra or {})}
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "report.md").write_text(_markdown(report))
    return report


def start_of(out: Path, prior: Model) -> Model:
    """An earlier identification's result (``out`` as :func:`write` left it) as a start point: its
    plant, the operator's sticks, K_p and the servo's authority; the rest of ``prior`` as it is."""
    try:
        body = json.loads((out / "report.json").read_text())
        scenario, law, servo = body["scenario"], body["law"], body["servo"]
        return Model(load_plant(out / "plant.toml"), dataclasses.replace(prior.scenario, **scenario),
                     dataclasses.replace(prior.law, **law), dataclasses.replace(prior.servo, **servo))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"--start {out}: not the output of `teleforce identify --targets` "
                          f"(plant.toml and report.json): {e}") from e


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _markdown(r: dict) -> str:
    lines = [f"# Identification from {r['source']}", "",
             f"{r['simulations']} simulations in {r['wall_time_s']} s; cost {r['cost']['prior']:.4g} at the prior, "
             f"{r['cost']['fit']:.4g} fitted ({r['optimiser']}).", ""]
    began = r.get("start")
    if began:  # a targets fit: where its descent began (the "prior" column below)
        at = "".join(f", {k} = {v:g}" for k, v in began["at"].items())
        lines += [f"Started from {began['from']}{at}.", ""]
    lines += ["## Parameters", "",
             "| parameter | prior | fitted | factor | bounds | σ (relative) | determined |",
             "|---|---:|---:|---:|---|---:|---|"]
    for p in r["parameters"]:
        b = p["bounds"] or p["factor_bounds"]
        bounds = f"[{b[0]:.3g}, {b[1]:.3g}]" + (" (factor)" if p["group"] else "")
        sigma = "∞" if p["sigma_rel"] is None else f"{100 * p['sigma_rel']:.1f} %"
        det = "yes" if p["determined"] else f"**no**: {p['why']}"
        lines.append(f"| `{p['name']}` | {_fmt(p['prior'])} | {_fmt(p['value'])} | {p['factor']:.3f} | {bounds} | "
                     f"{sigma} | {det} |")
    lines += ["", "## Residuals", ""]
    keys = [k for k in r["residuals"][0] if k != "label"] if r["residuals"] else []
    lines += ["| | " + " | ".join(keys) + " |", "|---|" + "---:|" * len(keys)]
    for row in r["residuals"]:
        cells = []
        for k in keys:
            v = row[k]
            cells.append(("**no**" if v is False else _fmt(v)) if isinstance(v, bool) else _fmt(v))
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    bad = [row["label"] for row in r["residuals"] if row.get("within") is False]
    lines += ["", (f"**Outside tolerance ({len(bad)}):** " + "; ".join(bad)) if bad else "Every residual is within its tolerance.",
              ""]
    return "\n".join(lines)
