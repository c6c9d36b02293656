"""``teleforce demo``: the simulated machine, the slave and the master as three OS processes.

They talk as on a real site: Zenoh between master and slave (the slave listening on
tcp/127.0.0.1:7447), CAN between slave and machine (udp_multicast on loopback). The master's
simulated operator plays the paper's grasping scenario in real time (or, ``scenario="work"``,
the work scenario on every stick); a status line shows the link and the grasp live. At the end
(or on Ctrl-C) all three are stopped and the run's results are written: summary.json and
timeline.csv, in the offline experiment's format, and run.mcap, every message of the run
(``teleforce record``), which ``teleforce replay`` checks.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from pathlib import Path

from common.axes import AXES
from common.keys import Keys
from common.messages import Event, LatencyReport, State
from common.transport import ZenohConfig, open_session
from slave.sim.plant import load_plant
from teleforce.launch import ENV, role_argv, stop_processes



class _Watch:
    """What the status line shows, fed from Zenoh callbacks."""

    def __init__(self, per_axis: bool = False) -> None:
        self.per_axis = per_axis  # every axis's T_r (the work scenario), or the glove's grasp
        self.lock = threading.Lock()
        self.master: dict = {}
        self.safety = "?"
        self.faults: tuple[str, ...] = ()
        self.stopped_events = 0
        self.events: list[str] = []
        self.running_seen = False
        self.last_stop_reason = ""
        self._running = False

    def on_latency(self, key: str, payload: bytes) -> None:
        report = LatencyReport.try_decode(payload)
        if report is None:
            return
        if report.side == "master":
            with self.lock:
                self.master = report.stats

    def on_state(self, key: str, payload: bytes) -> None:
        state = State.try_decode(payload)
        if state is None:
            return
        with self.lock:
            self.safety, self.faults = state.safety, state.faults

    def on_event(self, key: str, payload: bytes) -> None:
        event = Event.try_decode(payload)
        if event is None:
            return
        with self.lock:
            self.events.append(f"{event.source} {event.kind}: {event.reason}")
            if event.source.startswith("slave/"):
                if event.kind == "running":
                    self.running_seen = self._running = True
                elif event.kind == "stopped" and self._running:  # a running → stopped transition
                    self._running = False
                    self.stopped_events += 1
                    self.last_stop_reason = event.reason

    def line(self, elapsed_s: float) -> str:
        with self.lock:
            m, safety, faults = self.master, self.safety, self.faults
        rtt = m.get("rtt_ms", {})
        p50, p99 = rtt.get("p50"), rtt.get("p99")
        rtt_text = (f"RTT p50 {p50:.2f} ms p99 {p99:.2f} ms ({m.get('latency_level', '?')})"
                    if p50 is not None else "RTT -")
        safety_text = safety if not faults else f"{safety} ({', '.join(faults)})"
        if self.per_axis:
            feel = "T_r " + " ".join(f"{a[0]} {t:+.2f}" for a, t in zip(AXES, m.get("t_r", [0.0] * len(AXES))))
        else:
            feel = f"T_r {m.get('t_r_glove', 0.0):+.2f} k_tm {m.get('k_tm', 1)} {m.get('object_class', 'none'):12}"
        return f"t {elapsed_s:5.1f} s | {rtt_text} | {feel} | slave {safety_text}"


def _free_or_any(port: int) -> int:
    """``port`` if it is free on 127.0.0.1, else any free one."""
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
            return port
        except OSError:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]


def run_demo(out: Path, control: str = "improved", duration_s: float | None = None, port: int = 7447,
             can_port: int = 43113, machine: str = "ex5", config: Path | None = None, status: bool = True,
             http_port: int = 8080, plant: Path | None = None, scenario: str = "paper",
             profile: str | Path | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{port}"
    common = ["--machine", machine, "--log-level", "INFO"]
    can = ["--can-port", str(can_port)]
    if profile is not None:
        from slave.devices import devices_for

        devices_for(profile)  # a bad profile stops here, before any process starts
        can += ["--profile", str(profile)]
    master_cmd = [*role_argv("master"), "--connect", endpoint, *common, "--control", control, "--record", str(out),
                  "--exit-when-done", "--stats", str(out / "master-stats.json"),
                  "--operator", "work" if scenario == "work" else "scripted"]
    if duration_s is not None:
        master_cmd += ["--duration-s", str(duration_s)]
    if config is not None:
        master_cmd += ["--config", str(config)]
    plant_flag = ["--plant", str(plant)] if plant is not None else []
    if plant is not None:
        load_plant(plant)  # a bad plant file stops here, before any process starts
        master_cmd += plant_flag
    logs = {name: (out / f"{name}.log").open("w") for name in ("slave", "sim", "master", "record", "display")}
    http_port = _free_or_any(http_port)
    procs: dict[str, subprocess.Popen] = {}
    watch = _Watch(per_axis=scenario == "work")
    started = time.monotonic()
    interrupted = False
    try:
        procs["slave"] = subprocess.Popen([*role_argv("slave"), "--listen", endpoint, *common, *can,
                                           "--stats", str(out / "slave-stats.json")],
                                          stdout=logs["slave"], stderr=subprocess.STDOUT, env=ENV)
        procs["sim"] = subprocess.Popen([*role_argv("sim"), "--connect", endpoint, *common, *can, *plant_flag],
                                        stdout=logs["sim"], stderr=subprocess.STDOUT, env=ENV)
        procs["record"] = subprocess.Popen([*role_argv("record"), "--connect", endpoint, *common, "--out",
                                            str(out / "run.mcap")], stdout=logs["record"], stderr=subprocess.STDOUT,
                                           env=ENV)
        procs["display"] = subprocess.Popen([*role_argv("display"), "--connect", endpoint, *common, "--http-port",
                                             str(http_port), *plant_flag], stdout=logs["display"],
                                            stderr=subprocess.STDOUT, env=ENV)
        if status:
            print(f"display: http://127.0.0.1:{http_port}/", flush=True)
        keys = Keys(machine)
        with open_session(ZenohConfig(connect=(endpoint,), listen=("tcp/127.0.0.1:0",))) as session:
            session.subscribe(keys.latency("master"), watch.on_latency)
            session.subscribe(keys.state, watch.on_state)
            session.subscribe(keys.event, watch.on_event)
            time.sleep(0.5)
            _check_alive(procs, out)
            procs["master"] = subprocess.Popen(master_cmd, stdout=logs["master"], stderr=subprocess.STDOUT, env=ENV)
            try:
                while procs["master"].poll() is None:
                    time.sleep(0.5)
                    _check_alive({k: p for k, p in procs.items() if k != "master"}, out)
                    if status:
                        print("\r" + watch.line(time.monotonic() - started), end="", flush=True)
            except KeyboardInterrupt:
                interrupted = True
                procs["master"].send_signal(signal.SIGINT)
                procs["master"].wait(timeout=20)
            if status:
                print()
            failsafe_events = watch.stopped_events
            if "enable_released" in watch.last_stop_reason.split(", ") and failsafe_events:
                failsafe_events -= 1  # the operator ended the session: the deadman let go at the end
            (out / "events.log").write_text("\n".join(watch.events) + "\n")
    finally:
        stop_processes(procs[name] for name in ("master", "display", "record", "sim", "slave") if name in procs)
        for fh in logs.values():
            fh.close()
    if procs["master"].returncode not in (0, -signal.SIGINT):
        raise RuntimeError(f"the master exited with {procs['master'].returncode}; see {out / 'master.log'}")
    return _summarise(out, "work" if scenario == "work" else control, failsafe_events, time.monotonic() - started,
                      interrupted)


def _check_alive(procs: dict[str, subprocess.Popen], out: Path) -> None:
    for name, p in procs.items():
        if p.poll() is not None:
            log = (out / f"{name}.log").read_text()[-2000:]
            raise RuntimeError(f"teleforce {name} exited early ({p.returncode}):\n{log}")


def _summarise(out: Path, results: str, failsafe_events: int, wall_s: float, interrupted: bool) -> dict:
    recorded = json.loads((out / "master.json").read_text())
    master = recorded["master"]
    slave_path = out / "slave-stats.json"
    slave = json.loads(slave_path.read_text()) if slave_path.exists() else {}
    summary = {results: recorded[results],
               "rtt_ms": master.get("rtt_lifetime_ms", {}),
               "commands_sent": master["commands_sent"],
               "commands_applied": slave.get("commands_applied"),
               "states_received": master["states_received"],
               "failsafe_events": failsafe_events,
               "rejected": {"master": master.get("rejected", {}), "slave": slave.get("rejected", {})},
               "loops": {"master": master["loop"], "slave": slave.get("loop")},
               "bus_load": slave.get("bus_load"),
               "wall_time_s": round(wall_s, 2),
               "interrupted": interrupted}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
