"""``teleforce experiment latency --live``: the real processes, two namespace hosts, the relay.

Per condition a fresh two-host lab (``teleforce.lab.hosts``): the slave and the simulated machine on
the machine host, the master and ``teleforce relay`` on the operator host; the master's command
and state link goes through the relay, which adds the condition's delay, jitter and loss; the
object requests go straight to the simulated machine (they are the experiment's stage hands,
not teleoperation traffic). The master's simulated operator plays the paper's scenario in real
time (about a minute per condition). Results come from what the master recorded, and the foam's
compression when felt from a recorder on the machine host: the stroke the machine had at the
moment the master felt the foam (the lab's hosts share one kernel, so the master's and the
slave's monotonic clocks are one clock), not the master's delayed view of it.
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from master.arm_model import oscillation_energy
from master.operator_sim import OperatorConfig
from master.scenario import stepwise_figures, stepwise_peaks
from common.law_config import ControlLawConfig
from common.transport import lease_ms_for
from slave.sim.plant import default_plant
from teleforce.experiments.latency_sim import STEP_PERIOD_S, STEPS, STEPWISE_LABEL
from teleforce.experiments.latency import _report, plot_against_delay, progress, write_results
from teleforce.lab.hostwatch import HostWatch
from teleforce.lab.hosts import Lab, can_create_namespaces
from teleforce.lab.profiles import load_profile, nominal
from teleforce.lab.relay import link_rtt_p50_ms

SLAVE_PORT, SIM_PORT, RELAY_PORT = 7447, 7448, 7000


def relay_impairment(delay_ms: float, jitter_ms: float, loss_pct: float, jitter_shape: str = "gaussian",
                     loss_burst: float = 1.0) -> list[str]:
    """The relay's flags for a condition of the figures given (a profile: ``--schedule NAME``)."""
    return ["--delay-ms", str(delay_ms), "--jitter-ms", str(jitter_ms), "--loss", str(loss_pct),
            "--jitter-shape", jitter_shape, "--loss-burst", str(loss_burst)]


