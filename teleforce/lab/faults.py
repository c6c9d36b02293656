"""``teleforce faults``: the fault-injection campaign, on real processes on namespace hosts.

Each fault kind gets a fresh lab (``teleforce.lab.hosts``: hosts ``operator``, ``machine``, ``rogue``
and ``router`` on one site LAN), the slave, the simulated machine and an independent CAN
listener (``teleforce canlog``) on the machine host, and the master (``--operator lines``,
driven through its stdin) on the operator host, directly, through the impairing relay or through
a router. Per trial: the operator drives the glove at Y_m = 0.5, the fault is injected into the
real process or link, and the time to neutral is read off the CAN bus (the first VALVE_CMD with
every spool at 0, or the first VALVE_STATUS of drivers gone neutral, minus the injection time,
both on this machine's wall clock). The fault is then removed with the stick still pushed and
enable pressed again off-centre: the valves must stay neutral ("latched") until the operator
centres the stick and re-enables. Bad-input kinds (malformed payloads, replayed commands, a
second master) all ask to close the glove while the owning master opens it: no valve frame may
follow them (a fail-safe stop meanwhile, say a stalled loop on a loaded host, is reported, not
hidden). Any process that dies unasked, or logs a traceback, is a crash.

``--profile`` runs it on a machine profile's devices (``slave.profile``): the valve commands and
the drivers' reports are then the profile's frames, read by ``canlog`` as the profile says; a
CANopen machine adds two device kinds of its own, a valve driver leaving OPERATIONAL and one
sending an emergency message.
"""

from __future__ import annotations

import datetime
import json
import signal
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from teleforce.lab.hosts import Lab

SLAVE_PORT, RELAY_PORT, MASTER_PORT = 7447, 7000, 7448
STICK = 0.5


@dataclass(frozen=True)
class Fault:
    name: str
    what: str
    bound_ms: float | None  # None: the fault must have no effect
    path: str = "direct"  # how the master reaches the slave: direct, relay or router
    relay: tuple[str, ...] = ()  # the relay's impairment flags (armed by SIGUSR1)
    measure: str = "cmd"  # cmd: the slave's valve commands neutral; drivers: a driver reporting neutral
    canopen_only: bool = False  # a failure only a CANopen machine's devices have


FAULTS = (
    Fault("master_kill", "master SIGKILL", 50.0),
    Fault("master_freeze", "master SIGSTOP (0.3 s)", 150.0),
    Fault("slave_kill", "slave SIGKILL (valve drivers time out)", 70.0, measure="drivers"),
    Fault("slave_freeze", "slave SIGSTOP (0.3 s)", 70.0, measure="drivers"),
    Fault("link_cut", "operator's link down (veth, 0.5 s)", 150.0),
    Fault("router_restart", "router SIGKILL, restarted", 150.0, path="router"),
    # From the onset of loss: the first lost segment comes after a random wait (P(> 40 ms) ≈ 1 %
    # at 500 commands/s), then its retransmission timeout stalls the stream past cmd_timeout (each
    # loss recovered by the timeout: the worst case of TCP's recovery, relay --recovery rto).
    Fault("loss_20pct", "20 % segment loss on the link, each loss recovered by the retransmission timeout "
          "(from its onset)", 200.0, path="relay", relay=("--loss", "20", "--recovery", "rto")),
    Fault("delay_spike", "round trip +400 ms (stop budget 250 ms)", 150.0, path="relay",
          relay=("--delay-ms", "400")),
    Fault("enable_released", "the operator lets go of the enabling device", 50.0),
    Fault("estop", "the operator presses the e-stop (held 0.3 s)", 50.0),
    Fault("sensor_silence", "stroke and pressure modules silent (0.3 s)", 75.0),
    Fault("valve_driver_loss", "valve drivers lose power (0.3 s)", 75.0),
    Fault("device_preop", "the glove's valve driver leaves OPERATIONAL (CANopen)", 75.0, canopen_only=True),
    Fault("device_emergency", "the glove's valve driver sends an emergency message (CANopen)", 50.0,
          canopen_only=True),
    Fault("malformed_payloads", "1 s of malformed commands at 1 kHz", None),
    Fault("stale_replayed_seq", "the master's own commands replayed (old seqs, twice each)", None),
    Fault("second_master", "a second master enables and pushes the other way", None),
)


