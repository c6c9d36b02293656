"""``teleforce bench cpu``: CPU per node at the default rates, this code beside another revision's.

Each round runs sim + slave + master (``rates.default_rates``) once with this code and, with
``against``, once with the source tree of that git revision (``git archive`` into a temporary
directory, run with the same interpreter and libraries), and with ``deployed``, once with this
code at the roles' deployed priorities (SCHED_FIFO where permitted), alternating, so every side
sees the same machine in the same minutes; with ``together``, at once, in the same seconds. The figures are the medians over the rounds: CPU per process (% of one
core), the loops' period p99 and overruns per 1 000 cycles, and the master's round trip.
"""

from __future__ import annotations

import compileall
import os
import statistics
import subprocess
import tarfile
import tempfile
from concurrent.futures import ThreadPoolExecutor
from io import BytesIO
from pathlib import Path

from teleforce.bench import rates, rtt
from teleforce.launch import at_priority

ROOT = Path(__file__).resolve().parents[2]  # the checkout: teleforce/bench/cpu.py


def export_revision(rev: str, into: Path) -> str:
    """The source tree of ``rev`` of this checkout, written into ``into``; returns the full hash."""
    try:
        full = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                              check=True, capture_output=True, text=True).stdout.strip()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", full],
                                 check=True, capture_output=True).stdout
    except FileNotFoundError:
        raise RuntimeError("--against needs git") from None
    except subprocess.CalledProcessError as exc:
        raise RuntimeError(f"--against {rev}: not a revision of {ROOT} "
                           f"({(exc.stderr or b'').strip()[-200:]!r})") from None
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    compileall.compile_dir(into, quiet=1)  # as the installed code is: no compiling inside the measurement
    return full


def _check_runs_there(code_dir: Path) -> None:
    """The child processes must import that tree's teleforce, not the installed one."""
    ps = rates.Processes(code_dir)
    found = subprocess.run([rates.BASE[0], "-c", "import teleforce, slave, master, common; "
                            "print(teleforce.__file__, slave.__file__, master.__file__, common.__file__)"],
                           env=ps.env, cwd=ps.cwd, capture_output=True, text=True, check=True).stdout.split()
    outside = [f for f in found if not Path(f).resolve().is_relative_to(code_dir.resolve())]
    if outside:
        raise RuntimeError(f"the exported revision would import {outside} instead of its own code")


def _figures(run: dict) -> dict:
    per_k = {loop: 1000.0 * run[loop]["overruns"] / max(1, run[loop]["cycles"]) for loop in ("slave_loop", "master_loop")}
    return {"cpu_percent_of_one_core": run["cpu_percent_of_one_core"],
            "can_bus_load": run["can_bus_load"]["share_of_bitrate"],
            # the slave's fail-safe stops while running: not the start's, nor the master's release as it exits
            "slave_stops_while_running": sum(n for cause, n in run["slave_stops"].items()
                                             if cause not in ("startup", "released")),
            "slave_period_p99_ms": run["slave_loop"]["period_ms"].get("p99", -1.0),
            "master_period_p99_ms": run["master_loop"]["period_ms"].get("p99", -1.0),
            "slave_overruns_per_1000": round(per_k["slave_loop"], 2),
            "master_overruns_per_1000": round(per_k["master_loop"], 2),
            "rtt_p50_ms": run["rtt_ms"].get("p50", -1.0), "rtt_p99_ms": run["rtt_ms"].get("p99", -1.0)}


def _median(rounds: list[dict]) -> dict:
    out: dict = {"cpu_percent_of_one_core": {
        node: round(statistics.median(r["cpu_percent_of_one_core"][node] for r in rounds), 1)
        for node in rounds[0]["cpu_percent_of_one_core"]}}
    for key in rounds[0]:
        if key != "cpu_percent_of_one_core":
            out[key] = round(statistics.median(r[key] for r in rounds), 3)
    return out


def _profiles(profiles: list[str], rounds: int, duration_s: float, progress) -> dict:
    sides: dict[str, list[dict]] = {p: [] for p in profiles}
    for k in range(rounds):
        for n, profile in enumerate(profiles):
            progress(f"round {k + 1}/{rounds}: profile {profile}")
            can_port = 40000 + (os.getpid() + len(profiles) * k + n) % 20000
            sides[profile].append(_figures(rates.default_rates(duration_s, rtt.free_port, can_port, profile=profile)))
    result = {"rounds": rounds, "duration_s_per_round": duration_s,
              "note": "medians over the rounds, each profile's run beside the others'; CPU from /proc/<pid>/stat "
                      "after start-up, % of one core; the bus load at each profile's bit rate",
              "profiles": {p: _median(r) for p, r in sides.items()}}
    ref = result["profiles"][profiles[0]]["cpu_percent_of_one_core"]
    result[f"cpu_ratio_over_{profiles[0]}"] = {
        p: {n: round(v / ref[n], 3) for n, v in m["cpu_percent_of_one_core"].items() if ref.get(n)}
        for p, m in result["profiles"].items() if p != profiles[0]}
    return result


