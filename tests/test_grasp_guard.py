"""The slave's grasp guard: it only stops a commanded closing, and only until the master saw the contact."""

import csv
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st

from common.law_config import ControlLawConfig
from common.messages import Command
from slave.devices import devices_for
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
def test_the_guard_only_ever_passes_less_of_a_closing(cycles):
    guard = GraspGuard(GuardConfig(), LAW)
    for k, (ydot, f_s, d, y_m, seen) in enumerate(cycles):
        guard.observe(0.01 * k, k, ydot, f_s, d)
        y = guard.limit(y_m, seen, d, 0.01)
        if y_m <= 0.0:
            assert y == y_m  # opening and neutral pass unchanged
        else:
            assert 0.0 <= y <= y_m  # a closing: as commanded, slowed, or held
        if guard.holding:
            assert guard.awaited is not None and seen < guard.awaited[0]  # only a contact the master has not seen


def _contact(guard, forces, d=0.30, step_m=0.002):
    for k, f_s in enumerate(forces):
        guard.observe(0.01 * k, k, 0.03, f_s, d)
        d -= step_m
    return d


def test_the_guard_holds_a_closing_the_master_has_not_seen():
    guard = GraspGuard(GuardConfig(past_contact_m=0.01), LAW)
    d = _contact(guard, [1000.0] * 10 + [6000.0] * 10)  # free closing, then the force jumps past f_pre
    assert guard.contact_seq == 10
    assert guard.limit(0.5, 5, guard.d_star_m - 0.005, 0.01) == 0.5  # within the allowance past d*
    assert guard.limit(-0.5, 5, d, 0.01) == -0.5  # opening is never held
    assert guard.limit(0.5, 5, d, 0.01) == 0.0 and guard.holding  # the command saw state 5: held
    y = [guard.limit(0.5, 10, d, 0.01) for _ in range(30)]  # it saw the contact: through, rising smoothly
    assert not guard.holding and 0.0 < y[0] < 0.05 and y[-1] == 0.5
    assert all(b - a <= GuardConfig().release_rate_per_s * 0.01 + 1e-12 for a, b in zip(y, y[1:]))


def test_a_held_soft_object_stays_one_contact():
    """Held still, a soft object pushes back less than f_pre (T = 0): neither the hold nor the
    squeeze after it may start a new contact, which would stop the squeeze again."""
    guard = GraspGuard(GuardConfig(), LAW)
    d = _contact(guard, [1000.0] * 5 + [6000.0] * 3)
    first = guard.contact_seq
    for k in range(8, 60):  # held: the force relaxes, d stays
        guard.observe(0.01 * k, k, 0.0, 300.0, d)
    for k in range(60, 80):  # the master saw it; the squeeze resumes and the force rises again
        guard.observe(0.01 * k, k, 0.03, 6000.0, d)
        d -= 0.002
    assert guard.contact_seq == first
    assert guard.limit(0.5, first, d, 0.01) > 0.0


def test_a_reaction_on_the_approach_does_not_let_the_real_contact_through_unseen():
    """A brief reaction on the approach, the glove then closing on with no force past the deepest
    point of it, then the real contact: its squeeze waits for a command that saw the real one."""
    guard = GraspGuard(GuardConfig(), LAW)
    forces = [1000.0] * 5 + [6000.0] * 2 + [1000.0] * 15 + [6000.0] * 10  # 3 cm of free closing between
    d = _contact(guard, forces)
    assert guard.contact_seq == 22, guard.contact_seq
    assert guard.limit(0.5, 10, d, 0.01) == 0.0  # saw the first reaction only: held
    assert guard.limit(0.5, 22, d, 0.01) > 0.0  # saw the real contact: through


def test_a_reaction_shorter_than_confirm_s_is_no_contact():
    """The piston's own transient as the operator slows the stick: T > 0 for one 10 ms cycle."""
    guard = GraspGuard(GuardConfig(), LAW)
    d = _contact(guard, [1000.0] * 5 + [6000.0] + [1000.0] * 5)
    assert guard.contact_seq is None and guard.limit(0.5, 0, d, 0.01) == 0.5
    _contact(guard, [1000.0] * 5 + [6000.0] * 3)
    assert guard.contact_seq == 5  # held this long it is one, from its first state


def test_reopening_ends_the_contact():
    guard = GraspGuard(GuardConfig(), LAW)
    _contact(guard, [1000.0] * 5 + [6000.0] * 3)
    guard.observe(1.0, 100, -0.03, -500.0, guard.d_star_m + 0.01)
    assert guard.contact_seq is None