@dataclass
class Result:
    fault: Fault
    times_ms: list[float] = field(default_factory=list)
    latched: list[bool] = field(default_factory=list)
    unaffected: list[bool] = field(default_factory=list)
    crashes: int = 0
    notes: list[str] = field(default_factory=list)
    station_ms: list[float] = field(default_factory=list)  # the station dropping enable on stale state

    @property
    def passed(self) -> bool:
        if self.crashes:
            return False
        if self.fault.bound_ms is None:
            return bool(self.unaffected) and all(self.unaffected)
        return (bool(self.times_ms) and max(self.times_ms) <= self.fault.bound_ms and all(self.latched))

    def as_dict(self) -> dict:
        f = self.fault
        times = self.times_ms
        return {"what": f.what, "bound_ms": f.bound_ms, "trials": max(len(times), len(self.unaffected)),
                "times_ms": [round(t, 2) for t in times],
                "median_ms": round(statistics.median(times), 2) if times else None,
                "max_ms": round(max(times), 2) if times else None,
                "latched_until_reenable": all(self.latched) if self.latched else None,
                "latched_trials": sum(self.latched),
                "unaffected": all(self.unaffected) if self.unaffected else None,
                "crashes": self.crashes, "passed": self.passed, "notes": self.notes,
                **({"station_stale_ms": {"times_ms": [round(t, 2) for t in self.station_ms],
                                         "median_ms": round(statistics.median(self.station_ms), 2),
                                         "max_ms": round(max(self.station_ms), 2)}} if self.station_ms else {})}


class Bus:
    """The machine host's valve traffic, as logged by ``teleforce canlog``: each command row as the
    whole machine's spools once every axis has been heard (a profile may command each axis in a
    frame of its own)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._rows: list[dict] = []
        self._offset = 0
        self._spools: dict[str, float] = {}

    def rows(self) -> list[dict]:
        """Every complete line logged so far (bytes, so the offset counts what the file holds)."""
        if self.path.exists():
            with self.path.open("rb") as fh:
                if fh.seek(0, 2) < self._offset:  # truncated under us: a new listener's log
                    self._rows, self._offset = [], 0
                fh.seek(self._offset)
                chunk = fh.read()
            complete = chunk[: chunk.rfind(b"\n") + 1]
            self._offset += len(complete)
            for line in complete.decode().splitlines():
                if line.strip():
                    self._rows.append(self._whole(json.loads(line)))
        return self._rows

    def _whole(self, row: dict) -> dict:
        if row["frame"] == "cmd":
            self._spools.update(row["spools"])
            row["machine"] = [self._spools[k] for k in sorted(self._spools)] if len(self._spools) == 4 else None
        return row

    def cmds(self, since: float) -> list[list[float]]:
        """The machine's spools (glove first) at each command frame since ``since``."""
        return [r["machine"] for r in self.rows() if r["frame"] == "cmd" and r["machine"] and r["t"] >= since]

    def first(self, since: float, measure: str) -> float | None:
        for r in self.rows():
            if r["t"] < since:
                continue
            if measure == "cmd" and r["frame"] == "cmd" and r["machine"] and not any(r["machine"]):
                return r["t"]
            if measure == "drivers" and r["frame"] == "status" and any(s != "active" for s in r["states"].values()):
                return r["t"]
        return None

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.01)
        return False


