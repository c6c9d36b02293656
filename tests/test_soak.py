"""``teleforce soak``: its pure parts, and a three-minute soak under faults with the real processes."""

import json
import subprocess
import sys

import pytest

from teleforce.soak.probes import Sample, growth_per_hour
from teleforce.soak.report import checks_failed, gap_runs, rtt_windows, trips
from slave.core import SlaveConfig
from teleforce.soak.run import Injection, parse_duration

SLAVE_HZ = SlaveConfig().rate_hz  # the states a second the slave publishes


def test_durations_read_as_seconds_minutes_hours():
    assert parse_duration("90s") == 90.0 and parse_duration("3m") == 180.0 and parse_duration("2h") == 7200.0
    assert parse_duration("45") == 45.0
    for bad in ("", "2x", "-3m", "0s", "h"):
        with pytest.raises(ValueError, match="bad duration"):
            parse_duration(bad)


def test_growth_is_the_slope_after_warm_up():
    samples = [Sample(t, 50_000_000 + (0 if t < 60 else 1000 * t), 12, 0.0) for t in range(0, 600, 5)]
    assert growth_per_hour(samples, 60.0) == pytest.approx(3.6e6, rel=1e-6)  # 1 kB/s after warm-up
    assert growth_per_hour(samples[:2], 60.0) == 0.0


def test_a_trip_is_matched_to_its_fault_and_judged_latched_and_recovered():
    injections = [Injection("slave_freeze", 10.0, 10.3), Injection("sensor_silence", 40.0, 40.3)]
    events = [(1.0, "running", ""), (10.05, "stopped", "loop_stall"), (10.5, "stopped", "awaiting re-enable"),
              (11.2, "running", ""), (40.05, "stopped", "sensor_timeout"), (40.2, "running", ""),
              (70.0, "stopped", "cmd_timeout")]
    t = trips(events, injections, end_s=200.0)
    assert [x["injected"] for x in t] == ["slave_freeze", "sensor_silence", None]
    assert t[0]["to_neutral_ms"] == pytest.approx(50.0) and t[0]["latched"] and t[0]["recovered"]
    assert not t[1]["latched"]  # it ran again while the sensors were still silent
    assert not t[2]["recovered"] and not t[2]["at_end"]
    summary = {"unrecovered_trips": 1, "unlatched_trips": 1, "missing_states": 0, "processes": {},
               "rtt_p99_worst_over_first": 1.2}
    assert checks_failed(summary) == ["unrecovered_trips 1", "unlatched_trips 1"]


def test_the_soaks_own_shutdown_is_no_faults_trip():
    events = [(1.0, "running", ""), (179.6, "stopped", "cmd_timeout"), (179.8, "running", ""),
              (180.003, "stopped", "released")]
    t = trips(events, [Injection("master_freeze", 179.5, 179.8)], end_s=180.0)
    assert t[0]["injected"] == "master_freeze" and t[1]["injected"] is None and t[1]["at_end"]


def test_missing_states_are_listed_as_runs():
    assert gap_runs([]) == []
    assert gap_runs([3, 4, 5, 9, 11, 12]) == [[3, 5], [9, 9], [11, 12]]


def test_rtt_windows():
    w = rtt_windows([(1.0, 0.5, 1.0), (2.0, 0.6, 2.0), (11.0, 0.5, 1.5)], 10.0)
    assert [(x["from_s"], x["p99_ms"], x["source"]) for x in w] == [(0.0, 2.0, "reports"), (10.0, 1.5, "reports")]


