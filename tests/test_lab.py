"""Two hosts in network namespaces, the Zenoh link through the impairing relay (needs root).

The slave and the simulated machine run on the `machine` host, the master and the relay on the
`operator` host; commands and states cross the veth pair through the relay. Nothing shares a
namespace but the processes of one host.
"""

import json
import re
import signal
import time
from datetime import datetime

import pytest

from conftest import engage, finish, say  # noqa: F401
from teleforce.lab.hosts import Lab, can_create_namespaces

ok, why = can_create_namespaces()
pytestmark = [pytest.mark.netns, pytest.mark.skipif(not ok, reason=f"needs network namespaces: {why}")]
SLAVE_PORT, RELAY_PORT = 7447, 7000


@pytest.fixture
def lab(tmp_path):
    with Lab(subnet=78) as lab:
        machine = lab.address["machine"]
        lab.start("machine", ["slave", "--listen", f"tcp/{machine}:{SLAVE_PORT}"], tmp_path / "slave.log")
        lab.start("machine", ["sim", "--connect", f"tcp/{machine}:{SLAVE_PORT}", "--no-zenoh"], tmp_path / "sim.log")
        yield lab, tmp_path


def start_master(lab, tmp, name):
    master = lab.start("operator", ["master", "--operator", "lines", "--no-gossip", "--connect",
                                    f"tcp/127.0.0.1:{RELAY_PORT}", "--stats", str(tmp / f"{name}.json")],
                       tmp / f"{name}.log", stdin=__import__("subprocess").PIPE)
    return master


@pytest.mark.long
@pytest.mark.parametrize("delay_ms", [0, 50, 150])
def test_measured_rtt_follows_the_injected_delay(lab, delay_ms):
    lab, tmp = lab
    relay = lab.start("operator", ["relay", "--listen", f"127.0.0.1:{RELAY_PORT}", "--target",
                                   f"{lab.address['machine']}:{SLAVE_PORT}", "--delay-ms", str(delay_ms)],
                      tmp / "relay.log")
    master = start_master(lab, tmp, "master")
    time.sleep(1.0)
    engage(master)
    time.sleep(3.0)
    finish(master)
    stats = json.loads((tmp / "master.json").read_text())
    rtt = stats["rtt_lifetime_ms"]
    assert rtt["n"] > 200, (tmp / "master.log").read_text()[-2000:]
    print(f"\n  added {delay_ms} ms: measured RTT p50 {rtt['p50']:.2f} ms, p99 {rtt['p99']:.2f} ms")
    assert rtt["p50"] == pytest.approx(delay_ms + 1.0, abs=4.0)  # the stack adds about half a millisecond
    assert "connection" in (tmp / "relay.log").read_text()  # the link went through the relay
    relay.send_signal(signal.SIGINT)


def _log_times(text, pattern):
    return [datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
            for m in re.finditer(r"^(\S+ \S+) slave INFO " + pattern, text, re.M)]


def test_blackout_trips_the_failsafe_and_the_machine_stays_stopped(lab):
    lab, tmp = lab
    schedule = tmp / "blackout.toml"
    schedule.write_text("[[stage]]\nat_s = 0\n\n[[stage]]\nat_s = 6\nblackout_s = 0.5\n\n[[stage]]\nat_s = 6.5\n")
    lab.start("operator", ["relay", "--listen", f"127.0.0.1:{RELAY_PORT}", "--target",
                           f"{lab.address['machine']}:{SLAVE_PORT}", "--schedule", str(schedule)], tmp / "relay.log")
    master = start_master(lab, tmp, "master")
    time.sleep(1.0)
    engage(master)  # about 4.8 s: running before the blackout at 6 s
    time.sleep(3.0)  # through the blackout, stick still out and enable held
    log = (tmp / "slave.log").read_text()
    stops = _log_times(log, r"stopped: .*cmd_timeout")
    runs = _log_times(log, r"running")
    assert runs and stops and max(stops) > max(runs), log[-3000:]  # tripped after it last ran
    reenable_at = time.time()
    say(master, "stick 0", "enable 0")
    time.sleep(0.3)
    say(master, "enable 1")
    time.sleep(1.0)
    log = (tmp / "slave.log").read_text()
    runs_after = [t for t in _log_times(log, r"running") if t > max(stops)]
    assert runs_after and min(runs_after) >= reenable_at - 0.01, log[-3000:]  # only the re-enable restarted it
    finish(master)