class Rig:
    """One fault kind's hosts and processes."""

    def __init__(self, lab: Lab, out: Path, fault: Fault, plant: Path | None = None,
                 control: str = "improved", profile: str | None = None) -> None:
        self.lab, self.out, self.fault, self.control = lab, out, fault, control
        self.profile_args = ["--profile", str(profile)] if profile else []
        self.addr = lab.address
        self.procs: dict[str, subprocess.Popen] = {}
        self.notes: list[str] = []
        # A rerun into the same directory: the frames and logs there are not this run's (the checks
        # read master.log and slave.log, and count the tracebacks in every log).
        for stale in [out / "can.jsonl", *out.glob("*.log")]:
            stale.unlink(missing_ok=True)
        self.bus = Bus(out / "can.jsonl")
        if fault.path == "router":
            self.procs["router"] = lab.start_router("router", ["--listen", f"tcp/{self.addr['router']}:{SLAVE_PORT}"],
                                                    out / "router.log")
        self.start_slave()
        self.start("sim", "machine", ["sim", "--no-zenoh", *(["--plant", str(plant)] if plant else []),
                                      *self.profile_args])
        self.start("canlog", "machine", ["canlog", "--out", str(out / "can.jsonl"), *self.profile_args])
        if fault.path == "relay":
            self.start("relay", "operator", ["relay", "--listen", f"127.0.0.1:{RELAY_PORT}", "--target",
                                             f"{self.addr['machine']}:{SLAVE_PORT}", "--on-signal", *fault.relay])
        time.sleep(0.5)
        self.start_master()

    def start(self, name: str, host: str, args: list[str], stdin=None) -> subprocess.Popen:
        n = sum(1 for p in self.out.glob(f"{name}*.log"))
        proc = self.lab.start(host, args, self.out / f"{name}{n or ''}.log", stdin=stdin)
        self.procs[name] = proc
        return proc

    def zenoh_args(self) -> list[str]:
        if self.fault.path == "router":
            return ["--mode", "client", "--connect", f"tcp/{self.addr['router']}:{SLAVE_PORT}"]
        return []

    def start_slave(self) -> None:
        listen = [] if self.fault.path == "router" else ["--listen", f"tcp/{self.addr['machine']}:{SLAVE_PORT}"]
        self.start("slave", "machine", ["slave", *listen, *self.zenoh_args(), "--stats", str(self.out / "slave.json"),
                                        *self.profile_args])

    def master_endpoint(self, host: str) -> list[str]:
        if self.fault.path == "router":
            return self.zenoh_args()
        if self.fault.path == "relay":
            return ["--no-gossip", "--connect", f"tcp/127.0.0.1:{RELAY_PORT}"]
        return ["--connect", f"tcp/{self.addr['machine']}:{SLAVE_PORT}",
                "--listen", f"tcp/{self.addr[host]}:{MASTER_PORT}"]  # reachable for peers that subscribe

    def start_master(self, name: str = "master", host: str = "operator", master_id: str = "master") -> None:
        self.start(name, host, ["master", "--id", master_id, "--operator", "lines", "--control", self.control,
                                *self.master_endpoint(host)], stdin=subprocess.PIPE)

    def say(self, *lines: str, who: str = "master") -> None:
        proc = self.procs[who]
        for line in lines:
            proc.stdin.write(line + "\n")
        proc.stdin.flush()

    def moving(self, since: float, sign: float = 1.0) -> bool:
        return any(s[0] * sign > 0.1 for s in self.bus.cmds(since))

    def engage(self, who: str = "master", stick: float = STICK, tries: int = 20) -> bool:
        """The operator: stick centred, enable pressed again, then the stick out, until it moves."""
        for _ in range(tries):
            self.say("stick 0", "enable 0", who=who)
            time.sleep(0.15)
            self.say("enable 1", who=who)
            time.sleep(0.25)
            since = time.time()
            self.say(f"stick {stick}", who=who)
            if self.bus.wait(lambda: self.moving(since, 1.0 if stick > 0 else -1.0), 0.6):
                return True
        return False

    def latched(self) -> bool:
        """With the fault gone and the stick still out: neutral, also after enable is pressed again."""
        self.say(f"stick {STICK}")  # a restarted master's operator pushes too
        since = time.time()
        time.sleep(0.4)
        self.say("enable 0")
        time.sleep(0.1)
        self.say("enable 1")
        time.sleep(0.3)
        frames = self.bus.cmds(since)
        return len(frames) > 50 and not any(any(s) for s in frames)

    def _logged(self, log: str, marker: str, since: float):
        """(wall-clock time, rest of the line) of each line of ``log`` holding ``marker``, from ``since`` on."""
        for line in (self.out / log).read_text(errors="replace").splitlines():
            stamp, _, rest = line.partition(marker)
            if rest:
                t = datetime.datetime.strptime(stamp[:23], "%Y-%m-%d %H:%M:%S,%f").timestamp()
                if t >= since:
                    yield t, rest

    def trips_since(self, since: float) -> str:
        """The slave's stop reasons logged since ``since`` (wall clock), joined."""
        reasons = [rest.split(" (cmd seq")[0] for _, rest in self._logged("slave.log", " slave INFO stopped: ", since)]
        return "; ".join(dict.fromkeys(reasons))

    def station_reacted_ms(self, since: float) -> float | None:
        """When the master logged dropping enable on stale state after ``since``, in ms after it."""
        for t, _ in self._logged("master.log", " master INFO alarm: enable dropped: state stale", since):
            return (t - since) * 1e3
        return None

    def crashes(self, expected_dead: set[str]) -> int:
        dead = sum(1 for name, p in self.procs.items() if p.poll() is not None and name not in expected_dead)
        tracebacks = sum(1 for log in self.out.glob("*.log") if "Traceback" in log.read_text(errors="replace"))
        return dead + tracebacks


def _signal(proc: subprocess.Popen, sig: int) -> None:
    proc.send_signal(sig)  # ``ip netns exec`` execs the program: the pid is the process's own


