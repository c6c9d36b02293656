"""``teleforce soak``: the whole system run continuously, as a shift would, with faults if asked.

The simulated machine, the slave, the master (its simulated operator playing the paper's
scenario over and over, a pause of random length between runs), the recorder and the display
run as their own processes on loopback, as in the demo, and nothing restarts them. Every
``sample_s`` the soak reads each process's resident memory, open file descriptors and CPU time
from /proc. With ``chaos`` it injects, at random times, faults of the fault campaign's kinds
that leave the processes alive (a process frozen, the sensors or the valve drivers silent); the
operator's re-enable at centre follows, as the simulated operator does after any stop.

It watches the slave's events (every trip, its cause, its time to neutral from the injection,
whether it stayed latched until the fault was gone and whether the machine ran again), the
master's latency reports (RTT percentiles), the states themselves, and the host: a sleeper above
every loop's priority notes every stall of 5 ms or more, which no process of ours can cause. At the
end it reads the recording back, lists every published state missing from it, and takes every
round trip the master measured from the recorded states and reactions (``teleforce.soak.report``).
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from common.keys import Keys
from common.messages import Event, LatencyReport, State
from common.transport import ZenohConfig, open_session
from teleforce.lab.hostwatch import HostWatch
from teleforce.launch import ENV, role_argv
from teleforce.soak.probes import Sample, sample

PROCESSES = ("record", "slave", "sim", "display", "master")
CHAOS = ("master_freeze", "slave_freeze", "sensor_silence", "valve_driver_loss")  # processes stay alive
FAULT_S = 0.3  # how long an injected fault lasts (the fault campaign's)
HOST_STALL_MS = 5.0  # a sleeper above every loop's priority, woken every 2 ms, that saw a gap this long: the host stalled


@dataclass(frozen=True, slots=True)
class SoakConfig:
    duration_s: float
    chaos: bool = False
    seed: int = 0
    sample_s: float = 5.0
    chaos_every_s: float = 60.0  # mean time between injected faults
    warmup_s: float = 60.0  # memory growth is measured after this
    window_s: float = 600.0  # RTT percentiles per window
    port: int = 7457
    can_port: int = 43131
    http_port: int = 8091
    machine: str = "ex5"
    split_mb: float = 100.0  # the recording rotates (run-0000.mcap, run-0001.mcap, ...)
    kill_recorder_at_s: float | None = None  # SIGKILL the recorder then: the machine must not notice
    profile: str = ""  # the machine profile (slave.profile; "": teleforce's own)


@dataclass
class Injection:
    kind: str
    t_s: float  # soak clock (monotonic, seconds since start)
    restored_s: float = float("nan")


@dataclass
class Watch:
    """Fed from Zenoh callbacks: the slave's events, the master's RTT, the states seen."""

    t0_ns: int
    lock: threading.Lock = field(default_factory=threading.Lock)
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t_s, kind, reason) of the slave
    rtt: list[tuple[float, float, float]] = field(default_factory=list)  # (t_s, p50, p99) per master report
    states_seen: int = 0
    last_seq: int = 0
    loops: list[tuple[float, str, float, int]] = field(default_factory=list)  # (t_s, side, period p99 ms, overruns)
    recorder: list[tuple[float, bool]] = field(default_factory=list)  # (t_s, alive) of the recorder's token

    def t(self, stamp_ns: int) -> float:
        return (stamp_ns - self.t0_ns) * 1e-9  # one machine: every process shares CLOCK_MONOTONIC

    def on_event(self, key: str, payload: bytes) -> None:
        e = Event.try_decode(payload)
        if e is not None and e.source.startswith("slave/") and e.kind in ("running", "stopped"):
            with self.lock:
                self.events.append((self.t(e.stamp_ns), e.kind, e.reason))

    def on_latency(self, key: str, payload: bytes) -> None:
        r = LatencyReport.try_decode(payload)
        if r is None:
            return
        rtt = r.stats.get("rtt_ms", {}) if r.side == "master" else {}
        loop = r.stats.get("loop", {})
        with self.lock:
            if "p99" in rtt:
                self.rtt.append((self.t(r.stamp_ns), float(rtt["p50"]), float(rtt["p99"])))
            if "p99" in loop.get("period_ms", {}):
                self.loops.append((self.t(r.stamp_ns), r.side, float(loop["period_ms"]["p99"]), int(loop["overruns"])))

    def on_recorder(self, key: str, alive: bool) -> None:
        with self.lock:
            self.recorder.append((self.t(time.monotonic_ns()), alive))

    def on_state(self, key: str, payload: bytes) -> None:
        s = State.try_decode(payload)
        if s is not None:
            with self.lock:
                self.states_seen += 1
                self.last_seq = max(self.last_seq, s.seq)


def parse_duration(text: str) -> float:
    """'90s', '3m', '2h' or plain seconds → seconds."""
    units = {"s": 1.0, "m": 60.0, "h": 3600.0}
    t = text.strip().lower()
    try:
        value = float(t[:-1]) * units[t[-1]] if t and t[-1] in units else float(t)
    except ValueError:
        raise ValueError(f"bad duration {text!r}: use a number of seconds or forms such as 90s, 3m, 2h") from None
    if not value > 0.0:
        raise ValueError(f"bad duration {text!r}: it must be > 0")
    return value


def run_soak(out: Path, cfg: SoakConfig, progress=None) -> dict:
    """Run the soak; returns its raw figures (``teleforce.soak.report`` turns them into soak.json)."""
    out.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{cfg.port}"
    common = ["--machine", cfg.machine, "--log-level", "INFO"]
    can = ["--can-port", str(cfg.can_port), *(["--profile", cfg.profile] if cfg.profile else [])]
    argv = {
        "record": [*role_argv("record"), "--connect", endpoint, *common, "--out", str(out / "run.mcap"),
                   "--split-mb", str(cfg.split_mb)],
        "slave": [*role_argv("slave"), "--listen", endpoint, *common, *can, "--stats", str(out / "slave-stats.json")],
        "sim": [*role_argv("sim"), "--connect", endpoint, *common, *can],
        "display": [*role_argv("display"), "--connect", endpoint, *common, "--http-port", str(cfg.http_port)],
        "master": [*role_argv("master"), "--connect", endpoint, *common, "--control", "improved", "--repeat",
                   "--seed", str(cfg.seed), "--duration-s", str(cfg.duration_s + 5.0),
                   "--stats", str(out / "master-stats.json")],
    }
    rng = random.Random(cfg.seed)
    logs = {name: (out / f"{name}.log").open("w") for name in PROCESSES}
    procs: dict[str, subprocess.Popen] = {}
    samples: dict[str, list[Sample]] = {name: [] for name in PROCESSES}
    injections: list[Injection] = []
    watch = Watch(time.monotonic_ns())
    t0 = watch.t0_ns * 1e-9  # the soak's clock: seconds since this, on the monotonic clock all processes share
    host = HostWatch(HOST_STALL_MS)  # stalls of the host itself, which no process of ours can help
    try:
        with open_session(ZenohConfig(connect=(endpoint,), listen=("tcp/127.0.0.1:0",))) as session:
            keys = Keys(cfg.machine)
            for name in PROCESSES:  # the recorder first: it must see the first state
                if name == "master":
                    session.subscribe(keys.event, watch.on_event)
                    session.subscribe(keys.latency("*"), watch.on_latency)
                    session.watch_alive(keys.alive_all("record"), watch.on_recorder)
                    session.subscribe(keys.state, watch.on_state)
                    time.sleep(0.5)
                procs[name] = subprocess.Popen(argv[name], stdout=logs[name], stderr=subprocess.STDOUT, env=ENV)
                time.sleep(0.5 if name != "slave" else 1.0)
            next_fault = cfg.warmup_s / 2 + rng.expovariate(1.0 / cfg.chaos_every_s)
            next_sample = 0.0
            killed = None
            while (now := time.monotonic() - t0) < cfg.duration_s:
                if cfg.kill_recorder_at_s is not None and now >= cfg.kill_recorder_at_s and killed is None:
                    procs["record"].send_signal(signal.SIGKILL)  # as the OOM killer or a crash would
                    procs["record"].wait()
                    killed = now
                dead = [n for n, p in procs.items() if p.poll() is not None and not (n == "record" and killed)]
                if dead:
                    raise RuntimeError(f"soak: {', '.join(dead)} exited at {now:.0f} s; see {out}/{dead[0]}.log")
                if now >= next_sample:
                    for name, p in procs.items():
                        if p.poll() is not None:
                            continue
                        s = sample(p.pid, now)
                        if s is not None:
                            samples[name].append(s)
                    next_sample += cfg.sample_s
                if cfg.chaos and now >= next_fault:
                    injections.append(_inject(procs, rng.choice(CHAOS), t0))
                    next_fault = now + max(10.0, rng.expovariate(1.0 / cfg.chaos_every_s))
                if progress is not None:
                    progress(now, cfg.duration_s, watch, injections)
                time.sleep(min(0.5, max(0.0, next_sample - (time.monotonic() - t0))))
            end_s = time.monotonic() - t0
            _stop(procs, ("master", "display", "sim", "slave"))  # the recorder last: it keeps the last states
            time.sleep(1.0)
            if killed is None:
                _stop(procs, ("record",))
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for fh in logs.values():
            fh.close()
        host.close()
    return {"config": cfg, "samples": samples, "injections": injections, "end_s": end_s, "t0_monotonic_s": t0,
            "host_stalls": [(f.end_s - t0, f.gap_ms) for f in host.stalls()],
            "events": list(watch.events), "rtt": list(watch.rtt), "states_seen": watch.states_seen,
            "loops": list(watch.loops), "recorder": list(watch.recorder), "recorder_killed_s": killed,
            "last_seq": watch.last_seq, "returncodes": {n: p.returncode for n, p in procs.items()}}


def _inject(procs: dict[str, subprocess.Popen], kind: str, t0: float) -> Injection:
    """Break a live process for FAULT_S and put it back; the processes stay alive."""
    inj = Injection(kind, time.monotonic() - t0)
    if kind in ("master_freeze", "slave_freeze"):
        proc = procs[kind.split("_")[0]]
        proc.send_signal(signal.SIGSTOP)
        time.sleep(FAULT_S)
        proc.send_signal(signal.SIGCONT)
    else:
        sig = signal.SIGUSR1 if kind == "sensor_silence" else signal.SIGUSR2
        procs["sim"].send_signal(sig)
        time.sleep(FAULT_S)
        procs["sim"].send_signal(sig)
    inj.restored_s = time.monotonic() - t0
    return inj


def _stop(procs: dict[str, subprocess.Popen], names) -> None:
    for name in names:
        if procs[name].poll() is None:
            procs[name].send_signal(signal.SIGINT)
    for name in names:
        try:
            procs[name].wait(timeout=20)
        except subprocess.TimeoutExpired:
            print(f"soak: {name} did not stop on SIGINT", file=sys.stderr)
            procs[name].kill()
            procs[name].wait()