@pytest.mark.long
def test_live_sweep_runs_the_real_processes_through_the_relay(tmp_path):
    import csv
    import subprocess
    import sys

    out = tmp_path / "live"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "latency", "--live", "--out", str(out),
                           "--delays", "60", "--control", "improved", "--live-duration-s", "8"],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with (out / "results.csv").open() as fh:
        (row,) = list(csv.DictReader(fh))
    assert float(row["rtt_p50_ms"]) == pytest.approx(61.0, abs=4.0)
    assert (out / "report.md").exists() and (out / "live-compression-and-rtt.png").exists()
    assert (out / "improved-60ms-0" / "timeline.csv").exists()  # what the master recorded live


def _live_runs(out, *flags):
    import csv
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "latency", "--live", "--out", str(out),
                           "--control", "mediated", "--rtt-budget-ms", "3000", *flags],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with (out / "results.csv").open() as fh:
        return list(csv.DictReader(fh))


@pytest.mark.long
def test_mediated_control_rides_out_a_jittery_in_order_link_live(tmp_path):
    """300 ms round trip, 50 ms of gamma jitter each way, 5 % loss in bursts of 3, through the relay
    (Zenoh's TCP), two trials: at most one fail-safe trip each, the scenario finished, every step
    of the stepwise squeeze felt, the foam felt within 0.5 cm of the LAN's compression, the
    oscillation at most 1.5 times the LAN's, and the master's RTT p50 within 5 % of the round trip
    the relay gave (the sum of its two directions' median delays). Before the stream's timeouts
    learned the round trip and Zenoh's lease outlasted the stalls, the session closed every 10 s
    or so and the scenario never finished."""
    import numpy as np

    (lan,) = _live_runs(tmp_path / "lan", "--delays", "0")
    runs = _live_runs(tmp_path / "jitter", "--delays", "300", "--jitter-ms", "50", "--jitter-shape", "gamma",
                      "--loss", "5", "--loss-burst", "3", "--trials", "2")
    summary = [(r["failsafe_trips"], r["completed"], r["stepwise_felt"], r["stepwise_steps"],
                r["foam_compression_felt_m"], r["oscillation_energy"], r["rtt_p50_ms"], r["link_rtt_p50_ms"])
               for r in runs]
    assert all(int(r["failsafe_trips"]) <= 1 and r["completed"] == "True" for r in runs), summary
    assert all(r["stepwise_felt"] == r["stepwise_steps"] and int(r["stepwise_steps"]) >= 4 for r in runs), summary
    mean = {k: np.mean([float(r[k]) for r in runs]) for k in ("foam_compression_felt_m", "oscillation_energy")}
    assert abs(mean["foam_compression_felt_m"] - float(lan["foam_compression_felt_m"])) <= 0.005, (summary, lan)
    assert mean["oscillation_energy"] <= 1.5 * float(lan["oscillation_energy"]), (summary, lan)
    for r in runs:
        assert abs(float(r["rtt_p50_ms"]) - float(r["link_rtt_p50_ms"])) <= 0.05 * float(r["link_rtt_p50_ms"]), summary


@pytest.mark.long
def test_three_hosts_through_a_zenoh_router_in_client_mode(tmp_path):
    """Master and slave in client mode, each on its own host, reaching each other only via the router."""
    import subprocess

    with Lab(subnet=80, router=True) as lab:
        a = lab.address
        lab.start_router("router", ["--listen", f"tcp/{a['router']}:{SLAVE_PORT}", "--listen",
                                    f"tcp/{a['router_machine_side']}:{SLAVE_PORT}"], tmp_path / "router.log")
        lab.start("machine", ["slave", "--mode", "client", "--connect", f"tcp/{a['router_machine_side']}:{SLAVE_PORT}"],
                  tmp_path / "slave.log")
        lab.start("machine", ["sim", "--no-zenoh"], tmp_path / "sim.log")
        master = lab.start("operator", ["master", "--operator", "lines", "--mode", "client", "--connect",
                                        f"tcp/{a['router']}:{SLAVE_PORT}", "--stats", str(tmp_path / "master.json")],
                           tmp_path / "master.log", stdin=subprocess.PIPE)
        time.sleep(1.0)
        engage(master)
        time.sleep(2.0)
        finish(master)
        stats = json.loads((tmp_path / "master.json").read_text())
        assert stats["rtt_lifetime_ms"]["n"] > 200, (tmp_path / "master.log").read_text()[-2000:]
        assert "running" in (tmp_path / "slave.log").read_text()  # the operator drove it through the router
