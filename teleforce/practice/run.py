"""``teleforce practice``: drive the simulated machine from a browser, with a gamepad or the
keyboard, and feel the grasp as rumble, a gauge and a sound.

The simulated machine and the slave run as their own processes, as in the demo. This process is
the station: the master's loop, its sticks the page's (``master.joystick_web.WebSticks``), and
the display's server, which carries the page's input to them (``POST /input``) and each grasp's
score back (``PracticeHook``). Every safety function is the real one: the master drops the enable
when the page's input goes stale, and the slave's watchdogs are unchanged.
"""

from __future__ import annotations

import json
import logging
import subprocess
import threading
import time
from dataclasses import replace
from pathlib import Path

from common.keys import Keys
from common.transport import ZenohConfig
from master.controls import CONTROLS
from master.core import MasterConfig
from master.joystick_web import WebSticks
from master.node import run_master
from teleforce.configs import law_config
from teleforce.launch import ENV, role_argv, stop_processes
from teleforce.practice.score import GraspScore, GraspScorer
from teleforce.tools.display import serve

log = logging.getLogger("teleforce.practice")
LOOPBACK = ("127.0.0.1", "::1", "localhost")


class PracticeHook:
    """The display's ``Practice``: the page's sticks in, the grasps' scores out."""

    def __init__(self, sticks: WebSticks, t_s: float, control: str, clock=time.monotonic) -> None:
        self.sticks, self.t_s, self.control, self.clock = sticks, t_s, control, clock
        self.scorer = GraspScorer(t_s)
        self.scores: list[GraspScore] = []
        self._lock = threading.Lock()

    def on_input(self, body: bytes) -> tuple[int, dict]:
        refused = self.sticks.on_input(self.clock(), body)
        return (400, {"ok": False, "error": refused}) if refused else (200, {"ok": True})

    def observe(self, state: dict | None, reaction: dict, world: dict | None) -> None:
        if state is None or world is None:
            return
        score = self.scorer.update(self.clock(), world["object"], world["compression_m"], state["d_m"],
                                   state["f_s_n"][0], reaction["y_m"], reaction["t_r"][0], reaction["k_tm"],
                                   reaction["object_class"], self.control)
        if score is not None:
            log.info("grasp scored: %s", json.dumps(score.as_dict()))
            with self._lock:
                self.scores.append(score)

    def as_dict(self) -> dict:
        with self._lock:
            scores = [s.as_dict() for s in self.scores]
        return {"control": self.control, "t_s": self.t_s, "in_grasp": self.scorer.in_grasp,
                "input": self.sticks.summary(self.clock()), "scores": scores}


def run_practice(out: Path, control: str = "improved", host: str = "127.0.0.1", http_port: int = 8080,
                 port: int = 7447, can_port: int = 43113, machine: str = "ex5", config: Path | None = None,
                 initial_object: str = "foam", stale_s: float = 0.25, plant: Path | None = None,
                 ready: threading.Event | None = None, stop: threading.Event | None = None) -> dict:
    """Run until ``stop`` (or Ctrl-C); write ``out/summary.json`` with every grasp's score."""
    from slave.sim.plant import plant_or_default

    if not stale_s > 0.0:
        raise ValueError(f"stale_s must be > 0, got {stale_s}")
    _check_free(host, http_port, "the page")
    _check_free("127.0.0.1", port, "the slave's Zenoh port")
    out.mkdir(parents=True, exist_ok=True)
    machine_cfg = plant_or_default(plant)  # a bad plant file stops here, before any process starts
    mode, guard, mediated = CONTROLS[control]
    law = replace(law_config(config), mode=mode)
    cfg = MasterConfig(master_id="practice", law=law, guard=guard, mediated=mediated)
    endpoint = f"tcp/127.0.0.1:{port}"
    common = ["--machine", machine, "--log-level", "INFO"]
    can = ["--can-port", str(can_port)]
    plant_flag = ["--plant", str(plant)] if plant is not None else []
    logs = {name: (out / f"{name}.log").open("w") for name in ("slave", "sim")}
    procs: dict[str, subprocess.Popen] = {}
    stop = stop or threading.Event()
    sticks = WebSticks(stale_s=stale_s, initial_object=initial_object)
    hook = PracticeHook(sticks, law.t_s, control)
    started = time.monotonic()
    stats: dict = {}
    failed: list[str] = []  # a role that exited under us
    try:
        procs["slave"] = subprocess.Popen([*role_argv("slave"), "--listen", endpoint, *common, *can],
                                          stdout=logs["slave"], stderr=subprocess.STDOUT, env=ENV)
        held = ["--object", initial_object] if initial_object else []
        procs["sim"] = subprocess.Popen([*role_argv("sim"), "--connect", endpoint, *common, *can, *plant_flag, *held],
                                        stdout=logs["sim"], stderr=subprocess.STDOUT, env=ENV)
        zcfg = ZenohConfig(connect=(endpoint,), listen=("tcp/127.0.0.1:0",))
        served = threading.Event()
        server = threading.Thread(target=serve, args=(Keys(machine), zcfg, host, http_port, stop, served),
                                  kwargs={"plant": machine_cfg, "practice": hook}, daemon=True)
        server.start()
        if not served.wait(20):
            raise RuntimeError("the practice page's server did not start")
        print(f"practice: http://{host}:{http_port}/ (gamepad: hold LB to enable, B is the e-stop; "
              f"keyboard: hold Space, Esc)", flush=True)
        if ready is not None:
            ready.set()
        threading.Thread(target=_watch, args=(procs, stop, failed), daemon=True).start()
        stats = run_master(cfg, zcfg, Keys(machine), sticks, stop)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        stop_processes(procs.values())
        for fh in logs.values():
            fh.close()
    if failed:
        raise RuntimeError(f"the {failed[0]} exited during practice; see {out / (failed[0] + '.log')}")
    summary = {"control": control, "wall_s": round(time.monotonic() - started, 1), **hook.as_dict(),
               "master": {k: stats.get(k) for k in ("rtt_ms", "commands_sent", "states_received") if k in stats}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _check_free(host: str, port: int, what: str) -> None:
    import socket

    with socket.socket() as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            raise RuntimeError(f"cannot use {host}:{port} for {what}: {exc.strerror} (choose another port)") from None


def _watch(procs: dict[str, subprocess.Popen], stop: threading.Event, failed: list[str]) -> None:
    """Stop the practice when the simulated machine or the slave exits under it."""
    while not stop.wait(0.5):
        for name, p in procs.items():
            if p.poll() is not None:
                log.error("the %s exited (code %s)", name, p.returncode)
                failed.append(name)
                stop.set()
                return
