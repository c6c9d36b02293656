"""The slave's grasp guard: it only stops a commanded closing, and only until the master saw the contact."""

import csv
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st

from common.law_config import ControlLawConfig
from common.messages import Command
from slave.can_codec import CanCodec, ValveStatus
from slave.core import SlaveConfig, SlaveCore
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
        held = guard.holds(y_m, seen, d)
        if y_m <= 0.0:
            assert not held  # opening and neutral pass unchanged
        if guard.contact_seq is None or seen >= guard.contact_seq:
            assert not held  # no contact, or the master has seen it: the squeeze goes through


def test_the_guard_holds_a_closing_the_master_has_not_seen():
    guard = GraspGuard(GuardConfig(past_contact_m=0.01), LAW)
    d = 0.30
    for k in range(20):  # free closing, then a contact: the force jumps past f_pre
        f_s = 1000.0 if k < 10 else 6000.0
        guard.observe(0.01 * k, k, 0.03, f_s, d)
        d -= 0.002
    assert guard.contact_seq == 10
    assert guard.holds(0.5, 5, d)  # the master's command saw state 5: not yet the contact
    assert not guard.holds(0.5, 10, d)  # it saw the contact: through
    assert not guard.holds(-0.5, 5, d)  # opening is never held
    assert not guard.holds(0.5, 5, guard.d_star_m - 0.005)  # within the allowance past d*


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


MS = 1_000_000
CODEC = CanCodec()


def _frames(core, now_ns, stroke_m, p_c_pa, p_r_pa):
    for frame_id, data in CODEC.encode_sensors([stroke_m, 0.1, 0.1, 0.1], [p_c_pa, 1e6, 1e6, 1e6],
                                               [p_r_pa, 1e6, 1e6, 1e6]):
        core.on_frame(now_ns, frame_id, data, now_ns * 1e-9)
    status = ValveStatus((0.0,) * 4, "active", 0, 0)
    core.on_frame(now_ns, CODEC.VALVE_STATUS, CODEC.encode_valve_status(status), now_ns * 1e-9)


def _cmd(seq, y, state_seq, others=(0.2, -0.2, 0.1)):
    return Command(seq=seq, master="m", stamp_ns=seq, y_m=(y, *others), enable=True, estop=False,
                   rtt_ms=0.5, state_seq=state_seq, guard=True)


def _running_core(creep=0.0):
    core = SlaveCore(SlaveConfig(guard=GuardConfig(creep=creep)), CODEC)
    _frames(core, 0, 0.15, 0.5e6, 0.3e6)
    core.on_command(0, _cmd(1, 0.0, -1, others=(0.0, 0.0, 0.0)).encode())  # enable with every stick at centre
    assert core.step(MS, 0.005)[1].state == "running"
    return core


slave_cycle = st.tuples(
    st.floats(0.0, 0.25),  # glove stroke
    st.floats(0.0, 20e6), st.floats(0.0, 20e6),  # chamber pressures
    st.floats(-1.0, 1.0),  # the operator's glove command
    st.integers(-1, 300),  # the state it saw
)


@settings(max_examples=200, deadline=None)
@given(st.lists(slave_cycle, min_size=1, max_size=120), st.sampled_from([0.0, 0.3]))
def test_the_slave_with_the_guard_applies_a_spool_between_neutral_and_the_commanded_one(cycles, creep):
    core = _running_core(creep)
    running = 0
    for k, (stroke, p_c, p_r, y, seen) in enumerate(cycles, start=1):
        now = (1 + 5 * k) * MS
        _frames(core, now, stroke, p_c, p_r)
        core.on_command(now, _cmd(k + 1, y, seen).encode())
        applied, _ = core.step(now + MS, 0.005)
        commanded = core.commanded_spools
        assert applied[1:] == commanded[1:]  # the other axes are never touched
        # the glove: what the servo asked, or less of it the same way (neutral, or the guard's creep)
        assert applied[0] * commanded[0] >= 0.0 and abs(applied[0]) <= abs(commanded[0])
        if creep == 0.0:
            assert applied[0] in (0.0, commanded[0])
        if applied[0] != commanded[0]:
            assert y > 0.0  # only a closing is ever held
        running += core.latch.state == "running"
        core.state(now + 2 * MS)
    assert running > 0  # the property was checked on a moving machine


def test_the_slave_holds_a_closing_on_an_unseen_contact_until_a_command_saw_it():
    core = _running_core()
    stroke, held = 0.15, []
    for k in range(2, 60):  # closing at Y_m 0.5; from cycle 20 the glove pushes on something hard
        now = 5 * k * MS
        stroke += 0.0005
        p_c = 8e6 if k >= 20 else 1.2e6
        _frames(core, now, stroke, p_c, 0.3e6)
        core.on_command(now, _cmd(k, 0.5, 5, others=(0.0, 0.0, 0.0)).encode())  # the master is still on state 5
        spools, _ = core.step(now + MS, 0.005)
        held.append(spools[0] == 0.0 and core.commanded_spools[0] > 0.0)
        core.state(now + 2 * MS)
    assert not any(held[:18]) and any(held)  # free closing passes; the unseen contact is held
    seen = core.guard.contact_seq
    _frames(core, 61 * 5 * MS, stroke, 8e6, 0.3e6)
    core.on_command(61 * 5 * MS, _cmd(61, 0.5, seen, others=(0.0, 0.0, 0.0)).encode())  # a command that saw it
    spools, _ = core.step(61 * 5 * MS + MS, 0.005)
    assert spools[0] == core.commanded_spools[0] > 0.0


def test_a_contact_back_after_a_pause_is_a_new_one_the_master_must_see():
    """A brief reaction on the approach, the guard's hold stopping the glove short of the object
    (T = 0, the classifier still holding the grasp), then the real contact: its squeeze waits for
    a command issued after the master saw the real one, not the first."""
    guard = GraspGuard(GuardConfig(past_contact_m=0.01), LAW)  # a new contact after 0.1 s at T = 0
    d = 0.30
    forces = [1000.0] * 5 + [6000.0] * 2 + [1000.0] * 15 + [6000.0] * 10  # T = 0 for 0.15 s: < the release hold
    for k, f_s in enumerate(forces):
        guard.observe(0.01 * k, k, 0.03, f_s, d)
        d -= 0.002
    assert guard.contact_seq == 22, guard.contact_seq  # the second onset; since, the glove closed 2 cm
    assert guard.holds(0.5, 10, d)  # saw the first reaction only: held
    assert not guard.holds(0.5, 22, d)  # saw the real contact: through
