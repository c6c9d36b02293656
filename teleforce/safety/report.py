"""``teleforce safety-report``: the traceability table regenerated from this run's evidence.

It runs what produces the figures — the fault campaign at a chosen number of trials, the tests
the table names (JUnit XML, with the figures tests record), the paper's experiment and a short
simulated latency sweep — and writes ``safety.md`` and ``safety.json``: per safety function its
requirement, standard, stop category, bound, implementation, tests with their outcomes, and the
figures measured here. A function is marked *implemented* only when every test it names passed
in this run and every figure it names was measured and met its bound; otherwise the row says
what is missing. ``--docs FILE`` also replaces the table between the markers in that document.
"""

from __future__ import annotations

import json
import platform
import statistics
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from teleforce.safety.case import FUNCTIONS, HAZARDS, SafetyFunction

BEGIN, END = "<!-- safety-report:begin -->", "<!-- safety-report:end -->"
STATION_BOUND_MS = 150.0  # the master's 100 ms state timeout and its cycles


@dataclass(frozen=True, slots=True)
class Figure:
    text: str
    ok: bool


@dataclass(frozen=True, slots=True)
class TestOutcome:
    outcome: str  # passed, failed, skipped (or xfailed), missing
    properties: dict


def test_ids() -> list[str]:
    return sorted({t for f in FUNCTIONS for t in f.tests})


def _case_key(test_id: str) -> tuple[str, str]:
    """JUnit's (classname, name without parameters) for a pytest node id."""
    path, *parts = test_id.split("::")
    module = path.removesuffix(".py").replace("/", ".")
    return ".".join([module, *parts[:-1]]), parts[-1]


def read_junit(path: Path) -> dict[str, TestOutcome]:
    """Outcome per referenced test (all its parametrised cases must pass) and the properties recorded."""
    cases: dict[tuple[str, str], list[tuple[str, dict]]] = {}
    for case in ET.parse(path).getroot().iter("testcase"):
        outcome = "passed"
        if case.find("failure") is not None or case.find("error") is not None:
            outcome = "failed"
        elif case.find("skipped") is not None:
            outcome = "skipped"
        props = {p.get("name"): p.get("value") for p in case.iter("property")}
        key = (case.get("classname", ""), case.get("name", "").split("[")[0])
        cases.setdefault(key, []).append((outcome, props))
    out = {}
    for tid in test_ids():
        found = cases.get(_case_key(tid), [])
        if not found:
            out[tid] = TestOutcome("missing", {})
            continue
        worst = next((o for o in ("failed", "skipped") if any(c[0] == o for c in found)), "passed")
        merged: dict = {}
        for _, props in found:
            merged.update(props)
        out[tid] = TestOutcome(worst, merged)
    return out


def run_tests(junit: Path, log: Path) -> dict[str, TestOutcome]:
    with log.open("w") as fh:
        # --long: the table names tests of both tiers (CONTRIBUTING.md); a deselected one would be "missing".
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "junit_family=xunit1",
                        "--long", f"--junitxml={junit}",
                        *test_ids()], stdout=fh, stderr=subprocess.STDOUT)
    return read_junit(junit) if junit.exists() else {t: TestOutcome("missing", {}) for t in test_ids()}


def campaign_figures(body: dict) -> dict[str, Figure]:
    figs: dict[str, Figure] = {}
    latched = total = 0
    station: list[float] = []  # the station's enable drop when the slave died or froze
    for name, r in body["faults"].items():
        if r["bound_ms"] is None:
            n = r["trials"]
            figs[f"campaign:{name}"] = Figure(f"{name}: no valve followed it in {n}/{n} trials" if r["passed"] else
                                              f"{name}: FAILED ({'; '.join(r['notes']) or 'a valve moved'})", r["passed"])
            continue
        n = len(r["times_ms"])
        figs[f"campaign:{name}"] = Figure(
            f"{name}: neutral in median {r['median_ms']} ms, max {r['max_ms']} ms over {n} trials "
            f"(bound {r['bound_ms']:.0f} ms)" + ("" if r["passed"] else " FAILED"), r["passed"])
        latched += r["latched_trials"]
        total += len(r["times_ms"])
        station += r.get("station_stale_ms", {}).get("times_ms", [])
    figs["campaign:latched"] = Figure(f"stopped until re-enabled at centre in {latched}/{total} timed trials",
                                      total > 0 and latched == total)
    if station:
        figs["campaign:station"] = Figure(
            f"enable dropped {statistics.median(station):.1f} ms (median), max {max(station):.1f} ms after the slave "
            f"died or froze, over {len(station)} trials (bound {STATION_BOUND_MS:.0f} ms)",
            max(station) <= STATION_BOUND_MS)
    return figs


def test_figures(outcomes: dict[str, TestOutcome]) -> dict[str, Figure]:
    figs = {}
    for tid, o in outcomes.items():
        p = o.properties
        if "median_ms" in p:
            ok = o.outcome == "passed" and float(p["max_ms"]) <= float(p["bound_ms"])
            figs[f"test:{tid}"] = Figure(f"{p['what']}: median {p['median_ms']} ms, max {p['max_ms']} ms over "
                                         f"{p['trials']} trials (bound {float(p['bound_ms']):.0f} ms)", ok)
        elif "commands_put" in p:
            figs[f"test:{tid}"] = Figure(f"{p['commands_put']} enabled commands put by a peer of another role, "
                                         f"{p['valve_frames']} valve frames meanwhile, all neutral",
                                         o.outcome == "passed" and p["moved"] == "0")
    return figs