def run_fault(fault: Fault, trials: int, out: Path, subnet: int, plant: Path | None = None,
              control: str = "improved", profile: str | None = None) -> Result:
    result = Result(fault)
    out.mkdir(parents=True, exist_ok=True)
    segments = {"site": ("operator", "machine", "rogue", "router")}
    with Lab(subnet=subnet, segments=segments) as lab:
        rig = Rig(lab, out, fault, plant, control, profile)
        time.sleep(1.0)
        killed: set[str] = set()
        for trial in range(trials):
            if not rig.engage():
                result.notes.append(f"trial {trial}: the operator could not get the machine moving")
                break
            if fault.bound_ms is None:
                result.unaffected.append(_bad_input(rig, fault, trial))
                continue
            t0 = time.time()
            restore = _inject(rig, fault, lab)
            killed |= {"master", "slave", "router"} & {n for n, p in rig.procs.items() if p.poll() is not None}
            if rig.bus.wait(lambda: rig.bus.first(t0, fault.measure) is not None, 3.0):
                result.times_ms.append((rig.bus.first(t0, fault.measure) - t0) * 1e3)
            else:
                result.notes.append(f"trial {trial}: never neutral")
            time.sleep(0.3)
            if fault.name in ("slave_kill", "slave_freeze"):  # the station saw no state for 0.3 s
                station = rig.station_reacted_ms(t0)
                if station is not None:
                    result.station_ms.append(station)
            restore()
            time.sleep(0.3)
            result.latched.append(rig.latched())
        result.notes += rig.notes
        result.crashes = rig.crashes(killed | {n for n in rig.procs if n.startswith("rogue")})
        for name in ("master", "master_b", "slave"):  # a clean stop writes the slave's statistics
            proc = rig.procs.get(name)
            if proc is not None and proc.poll() is None:
                _signal(proc, signal.SIGINT)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    result.crashes += 1
                    result.notes.append(f"{name} did not stop on SIGINT")
        stats = out / "slave.json"
        if stats.exists():
            final = json.loads(stats.read_text())
            rejected = final.get("rejected", {})
            if rejected:
                result.notes.append("slave rejected: " + ", ".join(f"{k} {v}" for k, v in sorted(rejected.items())))
            if final.get("refused"):
                result.notes.append(f"slave refused {final['refused']} commands of another master")
    return result


def _inject(rig: Rig, fault: Fault, lab: Lab) -> Callable[[], None]:
    """Break the real process, link or device; returns what puts it back."""
    name = fault.name
    if name in ("master_kill", "slave_kill", "router_restart"):
        role = {"master_kill": "master", "slave_kill": "slave", "router_restart": "router"}[name]
        _signal(rig.procs[role], signal.SIGKILL)
        rig.procs[role].wait()

        def restart() -> None:
            if role == "master":
                rig.start_master()
            elif role == "slave":
                rig.start_slave()
            else:
                rig.start("router", "router", ["router", "--listen", f"tcp/{rig.addr['router']}:{SLAVE_PORT}"])
            time.sleep(1.5)  # sessions reconnect
        return restart
    if name in ("master_freeze", "slave_freeze"):
        proc = rig.procs[name.split("_")[0]]
        _signal(proc, signal.SIGSTOP)
        return lambda: _signal(proc, signal.SIGCONT)
    if name == "link_cut":
        lab.link("operator", "site", up=False)
        return lambda: lab.link("operator", "site", up=True)
    if name in ("loss_20pct", "delay_spike"):
        _signal(rig.procs["relay"], signal.SIGUSR1)
        return lambda: _signal(rig.procs["relay"], signal.SIGUSR1)
    if name == "enable_released":
        rig.say("enable 0")
        return lambda: None  # the latch check presses it again, stick still out
    if name == "estop":
        rig.say("estop 1")
        return lambda: rig.say("estop 0")
    if name in ("sensor_silence", "valve_driver_loss"):
        sig = signal.SIGUSR1 if name == "sensor_silence" else signal.SIGUSR2
        _signal(rig.procs["sim"], sig)
        return lambda: _signal(rig.procs["sim"], sig)
    if name in ("device_preop", "device_emergency"):  # one shot; the slave restarts the node once stopped
        _signal(rig.procs["sim"], signal.SIGRTMIN if name == "device_preop" else signal.SIGRTMIN + 1)
        return lambda: None
    raise ValueError(f"unknown fault {name}")


