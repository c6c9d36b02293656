"""Real processes on loopback: `teleforce slave` and `teleforce sim` over real Zenoh and CAN.

The test itself is a third-party client written only from docs/protocol.md: plain zenoh-python
and msgpack for the Zenoh side, plain python-can and cantools with the DBC for the CAN side.
Nothing of teleforce is imported here except the DBC's path.
"""

import threading
import time

import msgpack
import pytest
import zenoh

from conftest import CanRecorder, plain_zenoh_config, free_can_port, free_tcp_port, wait_for



class Client:
    """A master written from the protocol document."""

    def __init__(self, endpoint, machine="ex5"):
        self.session = zenoh.open(plain_zenoh_config(endpoint, listen=True))
        self.root = f"teleforce/{machine}"
        self.cmd = self.session.declare_publisher(f"{self.root}/cmd")
        self.states, self.reports = [], []
        self.lock = threading.Lock()
        self.session.declare_subscriber(f"{self.root}/state", self._on_state)
        self.session.declare_subscriber(f"{self.root}/latency/slave", self._on_report)
        self.seq = 0

    def _on_state(self, sample):
        with self.lock:
            self.states.append(msgpack.unpackb(sample.payload.to_bytes()))

    def _on_report(self, sample):
        with self.lock:
            self.reports.append(msgpack.unpackb(sample.payload.to_bytes()))

    def send(self, y_glove, enable=True, seq=None):
        if seq is None:
            self.seq += 1
            seq = self.seq
        self.cmd.put(msgpack.packb({"v": 6, "state_seq": -1, "guard": False, "seq": seq, "master": "client", "stamp_ns": time.monotonic_ns(),
                                    "y_m": [y_glove, 0.0, 0.0, 0.0], "enable": enable, "estop": False,
                                    "rtt_ms": -1.0, "release": False}))

    def last_state(self):
        with self.lock:
            return self.states[-1] if self.states else None

    def close(self):
        self.session.close()


@pytest.fixture
def system(processes):
    port, can_port = free_tcp_port(), free_can_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    listener = CanRecorder(can_port)
    processes.start("slave", "slave", "--listen", endpoint, "--can-port", str(can_port))
    processes.start("sim", "sim", "--connect", endpoint, "--can-port", str(can_port))
    client = Client(endpoint)
    try:
        # The slave publishes state from its start; the machine is up when its sensors are in it.
        wait_for(lambda: any((client.last_state() or {"p_c_pa": ()})["p_c_pa"]), 15,
                 "the machine's pressures in the slave's state")
        yield client, listener, processes
    finally:
        client.close()
        listener.close()


def drive(client, y, seconds, rate_hz=100):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.send(y)
        time.sleep(1.0 / rate_hz)


def test_commands_reach_the_valves_and_sensors_become_state(system):
    client, listener, _ = system
    drive(client, 0.0, 0.5)  # enable at centre first: the slave starts latched
    y0 = client.last_state()["y_s_m"][0]
    t0 = time.time()
    drive(client, 0.5, 1.5)
    state = client.last_state()
    assert state["safety"] == "running", state["faults"]
    assert state["spool"][0] > 0.2  # the servo opens the glove valve
    assert state["y_s_m"][0] > y0 + 0.05  # 1.5 s at about 0.05 m/s
    assert 0.03 < state["ydot_s_mps"][0] < 0.07
    assert state["cmd_seq"] > client.seq - 10 and state["hold_ns"] < 50e6
    valve = listener.since("VALVE_CMD", t0 + 0.3)
    assert valve and min(v["glove_spool"] for v in valve) > 0.2
    stroke = listener.latest("STROKE")
    assert stroke["glove_stroke"] == pytest.approx(state["y_s_m"][0], abs=0.005)
    status = listener.latest("VALVE_STATUS")
    assert status["driver_state"] == 0  # active


def test_malformed_and_replayed_commands_are_counted_and_ignored(system):
    client, listener, _ = system
    drive(client, 0.0, 0.3)  # enable at centre: the slave's latch lets go
    drive(client, 0.3, 0.5)
    state = client.last_state()
    assert state["safety"] == "running", f"stopped before the bad input: {state['faults']}"
    raw = client.session.declare_publisher("teleforce/ex5/cmd")
    t0 = time.time()
    for _ in range(10):
        raw.put(b"\xc1garbage")  # not msgpack
        raw.put(msgpack.packb({"v": 6, "state_seq": -1, "guard": False, "seq": client.seq + 1000, "master": "client", "stamp_ns": 1,
                               "y_m": [float("nan"), 0, 0, 0], "enable": True, "estop": False, "rtt_ms": -1.0,
                               "release": False}))
        client.send(-1.0, seq=3)  # a replayed old seq asking the glove to open at full speed
        client.send(0.3)
        time.sleep(0.01)
    drive(client, 0.3, 1.0)
    assert all(v["glove_spool"] >= 0.0 for v in listener.since("VALVE_CMD", t0))  # nothing replayed was applied
    with client.lock:
        client.reports.clear()
    wait_for(lambda: client.reports, 3, "a slave latency report")
    stats = client.reports[-1]["stats"]
    assert stats["rejected"]["not msgpack"] >= 10
    assert stats["rejected"]["bad y_m"] >= 10
    assert stats["rejected"]["stale seq"] >= 10
    loop = stats["loop"]
    assert loop["period_ms"]["p50"] == pytest.approx(10.0, abs=0.5)  # the loop kept its rate (100 Hz)
    assert loop["overruns"] < 0.05 * loop["cycles"]


def test_valves_go_neutral_when_commands_stop(system):
    client, listener, _ = system
    drive(client, 0.0, 0.3)
    drive(client, 0.5, 1.0)
    state = client.last_state()
    assert state["safety"] == "running", state["faults"]
    t_last = time.time()
    wait_for(lambda: client.last_state()["safety"] == "stopped", 2, "the slave to stop")
    assert "cmd_timeout" in client.last_state()["faults"]
    time.sleep(0.2)
    neutral = listener.since("VALVE_CMD", t_last + 0.15)
    assert neutral and all(v["glove_spool"] == 0.0 for v in neutral)


def test_slave_and_sim_stop_cleanly_on_sigint(system):
    _, _, processes = system
    assert processes.stop("sim") == 0
    assert processes.stop("slave") == 0


def test_sim_slave_and_master_find_each_other_with_no_network_flags(processes, tmp_path):
    """The defaults: the slave listens on tcp/127.0.0.1:7447, the others connect; CAN on the default bus."""
    processes.start("slave", "slave")
    processes.start("sim", "sim")
    stats = tmp_path / "master.json"
    master = processes.start("master", "master", "--duration-s", "4", "--stats", str(stats))
    master.wait(timeout=30)
    assert master.returncode == 0, processes.log("master")
    import json

    result = json.loads(stats.read_text())
    assert result["states_received"] > 200 and result["rtt_lifetime_ms"]["n"] > 200
