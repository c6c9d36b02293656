"""``teleforce bench site``: one router carrying a site's machines, and what one real pair feels.

For each N of ``--pairs``: a router; a load generator (``teleforce.bench.site_load``) playing N − 1
machine/station pairs' traffic through it; and one real pair, simulated machine, slave and
master, all clients of that router, running the paper scenario. Over the measurement window:
the router's CPU and memory (VmRSS), the generator's own CPU and whether it kept its schedule,
every other process's CPU; at the end, the real pair's RTT p50 and p99 over the
measurement window (the master's statistics window set to it: the steady state, under the whole
load; its whole run's beside it, start-up included) and the states it lost over the whole run (by sequence number). The figure is the real pair's RTT p99 at N over its
value alone, and the router's CPU per pair.

What is measured is the router only while the generator keeps up: a generator that overran its
schedule, or that could not make every pair's traffic reach both sides, is named, with the N at
which it became the limit; and on this host every process shares the same cores, so the total
demand is reported beside the cores there are. The generator runs at a lower priority (nice
``GENERATOR_NICE``): on a site the others' machines and stations are other hosts, and here it
should take the cores the router and the real pair leave, not the other way round; its
schedule's overruns say when that was not enough.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from teleforce.bench import rates, rtt

WARMUP_S = 3.0
GENERATOR_NICE = 10


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return round(int(line.split()[1]) / 1024.0, 1)
    return -1.0


def _ready(proc: subprocess.Popen, timeout_s: float) -> None:
    """Wait for the generator's ``ready`` line (every session open)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"the load generator exited with {proc.returncode} before it was ready")
        if select.select([proc.stdout], [], [], 0.5)[0]:
            if proc.stdout.readline().strip() == "ready":
                return
    raise RuntimeError(f"the load generator was not ready in {timeout_s:.0f} s")


def one(n: int, duration_s: float, can_port: int) -> dict:
    """The real pair and N − 1 generated ones through one router."""
    router = f"tcp/127.0.0.1:{rtt.free_port()}"
    client = ["--mode", "client", "--connect", router]
    can = ["--can-port", str(can_port)]
    generator = None
    with tempfile.TemporaryDirectory() as tmp, rates.Processes() as ps:
        stats = {r: Path(tmp) / f"{r}.json" for r in ("slave", "master")}
        ps.start("router", ["router", "--listen", router])
        time.sleep(1.0)
        try:
            if n > 1:
                generator = subprocess.Popen(
                    ["nice", "-n", str(GENERATOR_NICE), sys.executable, "-m", "teleforce.bench.site_load",
                     "--connect", router, "--pairs", str(n - 1), "--duration-s", str(WARMUP_S + duration_s + 1.0)],
                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=rates.ROLE_ENV)
                _ready(generator, 30.0 + 0.5 * n)
            ps.start("slave", ["slave", *client, *can, "--stats", str(stats["slave"])])
            ps.start("sim", ["sim", *client, *can])
            ps.start("master", ["master", *client, "--stats", str(stats["master"]), "--stats-window-s", str(duration_s)])
            time.sleep(WARMUP_S)
            before = rates.cpu_seconds(generator.pid) if generator else 0.0
            t0 = time.monotonic()
            cpu = ps.cpu_percent(duration_s)
            wall = time.monotonic() - t0
            gen_cpu = round(100.0 * (rates.cpu_seconds(generator.pid) - before) / wall, 1) if generator else 0.0
            rss = _rss_mb(ps.procs["router"].pid)
            ps.stop()
            load = json.loads(generator.stdout.readline()) if generator else None
        finally:
            if generator is not None and generator.poll() is None:
                generator.terminate()
                generator.wait(timeout=30)
        master = json.loads(stats["master"].read_text())
    states = master["states"]  # the real pair's, by sequence number
    window, lifetime = master["rtt_ms"], master["rtt_lifetime_ms"]
    out = {"pairs": n, "rtt_p50_ms": window.get("p50", -1.0), "rtt_p99_ms": window.get("p99", -1.0),
           "rtt_samples": window.get("n", 0), "rtt_whole_run_ms": {k: lifetime.get(k) for k in ("p50", "p99", "max", "n")},
           "states_lost": states["lost"], "states_received": states["received"],
           "router_cpu_percent": cpu["router"], "router_rss_mb": rss,
           "real_pair_cpu_percent": round(cpu["slave"] + cpu["sim"] + cpu["master"], 1),
           "generator_cpu_percent": gen_cpu}
    if load is not None:
        overran = load["overruns"] / max(1, load["ticks"])
        out["generator"] = {**load, "overrun_share": round(overran, 4)}
        out["generator_kept_up"] = overran < 0.01 and load["pairs_receiving_both_ways"] == n - 1
    return out


def run(pairs: list[int], duration_s: float = 20.0, progress=lambda line: None) -> dict:
    if not pairs or min(pairs) < 1 or duration_s <= 0.0:
        raise ValueError("pairs must be counts of at least 1 and the duration > 0")
    rows = []
    for k, n in enumerate(sorted(set(pairs))):
        progress(f"{n} pair{'s' if n > 1 else ''} through one router")
        rows.append(one(n, duration_s, 40000 + (os.getpid() + k) % 20000))
    base = rows[0]
    for row in rows:
        row["rtt_p99_over_first"] = round(row["rtt_p99_ms"] / base["rtt_p99_ms"], 2) if base["rtt_p99_ms"] > 0 else None
        row["router_cpu_percent_per_pair"] = round(row["router_cpu_percent"] / row["pairs"], 2)
        row["host_cpu_demand_percent"] = round(row["router_cpu_percent"] + row["real_pair_cpu_percent"]
                                               + row["generator_cpu_percent"], 1)
    limited = [r["pairs"] for r in rows if r.get("generator_kept_up") is False]
    cores = os.cpu_count() or 1
    return {"duration_s_per_run": duration_s, "cpu_available_percent": 100 * cores, "runs": rows,
            "generator_limited_from_pairs": min(limited) if limited else None,
            "note": f"{cores} cores shared by the router, the real pair and the generator; RTT the real pair "
                    "master's over the measurement window, states lost over its whole run; CPU over the window after start-up, % of one "
                    "core; the first run (the fewest pairs) is the reference of the RTT ratio"}