def _bad_input(rig: Rig, fault: Fault, trial: int) -> bool:
    """True when no valve frame followed the bad input (which asks to close the glove)."""
    slave = f"tcp/{rig.addr['machine']}:{SLAVE_PORT}"
    rogue = [sys.executable, "-m", "teleforce.lab.rogue"]
    if fault.name == "malformed_payloads":
        since = time.time()
        proc = rig.lab.spawn("rogue", [*rogue, "garbage", slave, "1.0"], rig.out / f"rogue{trial}.log")
        proc.wait(timeout=30)
    elif fault.name == "stale_replayed_seq":
        rig.say(f"stick {-STICK}")  # the master closes the glove while the rogue records
        proc = rig.lab.spawn("rogue", [*rogue, "replay", slave, "1.0", "0.5", "1.0"], rig.out / f"rogue{trial}.log")
        time.sleep(1.5)  # rogue connected (0.5 s) and recorded 1 s of closing commands
        rig.say(f"stick {STICK}")  # the master opens again; the rogue replays the closing ones
        time.sleep(0.5)
        since = time.time()
        proc.wait(timeout=30)
    else:  # second_master
        if "master_b" not in rig.procs:
            rig.start_master("master_b", "rogue", "station-b")
            time.sleep(1.5)
        since = time.time()
        rig.engage(who="master_b", stick=-0.8, tries=3)  # refused: it never moves the machine
        time.sleep(0.5)
    frames = rig.bus.cmds(since)
    followed_bad = [s[0] for s in frames if s[0] < -0.05]  # the bad input pushes the glove closed
    owner = sum(1 for s in frames if s[0] > 0.1)
    if followed_bad or owner < len(frames):
        trip = rig.trips_since(since)
        rig.notes.append(f"trial {trial}: {len(frames)} frames, {owner} following the owner, "
                         f"{len(followed_bad)} the bad input" + (f"; fail-safe stop meanwhile: {trip}" if trip else ""))
    return len(frames) > 50 and not followed_bad


def write_report(results: list[Result], out: Path, trials: int, control: str = "improved",
                 profile: str | None = None) -> dict:
    body = {"trials": trials, "control": control, "profile": str(profile or "teleforce"), "host": _host(),
            "faults": {r.fault.name: r.as_dict() for r in results}, "all_passed": all(r.passed for r in results)}
    (out / "faults.json").write_text(json.dumps(body, indent=2) + "\n")
    lines = ["| fault | bound | median | max | stopped until re-enable at centre | crashes | result |",
             "|---|---:|---:|---:|---|---:|---|"]
    for r in results:
        d = r.as_dict()
        if r.fault.bound_ms is None:
            lines.append(f"| {r.fault.what} | no effect | – | – | no valve followed it in "
                         f"{sum(r.unaffected)}/{len(r.unaffected)} | {r.crashes} | {'pass' if r.passed else 'FAIL'} |")
        else:
            lines.append(f"| {r.fault.what} | {r.fault.bound_ms:.0f} ms | {d['median_ms']} ms | {d['max_ms']} ms | "
                         f"{sum(r.latched)}/{len(r.latched)} | {r.crashes} | {'pass' if r.passed else 'FAIL'} |")
    notes = [f"- {r.fault.name}: {n}" for r in results for n in r.notes]
    text = (f"# Fault campaign: {trials} trials per fault, control {control}, machine profile {body['profile']}"
            f"\n\n{body['host']}\n\n"
            + "\n".join(lines) + "\n"
            + ("\nNotes:\n" + "\n".join(notes) + "\n" if notes else ""))
    (out / "faults.md").write_text(text)
    return body


def _host() -> str:
    import os
    import platform

    return f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, Python {platform.python_version()}"


def run_campaign(out: Path, trials: int, kinds: list[str] | None = None,
                 progress: Callable[[str], None] = print, plant: Path | None = None,
                 control: str = "improved", profile: str | None = None) -> dict:
    from slave.devices import devices_for

    canopen = devices_for(profile).profile.canopen is not None  # a bad profile stops here
    chosen = [f for f in FAULTS if (kinds is None or f.name in kinds) and (canopen or not f.canopen_only)]
    results = []
    for k, fault in enumerate(chosen):
        r = run_fault(fault, trials, out / fault.name, subnet=90 + k, plant=plant, control=control, profile=profile)
        d = r.as_dict()
        progress(f"{fault.name:20s} {'pass' if r.passed else 'FAIL'}  median {d['median_ms']} ms, max {d['max_ms']} ms"
                 f"  (bound {fault.bound_ms} ms), crashes {r.crashes}" + (f"; {'; '.join(r.notes)}" if r.notes else ""))
        results.append(r)
    return write_report(results, out, trials, control, profile)