def run_condition_live(lab: Lab, out: Path, control: str, delay_ms: float, jitter_ms: float, loss_pct: float,
                       config: Path | None, duration_s: float | None, rtt_budget_ms: float = 250.0,
                       impairment: list[str] | None = None, profile: str = "") -> dict:
    """One live run; ``impairment``: the relay's flags (default: the delay, jitter and loss given)."""
    out.mkdir(parents=True, exist_ok=True)
    machine = lab.address["machine"]
    lease = ["--lease-ms", str(lease_ms_for(delay_ms))]  # the link's stalls must not close the session
    lab.start("machine", ["slave", "--listen", f"tcp/{machine}:{SLAVE_PORT}", "--rtt-budget-ms", str(rtt_budget_ms),
                          *lease], out / "slave.log")
    lab.start("machine", ["sim", "--connect", f"tcp/{machine}:{SLAVE_PORT}", "--listen", f"tcp/{machine}:{SIM_PORT}"],
              out / "sim.log")
    recorder = lab.start("machine", ["record", "--connect", f"tcp/{machine}:{SLAVE_PORT}", "--out",
                                     str(out / "machine.mcap")], out / "record.log")
    relay = lab.start("operator", ["relay", "--listen", f"127.0.0.1:{RELAY_PORT}", "--target",
                                   f"{machine}:{SLAVE_PORT}",
                                   *(impairment or relay_impairment(delay_ms, jitter_ms, loss_pct))], out / "relay.log")
    time.sleep(1.0)
    args = ["master", "--no-gossip", *lease, "--connect", f"tcp/127.0.0.1:{RELAY_PORT}", "--connect",
            f"tcp/{machine}:{SIM_PORT}", "--control", control, "--record", str(out), "--exit-when-done",
            "--stats", str(out / "master-stats.json"),
            # the master's policy stops at the slave's budget and neither guards nor degrades first,
            # as in simulation: the control compared is the one named
            "--rtt-warn-ms", str(min(100.0, rtt_budget_ms)), "--rtt-guard-ms", str(rtt_budget_ms),
            "--rtt-degrade-ms", str(rtt_budget_ms), "--rtt-stop-ms", str(rtt_budget_ms), "--rtt-trend-s", "0"]
    if duration_s is not None:
        args += ["--duration-s", str(duration_s)]
    if config is not None:
        args += ["--config", str(config)]
    master = lab.start("operator", args, out / "master.log")
    try:
        master.wait(timeout=(duration_s or 200.0) + 60.0)
        timed_out = False
    except subprocess.TimeoutExpired:  # the scenario never finished (a link that keeps stopping it)
        timed_out = True
        master.send_signal(signal.SIGINT)  # it writes what it recorded, and the run counts as not completed
        master.wait(timeout=30)
    relay.send_signal(signal.SIGINT)
    relay.wait(timeout=15)
    recorder.send_signal(signal.SIGINT)
    recorder.wait(timeout=15)
    stats = json.loads((out / "master-stats.json").read_text())
    recorded = json.loads((out / "master.json").read_text())
    grasps = recorded[control]
    foam = grasps["foam"]["felt_at"]
    states = _machine_states(out / "machine.mcap")
    d_then = _machine_d_at(states, recorded["t0_monotonic_s"] + foam["t_s"]) if foam else None
    rtt = stats["rtt_lifetime_ms"]
    trips = _trips((out / "slave.log").read_text())
    with (out / "timeline.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    t_r = [abs(float(r["T_r"])) for r in rows]
    # the oscillation from the stick at every command (the timeline's rows come with the states,
    # which a stalled link spaces unevenly, and the spectrum wants an even rate)
    with (out / "stick.csv").open() as fh:
        grasping = [r for r in csv.DictReader(fh) if r["phase"].startswith("C")]
    y = np.array([float(r["Y_m"]) for r in grasping])
    dt = float(np.median(np.diff([float(r["t_s"]) for r in grasping]))) if len(grasping) > 1 else 0.004
    peaks = stepwise_peaks(((float(r["t_s"]), float(r["T_r"])) for r in rows
                           if r["gesture"] == STEPWISE_LABEL), STEP_PERIOD_S)[:STEPS]
    return {"profile": profile, "delay_ms": delay_ms, "jitter_ms": jitter_ms, "loss_pct": loss_pct, "link": "stream",
            "control": control, "trial": 0,
            "rtt_p50_ms": rtt.get("p50", float("nan")), "rtt_p99_ms": rtt.get("p99", float("nan")),
            "link_rtt_p50_ms": link_rtt_p50_ms((out / "relay.log").read_text()),
            # the closing the machine's stroke showed when the master felt the foam: the width (the lab's
            # simulated machine runs the default plant) less d
            "foam_compression_felt_m": default_plant().foam.width_m - d_then if d_then is not None else float("nan"),
            "foam_felt_t_s": foam["t_s"] if foam else float("nan"),
            "foam_k_tm": grasps["foam"]["k_tm"] if foam else float("nan"),
            "foam_peak_compression_m": float("nan"),  # the object's own compression is the simulator's, unseen here
            "peak_torque": max(t_r, default=0.0), "oscillation_energy": oscillation_energy(y, dt),
            **stepwise_figures(peaks, OperatorConfig().perception_threshold),
            "passivity_min_j": float("nan"),  # no hand model in the loop live: the stick is the script's
            "tdpa_dissipated_j": float("nan"),
            "failsafe_trips": trips, "guard_holds": sum(bool(s.get("guard_holding")) for s in states), "completed": grasps["foam_stepwise"]["felt_at"] is not None and not timed_out,
            "sim_time_s": float("nan")}


STALL_MS = 40.0  # a freeze this long holds the slave's 10 ms cycle past its 50 ms stall limit


def _trips(slave_log: str) -> int:
    """Running → stopped transitions in the slave's log, less the operator's let-go at the end (the
    station's enable released, or its session gone, as it exits) and the stops of start-up, before
    the master had measured a round trip (the command's ``RTT -1``: the link not yet known; the
    simulated sweep counts from its first second)."""
    running, trips, last = False, 0, ""
    for line in slave_log.splitlines():
        if " slave INFO running" in line:
            running = True
        elif " slave INFO stopped" in line and running:
            running, last = False, line
            trips += "RTT -1.00 ms)" not in line
    let_go = any(reason in last for reason in ("enable_released", "owner_lost", "released"))
    return trips - 1 if let_go and "RTT -1.00 ms)" not in last else trips


def _machine_states(path: Path) -> list[dict]:
    from common.keys import Keys
    from teleforce.tools.record import read

    return read(path).get(Keys().state, [])


def _machine_d_at(states: list[dict], t_s: float) -> float | None:
    """The finger distance in the machine's state nearest to monotonic time ``t_s`` (None: no state)."""
    if not states:
        return None
    nearest = min(states, key=lambda s: abs(s["stamp_ns"] * 1e-9 - t_s))
    return float(nearest["d_m"]) if abs(nearest["stamp_ns"] * 1e-9 - t_s) < 0.05 else None


def run_live_sweep(out: Path, delays_ms: list[float], controls: list[str], trials: int, jitter_ms: float,
                   loss_pct: float, law: ControlLawConfig, config: Path | None = None,
                   duration_s: float | None = None, rtt_budget_ms: float = 250.0, profiles: list[str] | None = None,
                   jitter_shape: str = "gaussian", loss_burst: float = 1.0) -> list[dict]:
    ok, why = can_create_namespaces()
    if not ok:
        raise RuntimeError(f"--live needs network namespaces: {why}")
    out.mkdir(parents=True, exist_ok=True)
    links = []  # (label, delay, jitter, loss, the relay's flags, profile)
    for name in profiles or ():
        label, schedule, _ = load_profile(name)
        nom = nominal(schedule)
        links.append((label, nom.delay_ms, nom.jitter_ms, nom.loss * 100.0, ["--schedule", name], label))
    for d in ([] if profiles else delays_ms):
        links.append((f"{d:g}ms", d, jitter_ms, loss_pct, relay_impairment(d, jitter_ms, loss_pct, jitter_shape, loss_burst), ""))
    conditions = [(link, c, t) for link in links for c in controls for t in range(trials)]
    results = []
    started = time.monotonic()
    watch = HostWatch()  # a trip during a freeze of the host itself says nothing about the control
    try:
        for k, ((label, delay, jitter, loss, flags, profile), control, trial) in enumerate(conditions):
            progress(k, len(conditions), f"live {control} {label} trial {trial}", started)
            t0 = time.monotonic()
            with Lab(subnet=79) as lab:
                # each trial its own draw of the link's delays and losses (the relay's seed)
                r = run_condition_live(lab, out / f"{control}-{label}-{trial}", control, delay, jitter, loss, config,
                                       duration_s, rtt_budget_ms, impairment=[*flags, "--seed", str(trial)],
                                       profile=profile)
            r["trial"] = trial
            r["host_freezes"] = sum(f.gap_ms >= STALL_MS and f.end_s >= t0 for f in watch.stalls())
            results.append(r)
    finally:
        watch.close()
    progress(len(conditions), len(conditions), "done", started)
    write_results(out / "results.csv", results)
    plots = _live_plots(out, results, controls)
    freezes = ", ".join(f"{r['control']} {_label(r)} #{r['trial']}: {r['failsafe_trips']} trip(s), "
                        f"{r['host_freezes']} freeze(s)" for r in results)
    link = "TCP through the relay (in order" + (f"; jitter {jitter_shape}" if not profiles else "") + ")"
    _report(out, results, plots, controls, jitter_ms, loss_pct, trials, rtt_budget_ms, time.monotonic() - started,
            mode="live: real processes on two namespace hosts, the Zenoh link through teleforce relay",
            notes=(f"Freezes of the host itself of {STALL_MS:g} ms or more (`teleforce.lab.hostwatch`; the slave's "
                   f"loop_stall and the valve drivers' timeout are 50 ms) beside the fail-safe trips, per run: "
                   f"{freezes}.",), link=link, profiles=bool(profiles))
    return results


def _label(r: dict) -> str:
    return r["profile"] or f"{r['delay_ms']:g} ms"


def _live_plots(out: Path, results: list[dict], controls: list[str]) -> list[str]:
    plot_against_delay(out / "live-compression-and-rtt.png", results, controls, "rtt_p50_ms", "measured RTT p50 [ms]",
                       "Measured round trip through the relay", diagonal=True)
    return ["live-compression-and-rtt.png"]
