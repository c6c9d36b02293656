"""Fail-safe zeroing with real processes, measured on the CAN bus by an independent listener.

Each fault is injected into the real process or stream (SIGKILL, SIGSTOP, an e-stop typed at
the master's operator input, the sensor modules frozen); the time to neutral is measured from
the injection to the first frame on the bus that shows it (the frames' kernel receive stamps).
Every timing test runs several trials and prints the median and the max.
"""

import signal
import statistics
import subprocess
import sys
import time

import msgpack
import pytest
import zenoh

from conftest import ENV, CanRecorder, plain_zenoh_config, free_can_port, free_tcp_port, wait_for

SLAVE_HZ = 100  # the slave's default loop rate: a valve frame each cycle

TRIALS = 3


def neutral(v):
    return all(v[f"{a}_spool"] == 0.0 for a in ("glove", "swing", "boom", "arm"))


def moving(v):
    return v["glove_spool"] > 0.1


class States:
    """The slave's state stream, decoded from the protocol document."""

    def __init__(self, endpoint):
        self.session = zenoh.open(plain_zenoh_config(endpoint))
        self.last = None
        self.session.declare_subscriber("teleforce/ex5/state", self._on)

    def _on(self, sample):
        self.last = msgpack.unpackb(sample.payload.to_bytes())

    def close(self):
        self.session.close()


class Rig:
    def __init__(self, processes):
        self.p = processes
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.can_port = free_can_port()
        self.bus = CanRecorder(self.can_port)
        self.start_slave()
        self.p.start("sim", "sim", "--connect", self.endpoint, "--can-port", str(self.can_port))
        self.states = States(self.endpoint)
        self.master = None

    def start_slave(self):
        if hasattr(self, "states"):
            self.states.last = None  # what the previous slave said no longer counts
        return self.p.start("slave", "slave", "--listen", self.endpoint, "--can-port", str(self.can_port))

    def start_master(self):
        log = open(self.p.tmp / "master.log", "a")
        self.master = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "master", "--operator", "lines",
                                        "--connect", self.endpoint], stdin=subprocess.PIPE, stdout=log,
                                       stderr=subprocess.STDOUT, text=True, env=ENV)
        return self.master

    def say(self, *lines):
        for line in lines:
            self.master.stdin.write(line + "\n")
        self.master.stdin.flush()

    def safety(self):
        s = self.states.last
        return (s["safety"], tuple(s["faults"])) if s else ("unknown", ())

    def engage(self, stick=0.5):
        """Operator: stick at centre, enable released and pressed again, then the stick out."""
        self.say("stick 0", "enable 0")
        wait_for(lambda: self.states.last is not None, 15, "the slave's state")
        for _ in range(10):  # like an operator: press again until the link is back and it takes
            self.say("enable 0")
            time.sleep(0.2)
            self.say("enable 1")
            try:
                wait_for(lambda: self.safety()[0] == "running", 1.0, "running")
                break
            except AssertionError:
                continue
        assert self.safety()[0] == "running", self.safety()
        self.say(f"stick {stick}")
        since = time.time()
        wait_for(lambda: self.bus.first("VALVE_CMD", since, moving) is not None, 5, "the glove valve to open")

    def stays_neutral(self, seconds):
        since = time.time()
        time.sleep(seconds)
        frames = self.bus.since("VALVE_CMD", since)
        return len(frames) > 0.5 * seconds * SLAVE_HZ and all(neutral(v) for v in frames)

    def close(self):
        if self.master is not None and self.master.poll() is None:
            self.master.kill()
            self.master.wait()
        self.states.close()
        self.bus.close()


@pytest.fixture
def rig(processes):
    r = Rig(processes)
    try:
        yield r
    finally:
        r.close()


def report(capsys, record_property, what, figures_ms, bound_ms):
    """Print the figures, and record them for `teleforce safety-report` (JUnit XML properties)."""
    record_property("what", what)
    record_property("median_ms", round(statistics.median(figures_ms), 2))
    record_property("max_ms", round(max(figures_ms), 2))
    record_property("bound_ms", bound_ms)
    record_property("trials", len(figures_ms))
    with capsys.disabled():
        print(f"\n  {what}: median {statistics.median(figures_ms):.1f} ms, max {max(figures_ms):.1f} ms "
              f"over {len(figures_ms)} trials (bound {bound_ms:.0f} ms): "
              + ", ".join(f"{f:.1f}" for f in figures_ms))