def paper_figure(seed: int = 0) -> Figure:
    from common.law_config import ControlLawConfig
    from teleforce.experiments.paper import run_control

    felt = {}
    for control in ("conventional", "improved"):
        _, summary = run_control(control, ControlLawConfig(), seed)
        felt[control] = summary["foam"]["felt_at"]
    if not all(felt.values()):
        return Figure("the foam was not felt in one of the runs", False)
    conv, impr = (felt[c]["object_compression_m"] * 1e3 for c in ("conventional", "improved"))
    closing_mm = felt["improved"]["compression_m"] * 1e3
    d_t_mm = ControlLawConfig().d_t_m * 1e3
    return Figure(f"foam felt {closing_mm:.1f} mm into the grasp (d_t {d_t_mm:.0f} mm), compressed {impr:.1f} mm "
                  f"when felt, improved, against {conv:.1f} mm conventional (offline, seed {seed})",
                  abs(closing_mm - d_t_mm) <= 0.25 * d_t_mm and impr < 0.5 * conv)


def latency_figure(trials: int) -> Figure:
    """The foam's deepest compression in its grasp over a 300 ms round trip, felt or not: what was crushed."""
    from common.law_config import ControlLawConfig
    from teleforce.experiments.latency_sim import Condition, run_condition

    peak = {}
    for control in ("improved", "guarded"):
        peak[control] = statistics.mean(
            run_condition(Condition(control, 300.0, trial=k, rtt_budget_ms=2000.0), ControlLawConfig())
            ["foam_peak_compression_m"] for k in range(trials)) * 100.0
    return Figure(f"300 ms round trip, simulated, {trials} trials: the foam's deepest compression in its grasp "
                  f"{peak['improved']:.1f} cm improved, {peak['guarded']:.1f} cm guarded", peak["guarded"] < peak["improved"])


def _outcome(outcomes: dict[str, TestOutcome], test_id: str) -> str:
    return outcomes[test_id].outcome if test_id in outcomes else "missing"


def status(f: SafetyFunction, outcomes: dict[str, TestOutcome], figures: dict[str, Figure]) -> tuple[bool, str]:
    missing = [f"test {t.split('::')[-1]} {_outcome(outcomes, t)}" for t in f.tests
               if _outcome(outcomes, t) != "passed"]
    for key in f.figures:
        fig = figures.get(key)
        if fig is None:
            missing.append(f"figure {key} not measured")
        elif not fig.ok:
            missing.append(f"figure {key} outside its bound")
    return (not missing and bool(f.tests) and bool(f.figures)), "; ".join(missing)


def render(outcomes: dict[str, TestOutcome], figures: dict[str, Figure], host: str, when: str) -> tuple[str, list]:
    rows, lines = [], [
        f"Generated by `teleforce safety-report` on {host}, {when}. A function is *implemented* only when "
        "every test it names passed in this run and every figure it names was measured and met its bound.", "",
        "| id | safety function | hazards | requirement | standard (principle or clause) | stop category | bound | "
        "implemented in | tests (this run) | figures (this run) | reproduce | status |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in FUNCTIONS:
        ok, why = status(f, outcomes, figures)
        tests = "<br>".join(f"`{t.split('::', 1)[1]}` ({_outcome(outcomes, t)})" for t in f.tests)
        figs = "<br>".join(figures[k].text if k in figures else f"{k}: not measured" for k in f.figures)
        impl = "<br>".join(f"`{i}`" for i in f.implemented_in)
        verdict = "implemented" if ok else f"**not shown**: {why}"
        lines.append(f"| {f.id} | {f.name} | {', '.join(f.hazards)} | {f.requirement} | {f.standard} | {f.stop_category} | "
                     f"{f.bound} | {impl} | {tests} | {figs} | `{f.reproduce}` | {verdict} |")
        rows.append({"id": f.id, "name": f.name, "hazards": list(f.hazards), "implemented": ok, "missing": why,
                     "tests": {t: _outcome(outcomes, t) for t in f.tests},
                     "figures": {k: (figures[k].text if k in figures else None) for k in f.figures}})
    return "\n".join(lines) + "\n", rows


def update_docs(doc: Path, table: str) -> None:
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise ValueError(f"{doc}: no {BEGIN} … {END} markers to put the table between")
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    doc.write_text(f"{head}{BEGIN}\n{table}{END}{tail}")


def run(out: Path, trials: int, docs: Path | None, progress: Callable[[str], None] = print) -> dict:
    from teleforce.lab.faults import run_campaign
    from teleforce.lab.hosts import can_create_namespaces

    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    figures: dict[str, Figure] = {}
    ok, why = can_create_namespaces()
    if ok:
        progress(f"fault campaign, {trials} trial(s) per kind")
        campaign = run_campaign(out / "faults", trials, progress=lambda s: progress("  " + s))
        figures.update(campaign_figures(campaign))
    else:
        progress(f"fault campaign skipped: {why} (its figures will be missing)")
    progress("the tests the table names")
    outcomes = run_tests(out / "tests.xml", out / "tests.log")
    figures.update(test_figures(outcomes))
    progress("the paper's experiment and a simulated 300 ms sweep")
    figures["paper:foam"] = paper_figure()
    figures["latency:guard"] = latency_figure(trials)
    host = f"{platform.node() or 'this host'} ({platform.machine()}, Python {platform.python_version()})"
    table, rows = render(outcomes, figures, host, time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    hazards = "\n".join(f"- **{h.id} {h.name}**: {h.what}" for h in HAZARDS)
    (out / "safety.md").write_text(f"# Safety functions: traceability\n\n{hazards}\n\n{table}")
    body = {"trials": trials, "wall_time_s": round(time.monotonic() - started, 1), "functions": rows,
            "implemented": sum(r["implemented"] for r in rows), "of": len(rows)}
    (out / "safety.json").write_text(json.dumps(body, indent=2) + "\n")
    if docs is not None:
        update_docs(docs, table)
    return body