def _floor(result: dict, floors: dict[str, list[float]]) -> dict:
    """The I/O floor per node (median), the share of this code's CPU above it (its logic), and,
    beside another revision, the share of that logic a node at 0.6× the other's CPU would keep."""
    out: dict = {"note": "the node replaced by its I/O alone (teleforce.bench.floor): its Zenoh session, "
                         "keys and rate, the slave's CAN bus, payloads built once; % of one core"}
    for role, values in floors.items():
        base = round(statistics.median(values), 1)
        this = result["this"]["cpu_percent_of_one_core"][role]
        entry = {"io_alone": base, "this": this, "logic_share": round((this - base) / this, 3) if this else None}
        if "against" in result:
            old = result["against"]["cpu_percent_of_one_core"][role]
            entry["logic_kept_at_0.6x_against"] = round((0.6 * old - base) / (this - base), 3) if this > base else None
        out[role] = entry
    return out


def run(against: str | None = None, rounds: int = 3, duration_s: float = 20.0, progress=lambda line: None,
        deployed: bool = False, profiles: list[str] | None = None, flame: Path | None = None,
        together: bool = False, floor: bool = False) -> dict:
    """``profiles``: this code on each machine profile instead, round by round (the first the
    reference of the ratios). ``flame``: a directory; after the rounds, one more run per side
    under py-spy writes FLAME/SIDE-ROLE.svg (not counted in the figures: sampling costs CPU).
    ``together``: each round runs every side at once, each stack on its own ports, so all see the
    same seconds of the host (on a shared host, one run's CPU swings more between minutes than
    between revisions); every node then shares the cores with the other stacks. ``floor``: each
    round also runs this code with the slave, then the master, replaced by its I/O alone
    (``teleforce.bench.floor``), alternating with the others: what each node's transport costs,
    and so how much of its CPU is its logic."""
    if rounds < 1 or duration_s <= 0.0:
        raise ValueError("rounds must be at least 1 and the duration > 0")
    if flame is not None:
        rates.py_spy()  # missing: say so before the rounds, not after
    if profiles:
        return _profiles(profiles, rounds, duration_s, progress)
    with tempfile.TemporaryDirectory(prefix="teleforce-bench-") as tmp:
        old_dir, old_rev = (Path(tmp), export_revision(against, Path(tmp))) if against else (None, None)
        if old_dir is not None:
            _check_runs_there(old_dir)
        sides: dict[str, list[dict]] = {"this": [], **({"against": []} if against else {}),
                                        **({"deployed": []} if deployed else {})}
        floors: dict[str, list[float]] = {"slave": [], "master": []} if floor else {}
        label = {"this": "this code", "against": (old_rev or "")[:10], "deployed": "this code, deployed priorities"}
        def one_run(k: int, n: int, side: str) -> dict:
            can_port = 40000 + (os.getpid() + len(sides) * k + n) % 20000  # a bus of its own per run
            return _figures(rates.default_rates(duration_s, rtt.free_port, can_port,
                                                code_dir=old_dir if side == "against" else None,
                                                deployed=side == "deployed"))

        for k in range(rounds):
            for n, role in enumerate(floors):
                progress(f"round {k + 1}/{rounds}: this code, the {role} as its I/O alone")
                can_port = 40000 + (os.getpid() + len(sides) * k + 10 + n) % 20000
                floors[role].append(rates.floor_rates(role, duration_s, rtt.free_port, can_port)[role])
            if together:
                progress(f"round {k + 1}/{rounds}: {', '.join(label[side] for side in sides)}, at once")
                with ThreadPoolExecutor(len(sides)) as pool:
                    runs = [pool.submit(one_run, k, n, side) for n, side in enumerate(sides)]
                    for side, done in zip(sides, runs):
                        sides[side].append(done.result())
                continue
            for n, side in enumerate(sides):
                progress(f"round {k + 1}/{rounds}: {label[side]}")
                sides[side].append(one_run(k, n, side))
        if flame is not None:
            flame.mkdir(parents=True, exist_ok=True)
            for n, side in enumerate(sides):
                progress(f"flame graphs: {label[side]}")
                name = "this" if side == "this" else side if side == "deployed" else (old_rev or "")[:7]
                rates.default_rates(duration_s, rtt.free_port, 40000 + (os.getpid() + 7 * n) % 20000,
                                    code_dir=old_dir if side == "against" else None, deployed=side == "deployed",
                                    flame=flame / name)
    result = {"rounds": rounds, "duration_s_per_round": duration_s, "sides_at_once": together,
              "note": "medians over the rounds; CPU from /proc/<pid>/stat after start-up, % of one core",
              "this": _median(sides["this"])}
    if against:
        result["against"] = {"revision": old_rev, **_median(sides["against"])}
        this, old = result["this"]["cpu_percent_of_one_core"], result["against"]["cpu_percent_of_one_core"]
        result["cpu_ratio_this_over_against"] = {n: round(this[n] / old[n], 3) for n in this if old.get(n)}
    if floor:
        result["floor"] = _floor(result, floors)
    if deployed:
        result["deployed"] = {"priorities": {role: " ".join(at_priority([], role)) or "as this process"
                                             for role in ("sim", "slave", "master")}, **_median(sides["deployed"])}
        this, dep = result["this"]["cpu_percent_of_one_core"], result["deployed"]["cpu_percent_of_one_core"]
        result["cpu_ratio_deployed_over_this"] = {n: round(dep[n] / this[n], 3) for n in dep if this.get(n)}
    return result