def test_master_sigkill_neutral_within_50_ms(rig, capsys, record_property):
    figures = []
    for _ in range(TRIALS):
        rig.start_master()
        rig.engage()
        t0 = time.time()
        rig.master.kill()
        rig.master.wait()
        wait_for(lambda: rig.bus.first("VALVE_CMD", t0, neutral) is not None, 2, "neutral valves")
        figures.append((rig.bus.first("VALVE_CMD", t0, neutral) - t0) * 1e3)
        # the reason: the state saying so may come over Zenoh a moment after the frame on the CAN bus
        wait_for(lambda: {"owner_lost", "cmd_timeout"} & set(rig.safety()[1]), 2, "the reason owner_lost or cmd_timeout")
    report(capsys, record_property, "master SIGKILL → all spools neutral", figures, 50)
    assert max(figures) <= 50.0


def test_master_sigstop_neutral_then_latched_until_centre(rig, capsys, record_property):
    figures = []
    rig.start_master()
    for _ in range(TRIALS):
        rig.engage()
        t0 = time.time()
        rig.master.send_signal(signal.SIGSTOP)
        wait_for(lambda: rig.bus.first("VALVE_CMD", t0, neutral) is not None, 2, "neutral valves")
        figures.append((rig.bus.first("VALVE_CMD", t0, neutral) - t0) * 1e3)
        time.sleep(0.3)
        rig.master.send_signal(signal.SIGCONT)  # the stick is still at 0.5
        assert rig.stays_neutral(0.5)
        rig.say("enable 0")
        time.sleep(0.1)
        rig.say("enable 1")  # re-enabled, but with the stick off-centre
        assert rig.stays_neutral(0.5)
        assert rig.safety()[0] == "stopped"
    report(capsys, record_property, "master SIGSTOP → all spools neutral", figures, 150)
    assert max(figures) <= 100.0 + 50.0
    rig.engage()  # centre, re-enable: it moves again


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_slave_dies_or_freezes_and_the_valve_drivers_go_neutral(rig, capsys, record_property, sig):
    figures = []
    rig.start_master()
    for trial in range(TRIALS):
        rig.engage()
        since = time.time() - 0.05
        assert rig.bus.first("VALVE_STATUS", since, lambda v: v["driver_state"] == 0) is not None
        slave = rig.p.procs["slave"][0]
        t0 = time.time()
        slave.send_signal(sig)
        wait_for(lambda: rig.bus.first("VALVE_STATUS", t0, lambda v: v["driver_state"] != 0) is not None, 2,
                 "the valve drivers to go neutral")
        figures.append((rig.bus.first("VALVE_STATUS", t0, lambda v: v["driver_state"] != 0) - t0) * 1e3)
        if sig == signal.SIGSTOP:
            slave.send_signal(signal.SIGCONT)
            time.sleep(0.2)
            assert rig.safety()[0] == "stopped"  # it woke up to stale commands: latched
        rig.p.stop("slave")
        rig.start_slave()
    report(capsys, record_property, f"slave {signal.Signals(sig).name} → valve drivers neutral", figures, 70)
    assert max(figures) <= 50.0 + 20.0


def test_estop_neutral_within_a_period_and_latched(rig, capsys, record_property):
    figures = []
    rig.start_master()
    for _ in range(TRIALS):
        rig.engage()
        t0 = time.time()
        rig.say("estop 1")
        wait_for(lambda: rig.bus.first("VALVE_CMD", t0, neutral) is not None, 2, "neutral valves")
        figures.append((rig.bus.first("VALVE_CMD", t0, neutral) - t0) * 1e3)
        wait_for(lambda: "estop" in rig.safety()[1], 2, "the reason estop")  # the state may trail the frame
        rig.say("estop 0")
        assert rig.stays_neutral(0.3)  # released, not re-enabled
        rig.say("enable 0")
        time.sleep(0.1)
        rig.say("enable 1")  # re-enabled with the stick still at 0.5
        assert rig.stays_neutral(0.3)
        rig.say("stick 0", "estop 0")
    report(capsys, record_property, "e-stop → all spools neutral", figures, 25)
    assert max(figures) <= 5.0 + 20.0


def test_sensor_silence_neutral_with_reason(rig, capsys, record_property):
    figures = []
    rig.start_master()
    sim = rig.p.procs["sim"][0]
    for _ in range(TRIALS):
        rig.engage()
        t0 = time.time()
        sim.send_signal(signal.SIGSTOP)
        wait_for(lambda: rig.bus.first("VALVE_CMD", t0, neutral) is not None, 2, "neutral valves")
        figures.append((rig.bus.first("VALVE_CMD", t0, neutral) - t0) * 1e3)
        wait_for(lambda: "sensor_timeout" in rig.safety()[1], 2, "the reason sensor_timeout")
        sim.send_signal(signal.SIGCONT)
        assert rig.stays_neutral(0.3)  # sensors back: still latched
    report(capsys, record_property, "sensor frames stopped → all spools neutral", figures, 75)
    assert max(figures) <= 50.0 + 5.0 + 20.0
