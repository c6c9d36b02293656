"""The slave's grasp guard: it only slows or stops a commanded closing, and only until the master saw the contact."""

import csv
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st

from common.law_config import ControlLawConfig
from slave.grasp_guard import GraspGuard, GuardConfig

LAW = ControlLawConfig()

cycle = st.tuples(
    st.floats(-0.1, 0.1),  # ẏ_s
    st.floats(-8e3, 12e3),  # f_s
    st.floats(-0.1, 0.76),  # d
    st.floats(-1.0, 1.0),  # the operator's Y_m
    st.integers(-1, 400),  # the state the command saw
)


@settings(max_examples=300, deadline=None)
@given(st.lists(cycle, min_size=1, max_size=200))
def test_the_guard_never_moves_a_valve_by_itself(cycles):
    guard = GraspGuard(GuardConfig(), LAW)
    for k, (ydot, f_s, d, y_m, seen) in enumerate(cycles):
        guard.observe(0.01 * k, k, ydot, f_s, d)
        out = guard.limit(y_m, seen, d)
        if y_m <= 0.0:
            assert out == y_m  # opening and neutral pass unchanged
        else:
            assert 0.0 <= out <= y_m  # a closing is slowed or stopped, never reversed or enlarged
        if guard.contact_seq is not None and seen >= guard.contact_seq:
            assert out == y_m  # once the master has seen the contact, the squeeze goes through


def test_the_guard_holds_a_closing_the_master_has_not_seen():
    guard = GraspGuard(GuardConfig(past_contact_m=0.01), LAW)
    d = 0.30
    for k in range(20):  # free closing, then a contact: the force jumps past f_pre
        f_s = 1000.0 if k < 10 else 6000.0
        guard.observe(0.01 * k, k, 0.03, f_s, d)
        d -= 0.002
    assert guard.contact_seq == 10
    assert guard.limit(0.5, 5, d) == 0.0  # the master's command saw state 5: not yet the contact
    assert guard.limit(0.5, 10, d) == 0.5  # it saw the contact: through
    assert guard.limit(-0.5, 5, d) == -0.5  # opening is never held
    assert guard.limit(0.5, 5, guard.d_star_m - 0.005) == 0.5  # within the allowance past d*


def test_guarded_control_feels_the_foam_sooner_over_a_delayed_link(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "latency", "--simulated",
                           "--out", str(tmp_path), "--delays", "0,600", "--loss", "5", "--jitter-ms", "10",
                           "--rtt-budget-ms", "2000", "--control", "improved,guarded"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with (tmp_path / "results.csv").open() as fh:
        rows = {(r["control"], float(r["delay_ms"])): r for r in csv.DictReader(fh)}
    comp = {k: float(r["foam_compression_felt_m"]) for k, r in rows.items()}
    assert comp[("guarded", 0.0)] == comp[("improved", 0.0)]  # without delay the guard never acts
    assert comp[("guarded", 600.0)] < 0.5 * comp[("improved", 600.0)]
    assert int(rows[("guarded", 600.0)]["guard_holds"]) > 0
    assert all(r["failsafe_trips"] == "0" and r["completed"] == "True" for r in rows.values())
    bad = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "latency", "--out", str(tmp_path / "x"),
                          "--control", "improved,guardd"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "guardd" in bad.stderr
