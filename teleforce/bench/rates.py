"""Benchmarks of real processes: CPU per process, loop statistics, and 1 vs N machine/station pairs.

CPU is read from ``/proc/<pid>/stat`` (user + system time) over a window after start-up, so
imports and session set-up do not count; it is a share of one core (100 % = one core busy).

The scale run puts N pairs on one Zenoh network: a router, and per pair a slave and a master in
client mode, each pair with its own machine name (``teleforce/m<k>/...``) and CAN bus. The pairs
run without the simulated machine (the slaves stay stopped on the sensor timeout but still take
every command and publish every state, so the round trip is the same path): N simulated
machines would measure the simulator, not the network. The figure is the masters' RTT p99 with
N pairs over that with one, and the CPU each added pair costs.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from teleforce.launch import at_priority

ROLE_ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
BASE = [sys.executable, "-m", "teleforce.cli"]
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process, s."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime, stime (fields 14 and 15 of stat)


class Processes:
    """Named child processes, stopped (SIGINT, then kill) on exit. ``code_dir``: run the teleforce
    found there (another revision's source tree) instead of the installed one. ``deployed``: each
    role at its deployed priority (``teleforce.launch``: SCHED_FIFO where permitted), else all at
    this process's."""

    def __init__(self, code_dir: Path | None = None, deployed: bool = False, log_dir: Path | None = None) -> None:
        self.procs: dict[str, subprocess.Popen] = {}
        self.deployed = deployed
        self.log_dir = log_dir  # each process's stderr in NAME.log there (warnings and up), else dropped
        # ``python -m`` puts the working directory first on the path: run there, not just PYTHONPATH
        self.cwd = code_dir
        self.env = ROLE_ENV if code_dir is None else {**ROLE_ENV, "PYTHONPATH": str(code_dir)}

    def start(self, name: str, args: list[str], base: list[str] = BASE) -> None:
        """``base``: the program (teleforce's command line; ``--log-level WARNING`` is added to it)."""
        argv = [*base, *args, *(["--log-level", "WARNING"] if base is BASE else [])]
        if self.deployed:
            argv = at_priority(argv, args[0])
        err = open(self.log_dir / f"{name}.log", "wb") if self.log_dir is not None else subprocess.DEVNULL
        try:
            self.procs[name] = subprocess.Popen(argv, env=self.env, cwd=self.cwd, stdout=subprocess.DEVNULL, stderr=err)
        finally:
            if err is not subprocess.DEVNULL:
                err.close()  # the child holds its own copy

    def stats(self, name: str, path: Path) -> dict:
        """The stats file a process wrote on its way out; a clear error, with the end of its log,
        when it wrote none (it crashed, or hung and was killed)."""
        if path.exists():
            return json.loads(path.read_text())
        log = self.log_dir / f"{name}.log" if self.log_dir is not None else None
        tail = log.read_text(errors="replace").strip()[-1500:] if log is not None and log.exists() else ""
        code = self.procs[name].returncode
        raise RuntimeError(f"{name} wrote no statistics (exit code {code}){': ' + tail if tail else ''}")

    def cpu_percent(self, window_s: float) -> dict[str, float]:
        """Each process's CPU over the next ``window_s``, % of one core."""
        before = {n: cpu_seconds(p.pid) for n, p in self.procs.items()}
        t0 = time.monotonic()
        time.sleep(window_s)
        wall = time.monotonic() - t0
        return {n: round(100.0 * (cpu_seconds(p.pid) - before[n]) / wall, 1) for n, p in self.procs.items()}

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in self.procs.values():
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def __enter__(self) -> "Processes":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def py_spy() -> str:
    """The py-spy program (beside this interpreter, or on the PATH)."""
    found = Path(sys.executable).with_name("py-spy")
    spy = str(found) if found.exists() else shutil.which("py-spy")
    if spy is None:
        raise RuntimeError("flame graphs need py-spy: .venv/bin/pip install py-spy")
    return spy


def flame_graphs(procs: dict[str, subprocess.Popen], duration_s: float, prefix: Path) -> list[subprocess.Popen]:
    """py-spy sampling each process for ``duration_s`` without pausing it (``--nonblocking``),
    each writing PREFIX-ROLE.svg."""
    spy = py_spy()
    return [subprocess.Popen([spy, "record", "--pid", str(p.pid), "--duration", str(max(1, round(duration_s))),
                              "--rate", "200", "--nonblocking", "--output", f"{prefix}-{role}.svg"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            for role, p in procs.items()]


def default_rates(duration_s: float, free_port, can_port: int, plant: Path | None = None,
                  code_dir: Path | None = None, deployed: bool = False, profile: str | None = None,
                  flame: Path | None = None) -> dict:
    """sim + slave + master at their default rates (200 Hz sim, 100 Hz slave, 500 Hz master), on the
    machine profile ``profile`` (None: teleforce's own): the loops' period statistics and overruns,
    CPU per process, the CAN bus load, the master's RTT, the slave's fail-safe stops. ``flame``: a
    path prefix; each process's flame graph over the window is written beside it (py-spy)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    can = ["--can-port", str(can_port), *(["--profile", profile] if profile else [])]
    with tempfile.TemporaryDirectory() as tmp, Processes(code_dir, deployed, log_dir=Path(tmp)) as ps:
        stats = {role: Path(tmp) / f"{role}.json" for role in ("slave", "master")}
        ps.start("slave", ["slave", "--listen", endpoint, *can, "--stats", str(stats["slave"])])
        plant_flag = ["--plant", str(plant)] if plant is not None else []
        ps.start("sim", ["sim", "--connect", endpoint, *can, *plant_flag])
        ps.start("master", ["master", "--connect", endpoint, "--stats", str(stats["master"]), *plant_flag])
        time.sleep(3.0)  # imports, sessions, the scripted operator under way
        spies = flame_graphs(ps.procs, duration_s, flame) if flame is not None else []
        cpu = ps.cpu_percent(duration_s)
        for spy in spies:
            _, err = spy.communicate(timeout=duration_s + 30)
            if spy.returncode != 0:
                raise RuntimeError(f"py-spy failed: {err.decode(errors='replace').strip()[-300:]}")
        ps.stop()
        slave, master = (ps.stats(r, stats[r]) for r in ("slave", "master"))
    return {"cpu_percent_of_one_core": cpu,
            "slave_loop": slave["loop"], "master_loop": master["loop"], "rtt_ms": master["rtt_ms"],
            "slave_stops": slave.get("stops", {}), "device_faults": slave.get("device_faults", {}),
            "can_bus_load": {"share_of_bitrate": slave["bus_load"],
                             "note": "frames the slave sent and saw over its last second, at the profile's bit "
                                     "rate, with worst-case bit stuffing"}}


FLOOR = [sys.executable, "-m", "teleforce.bench.floor"]


def floor_rates(role: str, duration_s: float, free_port, can_port: int) -> dict[str, float]:
    """sim + slave + master at their default rates, ``role`` (slave or master) replaced by its I/O
    alone (``teleforce.bench.floor``): CPU per process over ``duration_s``."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    can = ["--can-port", str(can_port)]
    with tempfile.TemporaryDirectory() as tmp, Processes(log_dir=Path(tmp)) as ps:
        ps.start("slave", ["slave", "--listen", endpoint, *can], base=FLOOR if role == "slave" else BASE)
        ps.start("sim", ["sim", "--connect", endpoint, *can])
        ps.start("master", ["master", "--connect", endpoint], base=FLOOR if role == "master" else BASE)
        time.sleep(3.0)
        cpu = ps.cpu_percent(duration_s)
        dead = [name for name, p in ps.procs.items() if p.poll() is not None]
        if dead:
            raise RuntimeError(f"bench cpu --floor: {', '.join(dead)} exited during the run")
    return cpu


def pairs(n: int, duration_s: float, free_port) -> dict:
    """N slave/master pairs through one router: each master's RTT, CPU of every process."""
    router = f"tcp/127.0.0.1:{free_port()}"
    client = ["--mode", "client", "--connect", router]
    with tempfile.TemporaryDirectory() as tmp, Processes() as ps:
        ps.start("router", ["router", "--listen", router])
        time.sleep(1.0)
        for k in range(n):
            ps.start(f"slave{k}", ["slave", "--machine", f"m{k}", *client, "--can-interface", "virtual",
                                  "--can-channel", f"bench{k}"])
            ps.start(f"master{k}", ["master", "--machine", f"m{k}", *client,
                                    "--stats", str(Path(tmp) / f"master{k}.json")])
        time.sleep(3.0 + 0.5 * n)  # start-up of every process on a shared machine
        cpu = ps.cpu_percent(duration_s)
        ps.stop()
        rtts = [json.loads((Path(tmp) / f"master{k}.json").read_text())["rtt_lifetime_ms"] for k in range(n)]
    per_pair = [cpu[f"slave{k}"] + cpu[f"master{k}"] for k in range(n)]
    return {"pairs": n, "rtt_p50_ms": round(statistics.median(r["p50"] for r in rtts), 3),
            "rtt_p99_ms": round(max(r["p99"] for r in rtts), 3), "samples": sum(r["n"] for r in rtts),
            "cpu_percent_router": cpu["router"], "cpu_percent_per_pair": round(statistics.mean(per_pair), 1)}


def scale(duration_s: float, free_port, n: int = 10) -> dict:
    one = pairs(1, duration_s, free_port)
    many = pairs(n, duration_s, free_port)
    # A pair's CPU at full rate is what the one-pair run measured; in a run whose demand exceeds the
    # cores, every loop gets less than it asks for, so that run's per-pair share understates it.
    added_cpu = one["cpu_percent_per_pair"] + (many["cpu_percent_router"] - one["cpu_percent_router"]) / (n - 1)
    demand = n * one["cpu_percent_per_pair"] + many["cpu_percent_router"]
    cores = os.cpu_count() or 1
    return {"one_pair": one, f"{n}_pairs": many,
            "ratio_rtt_p99": round(many["rtt_p99_ms"] / one["rtt_p99_ms"], 2),
            "added_rtt_p99_ms_per_pair": round((many["rtt_p99_ms"] - one["rtt_p99_ms"]) / (n - 1), 3),
            "added_cpu_percent_per_pair": round(added_cpu, 1),
            f"cpu_demand_{n}_pairs_percent": round(demand, 1), "cpu_available_percent": 100 * cores,
            "note": (f"{cores} cores shared by {1 + 2 * n} processes in the {n}-pair run"
                     + (": CPU-bound, the RTT there measures the shortage" if demand > 100 * cores else ""))}
