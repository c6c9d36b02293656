"""`teleforce bench --quick` produces every figure (a benchmark: its numbers are printed, not judged)."""

import json
import subprocess
import sys

import pytest

from master.core import MasterConfig
from slave.core import SlaveConfig


@pytest.mark.long
@pytest.mark.untimed  # figures printed, not judged: CI runs it beside the offline tests
def test_quick_bench_json_has_every_figure(tmp_path, capsys):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "bench", "--quick", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    b = json.loads(out.read_text())
    rtt = b["rtt"]
    assert {"raw_udp_rtt_ms", "bare_zenoh_rtt_ms", "full_stack"} <= set(rtt)
    assert rtt["ratio_p50_full_stack_over_bare_zenoh"] > 0 and rtt["ratio_p50_bare_zenoh_over_raw_udp"] > 0
    rates = b["default_rates"]
    for loop, target in (("slave_loop", 10.0), ("master_loop", 2.0)):  # 100 Hz and 500 Hz
        assert rates[loop]["target_ms"] == target and rates[loop]["cycles"] > 100 and "overruns" in rates[loop]
        assert {"p50", "p99", "max"} <= set(rates[loop]["period_ms"])
    assert set(rates["cpu_percent_of_one_core"]) == {"slave", "sim", "master"}
    assert all(v > 0 for v in rates["cpu_percent_of_one_core"].values())
    assert 0 < rates["can_bus_load"]["share_of_bitrate"] < 1
    assert b["simulator"]["simulator_x_real_time"] > 1
    scale = b["scale"]
    assert scale["one_pair"]["pairs"] == 1 and scale["10_pairs"]["pairs"] == 10
    assert scale["ratio_rtt_p99"] > 0 and "added_cpu_percent_per_pair" in scale
    with capsys.disabled():
        print(f"\n  bench --quick: full stack / bare zenoh p50 {rtt['ratio_p50_full_stack_over_bare_zenoh']}, "
              f"10 / 1 pairs RTT p99 {scale['ratio_rtt_p99']}, CPU {rates['cpu_percent_of_one_core']}")


@pytest.mark.long
@pytest.mark.untimed  # figures printed, not judged: CI runs it beside the offline tests
def test_bench_cpu_beside_another_revision_and_the_deployed_priorities(tmp_path):
    """`bench cpu --against REV` runs that revision's own code beside this one, `--deployed`
    this code at the roles' deployed priorities and `--floor` the slave and the master as their
    I/O alone (their figures are printed, not judged); a name that is no revision is refused
    with one clear line."""
    out, flames = tmp_path / "cpu.json", tmp_path / "flame"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "bench", "cpu", "--quick", "--rounds", "1",
                           "--against", "HEAD", "--deployed", "--floor", "--flame", str(flames), "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    b = json.loads(out.read_text())
    rev = b["against"]["revision"][:7]
    for side in ("this", rev, "deployed"):  # a flame graph per node and side, its loop in it
        for role, loop in (("slave", "run_slave"), ("sim", "run_sim"), ("master", "run_master")):
            svg = (flames / f"{side}-{role}.svg").read_text()
            assert svg.startswith("<?xml") and loop in svg, (side, role)
    assert len(b["against"]["revision"]) == 40 and b["rounds"] == 1
    assert set(b["deployed"]["priorities"]) == {"slave", "sim", "master"}
    for side in (b["this"], b["against"], b["deployed"]):
        assert set(side["cpu_percent_of_one_core"]) == {"slave", "sim", "master"}
        assert all(v > 0 for v in side["cpu_percent_of_one_core"].values())
        assert side["slave_period_p99_ms"] > 0 and side["rtt_p50_ms"] > 0
    assert set(b["cpu_ratio_this_over_against"]) == set(b["cpu_ratio_deployed_over_this"]) == {"slave", "sim", "master"}
    for role in ("slave", "master"):
        floor = b["floor"][role]
        assert floor["io_alone"] > 0 and floor["this"] == b["this"]["cpu_percent_of_one_core"][role]
        assert "logic_share" in floor and "logic_kept_at_0.6x_against" in floor
    bad = subprocess.run([sys.executable, "-m", "teleforce.cli", "bench", "cpu", "--against", "no-such-revision"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "not a revision" in bad.stderr and "Traceback" not in bad.stderr


def test_bench_sim_beside_another_revision(tmp_path):
    """`bench sim --against REV`: the simulator's, the closed loop's and the paper experiment's
    speed on both sides with their ratios, and each side's paper figures (printed, not judged)."""
    out = tmp_path / "sim.json"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "bench", "sim", "--quick", "--rounds", "1",
                           "--against", "HEAD", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    b = json.loads(out.read_text())
    assert len(b["against"]["revision"]) == 40
    speeds = {"simulator_x_real_time", "closed_loop_x_real_time", "paper_x_real_time"}
    assert set(b["speed_ratio_this_over_against"]) == speeds and all(b["this"][k] > 1 for k in speeds)
    for side in (b["this"], b["against"]):
        assert set(side["paper_figures"]) == {f"{c} {o}" for c in ("conventional", "improved")
                                              for o in ("concrete", "tyre", "foam", "foam_stepwise")}
        assert side["paper_figures"]["improved foam"]["k_tm"] > side["paper_figures"]["improved concrete"]["k_tm"]


@pytest.mark.long
def test_bench_site_carries_generated_pairs_beside_the_real_one(tmp_path):
    """`bench site`: the generator's pairs reach the router both ways beside a real pair running
    the paper scenario; each run has the real pair's RTT and lost states, the router's CPU and
    memory and the generator's CPU (printed, not judged)."""
    out = tmp_path / "site.json"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "bench", "site", "--quick", "--pairs", "1,3",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    b = json.loads(out.read_text())
    one, three = b["runs"]
    assert (one["pairs"], three["pairs"]) == (1, 3) and "generator" not in one
    assert three["generator"]["pairs"] == 2 and three["generator"]["pairs_receiving_both_ways"] == 2
    per_pair = MasterConfig().rate_hz / MasterConfig().command_every + SlaveConfig().rate_hz  # commands, states
    assert three["generator"]["messages_sent"] > 2 * per_pair * 5  # two pairs, 5 s
    for run in (one, three):
        assert run["rtt_samples"] > 100 and run["rtt_p99_ms"] > 0 and run["states_received"] > 100
        assert run["states_lost"] >= 0 and run["router_rss_mb"] > 0 and run["router_cpu_percent"] > 0


def test_udp_ping_waits_for_an_echo_that_binds_late():
    """The raw-UDP ping-pong starts measuring only once its echo answers (a loaded host starts the
    echo process late, and a datagram sent before its bind is lost), and pairs each ping with its
    own echo, never with a retried ping's."""
    import socket
    import threading
    import time

    from teleforce.bench import rtt

    port = rtt.free_port()
    echo = threading.Thread(target=lambda: (time.sleep(0.7), rtt._udp_echo(port)), daemon=True)
    echo.start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        first = rtt._await_udp_echo(s, port, b"x" * 100)
        assert first > 3  # pings before the bind went unanswered and were retried
        s.settimeout(1.0)
        for seq in range(first, first + 50):
            rtt._udp_ping(s, port, seq, b"x" * 100)
        s.sendto(b"stop", ("127.0.0.1", port))
    echo.join(timeout=5)
    assert not echo.is_alive()