def test_guarded_control_feels_the_foam_sooner_over_a_delayed_link(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "latency", "--simulated",
                           "--link", "datagram", "--out", str(tmp_path), "--delays", "0,600", "--loss", "5",
                           "--jitter-ms", "10",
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
DEVICES = devices_for(None)


def _frames(core, now_ns, stroke_m, p_c_pa, p_r_pa):
    for frame_id, data, _ in (DEVICES.sensor_frames([stroke_m, 0.1, 0.1, 0.1], [p_c_pa, 1e6, 1e6, 1e6],
                                                    [p_r_pa, 1e6, 1e6, 1e6])
                              + DEVICES.status_frames(["active"] * 4, (0.0,) * 4, 0)):
        core.on_frame(now_ns, frame_id, data, now_ns * 1e-9)


def _cmd(seq, y, state_seq, others=(0.2, -0.2, 0.1)):
    return Command(seq=seq, master="m", stamp_ns=seq, y_m=(y, *others), enable=True, estop=False,
                   rtt_ms=0.5, state_seq=state_seq, guard=True)


def _running_core(creep=0.0):
    core = SlaveCore(SlaveConfig(guard=GuardConfig(creep=creep)), DEVICES)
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
        # the glove: what the servo asked for the operator's command, or less of it the same way
        assert applied[0] * commanded[0] >= 0.0 and abs(applied[0]) <= abs(commanded[0])
        if applied[0] != commanded[0]:
            assert y > 0.0  # only a closing is ever slowed or held
        if core.state(now + 2 * MS).guard_holding and creep == 0.0:
            assert applied[0] == 0.0  # held: neutral
        running += core.latch.state == "running"
    assert running > 0  # the property was checked on a moving machine


def test_the_slave_holds_a_closing_on_an_unseen_contact_until_a_command_saw_it():
    core = _running_core()
    stroke, held, contacts = 0.15, [], []
    for k in range(2, 60):  # closing at Y_m 0.5; from cycle 20 the glove pushes on something hard
        now = 5 * k * MS
        stroke += 0.0005
        p_c = 8e6 if k >= 20 else 1.2e6
        _frames(core, now, stroke, p_c, 0.3e6)
        core.on_command(now, _cmd(k, 0.5, 5, others=(0.0, 0.0, 0.0)).encode())  # the master is still on state 5
        spools, _ = core.step(now + MS, 0.005)
        held.append(spools[0] == 0.0 and core.commanded_spools[0] > 0.0)
        contacts.append(core.state(now + 2 * MS).contact_d_m)
    assert not any(held[:18]) and any(held)  # free closing passes; the unseen contact is held
    assert contacts[:17] == [-1.0] * 17  # no contact yet: none reported
    state = core.state(60 * 5 * MS)
    assert state.guard_holding  # and the state says so, with the contact's d* from the slave's own cycles
    assert state.contact_d_m == core.guard.d_star_m > 0.0
    seen, glove = core.guard.contact_seq, []
    for k in range(61, 121):  # commands that saw it: the closing goes through, rising over 0.25 s
        _frames(core, k * 5 * MS, stroke, 8e6, 0.3e6)
        core.on_command(k * 5 * MS, _cmd(k, 0.5, seen, others=(0.0, 0.0, 0.0)).encode())
        spools, _ = core.step(k * 5 * MS + MS, 0.005)
        glove.append((spools[0], core.commanded_spools[0]))
    assert not core.state(121 * 5 * MS).guard_holding
    assert all(0.0 <= a <= c for a, c in glove) and any(0.0 < a < c for a, c in glove)  # rising, under the command
    assert glove[-1][0] == glove[-1][1] > 0.0  # then as commanded


def test_under_the_classified_reading_the_guard_awaits_fig5s_decision():
    """A soft object: the operator feels it only once Fig. 5 calls it soft, d_t past d*, so the
    glove may close that far as commanded, and at most ``past_contact_m`` beyond until a command
    that saw the deciding state arrives; under reading contact it holds past the contact itself."""
    cfg = GuardConfig(past_contact_m=0.004)
    soft = [1500.0] * 10 + [1950.0 + 20.0 * k for k in range(30)]  # past f_pre (1.93 kN), then 10 N per mm
    classified, contact = GraspGuard(cfg, LAW), GraspGuard(cfg, ControlLawConfig(noticeable_torque="contact"))
    for guard in (classified, contact):
        d = 0.30
        for k, f_s in enumerate(soft):
            guard.observe(0.01 * k, k, 0.03, f_s, d)
            d -= 0.002
    d_star = classified.d_star_m
    seq, d_decided = classified.awaited
    assert seq > classified.contact_seq and d_star - d_decided > LAW.d_t_m
    assert contact.awaited == (contact.contact_seq, d_star)
    past_contact = d_star - 0.01  # 1 cm in: held under reading contact, free under classified
    assert contact.limit(0.5, contact.contact_seq - 1, past_contact, 0.01) == 0.0
    assert classified.limit(0.5, seq - 1, past_contact, 0.01) == 0.5  # saw the contact, not the decision
    assert classified.limit(0.5, seq - 1, d_decided - 0.005, 0.01) == 0.0 and classified.holding
    assert classified.limit(0.5, seq, d_decided - 0.005, 0.01) > 0.0  # it saw the decision: through