def test_round_trips_read_back_from_states_and_reactions_make_each_windows_p99():
    """(t4 − t1) − (t3 − t2) per state the master used; a state never used or echoing another
    master's command is none; a host stall of a few samples sets the largest 5 s p99, not the
    window's p99; the round trips of an injected fault are left out."""
    from types import SimpleNamespace

    from teleforce.soak.report import RoundTrips

    rt = RoundTrips()
    t0_s, ms = 100.0, 1_000_000
    for seq in range(1, 1991):  # 10 s at 200 Hz: the command left 1 ms before the slave got it, state 0.2 ms after
        t1 = int((t0_s + seq * 0.005) * 1e9)
        stall = 9 * ms if seq in (700, 701) else 0  # two round trips delayed by a host stall
        rt.on_state({"seq": seq, "cmd_seq": seq, "cmd_stamp_ns": t1, "cmd_rx_ns": t1 + ms,
                     "stamp_ns": t1 + ms + ms // 5, "cmd_master": "m" if seq != 5 else "other"})
        if seq % 400 != 3:  # some states superseded before the master used them
            rt.on_reaction({"state_seq": seq, "master": "m", "state_rx_ns": t1 + 2 * ms + ms // 5 + stall})
    assert len(rt.rtt_ms) == 1990 - 5 - 1 and min(rt.rtt_ms) == pytest.approx(2.0) and max(rt.rtt_ms) == pytest.approx(11.0)
    reports = [(t, 1.0, 11.0 if 3.0 <= t <= 8.0 else 2.0) for t in (1.0, 3.0, 6.0, 9.0)]
    w = rtt_windows(reports, 10.0, recorded=rt, t0_s=t0_s)
    assert len(w) == 1 and w[0]["source"] == "recorded round trips" and w[0]["round_trips"] == len(rt.rtt_ms)
    assert w[0]["p99_ms"] == pytest.approx(2.0) and w[0]["worst_5s_p99_ms"] == 11.0
    fault = SimpleNamespace(t_s=3.0, restored_s=3.3)  # 3.0 to 5.3 s of the soak: states 600 to 1059, 803 unused
    w = rtt_windows(reports, 10.0, [fault], recorded=rt, t0_s=t0_s)
    assert w[0]["round_trips_left_out"] == 459 and w[0]["round_trips"] == len(rt.rtt_ms) - 459


@pytest.mark.long
def test_a_three_minute_soak_under_faults_meets_every_bound_and_outlives_its_recorder(tmp_path):
    """CI's soak: three minutes with a fault every 20 s on average, the recording split every 5 MB,
    and the recorder killed at 160 s (as the OOM killer would): every bound holds on what it
    recorded, and the machine's loops do not notice it going."""
    out = tmp_path / "soak"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "soak", "--duration", "3m", "--chaos",
                           "--chaos-every-s", "20", "--split-mb", "5", "--kill-recorder-at-s", "160",
                           "--out", str(out), "--port", "7477", "--can-port", "43151", "--http-port", "8099"],
                          capture_output=True, text=True, timeout=400)
    summary = json.loads((out / "soak.json").read_text())
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]
    assert summary["unrecovered_trips"] == summary["unlatched_trips"] == summary["missing_states"] == 0
    assert len(summary["injections"]) >= 4 and len(summary["trips"]) >= 4  # the faults were there, and tripped
    assert all(x["to_neutral_ms"] is not None and x["to_neutral_ms"] < 150.0 for x in summary["trips"]
               if x["injected"])
    assert set(summary["processes"]) == {"record", "slave", "sim", "display", "master"}
    windows = summary["rtt_windows"]  # 60 s each: p99 of every recorded round trip, most states'
    assert len(windows) == 3 and all(w["source"] == "recorded round trips" for w in windows)
    assert all(w["round_trips"] > 30 * SLAVE_HZ for w in windows[:2]) and windows[2]["round_trips"] > 20 * SLAVE_HZ  # to 160 s
    assert (out / "soak.md").read_text().count("|") > 20 and (out / "soak.png").read_bytes()[:4] == b"\x89PNG"
    # The recorder: seen going within seconds, its files complete but the one it was writing, and
    # every state in them from its first to its last; the slave went on at its rate.
    assert summary["recorder_alarm_s"] is not None and 160.0 <= summary["recorder_alarm_s"] <= 165.0
    rec = summary["recording"]
    assert len(rec["files"]) >= 2 and all(rec["files_complete"][:-1]) and rec["missing_states"] == 0
    assert rec["states_published"] > 150 * SLAVE_HZ  # the slave ran all along, at its rate
    assert rec["states_published"] - rec["after_the_recorder_died"] > 140 * SLAVE_HZ  # recorded until it died at 160 s
    assert rec["after_the_recorder_died"] > 15 * SLAVE_HZ  # the slave went on publishing
    slave = summary["loops"]["slave"]
    assert slave["after_kill"]["period_p99_ms"] <= 2.0 * slave["before_kill"]["period_p99_ms"]
