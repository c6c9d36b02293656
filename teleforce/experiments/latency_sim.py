"""One latency condition in simulated time: the paper's scenario with a delayed, lossy network.

The machine, the slave's servo and fail-safe latch, the master's reaction law and the operator
(scripted intention through the hand–stick model of ``master.arm_model``) run in one process;
commands and states cross two ``common.impairment`` links (datagrams, or an in-order stream as
Zenoh's TCP is), so they arrive late, out of order, in bursts or not at all, as the live relay
would deliver them; or a link profile's schedule (``teleforce.lab.profiles``). The slave keeps
only commands newer than the newest it received and runs the deployed slave's playout buffer
(``slave.playout``), command timeout (``common.link_timeout``) and RTT budget; the master measures
the round trip from the echo, as the live system does (``common.latency.LinkMonitor``), and drops
enable on a stale state stream as the station does (its own ``LinkTimeout`` and
``master.safety.OperatorLatch``; the operator presses enable again). Seeded:
a condition and trial give the same result every run.

Controls: ``conventional`` and ``improved`` are the paper's; ``guarded`` is improved with the
slave's grasp guard (``slave.grasp_guard``): each command says which state the master had last
received, and a contact the operator has not seen yet stops the closing 2 mm past d*;
``mediated`` is guarded with the master's local grasp model (``master.mediated``: T_r from the
grasp as the operator's own commands make it now, the object's class from the measured states)
and a passivity controller on the stick (``master.passivity``).
"""

from __future__ import annotations

import heapq
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from common.axes import AXES, GLOVE
from common.glove import normalised_distance
from common.config import require
from common.impairment import Channel, Impairment, Schedule
from common.latency import LinkMonitor
from common.messages import State
from common.link_timeout import LinkTimeout, LinkTimeoutConfig
from master.arm_model import ArmConfig, ArmModel, PassivityObserver, oscillation_energy
from master.controls import CONTROLS
from master.core import MasterConfig
from master.mediated import MediatedReaction
from master.passivity import PassivityConfig, PassivityController
from common.law_config import ControlLawConfig
from master.operator_sim import ScriptedOperator, StepwiseSqueeze
from master.reaction import AxisReaction
from master.safety import OperatorLatch
from master.scenario import GraspRecord, paper_scenario, stepwise_figures, stepwise_peaks
from slave.grasp_guard import GraspGuard, GuardConfig, guarded_spool
from slave.playout import PlayoutBuffer, PlayoutConfig
from slave.safety import RUNNING, SafetyLatch
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo
from slave.sim.machine import ObjectDoesNotFit, SimulatedMachine
from slave.sim.plant import MachineConfig
from teleforce.experiments.links import LinkModel, link_round_trip_p50_ms, sender

PERIOD_S = 0.01
STATE_TIMEOUT_S = 0.1
MAX_SIM_S = 150.0
_STEPWISE = StepwiseSqueeze("C4")
STEP_PERIOD_S, STEPWISE_LABEL = _STEPWISE.squeeze_s + _STEPWISE.hold_s, _STEPWISE.label
STEPS = _STEPWISE.max_steps  # the squeezes; the hold after the last is not a step
# The hand (master.arm_model) follows the operator's intention a reaction time late and then
# settles: from the approach's stick to the grasp's takes about 0.4 s, 6–8 cm of closing at the
# approach's speed. Slowing 8 cm before the object, the glove meets it at the grasp's slow speed
# (the paper's grasps are all slow); at the scripted operator's 4 cm it hit the foam at about
# half stick, and the foam's compression when felt measured the approach, not the control.
HAND_APPROACH_M = 0.08


@dataclass(frozen=True, slots=True)
class Condition:
    control: str
    delay_ms: float  # added round-trip time: each direction is delayed by half of it
    jitter_ms: float = 0.0  # standard deviation of each direction's extra delay
    loss: float = 0.0  # 0..1
    trial: int = 0
    rtt_budget_ms: float = 250.0
    model: LinkModel = LinkModel()
    cmd_timeout: LinkTimeoutConfig = LinkTimeoutConfig()  # the slave's (common.link_timeout)
    # the master's, that drops enable (master.core: in time alone, within its maximum)
    state_timeout: LinkTimeoutConfig = MasterConfig().state_timeout
    playout: PlayoutConfig = PlayoutConfig()  # the slave's playout buffer (slave.playout)
    # A link profile (teleforce.lab.profiles): its schedule, delays as round trips, in place of the
    # constant delay, jitter and loss above (which then only label the condition).
    profile: str = ""
    schedule: Schedule | None = None


@dataclass(frozen=True, slots=True)
class _Cmd:
    seq: int
    stamp_s: float
    y_m: float
    enable: bool
    rtt_ms: float
    state_seq: int = -1  # the newest state the master had received when it sent this


@dataclass(frozen=True, slots=True)
class _State:
    seq: int
    stamp_s: float
    cmd_seq: int
    cmd_stamp_s: float
    cmd_rx_s: float
    ydot_s_mps: float
    f_s_n: float
    d_m: float
    running: bool
    guard_holding: bool = False
    contact_d_m: float = -1.0
    recent: tuple[tuple[int, float], ...] = ()  # (seq, s before this state it arrived), as State.recent_seqs


def run_condition(cond: Condition, law: ControlLawConfig, arm: ArmConfig | None = None,
                  keep_trace: bool = False, plant: MachineConfig | None = None, scenario=None) -> dict:
    seed = cond.trial
    mode, guarded, mediated = CONTROLS[cond.control]
    law = replace(law, mode=mode)
    guard = GraspGuard(GuardConfig(), law) if guarded else None
    if cond.schedule is not None:
        schedule = cond.schedule.round_trip_halved()
    else:
        schedule = Schedule.constant(Impairment(
            delay_ms=cond.delay_ms / 2.0, jitter_ms=cond.jitter_ms, loss=cond.loss,
            jitter_shape=cond.model.jitter_shape, loss_burst_packets=cond.model.loss_burst_packets))
    up = sender(cond.model.link, Channel(schedule, seed=2 * seed + 1))
    down = sender(cond.model.link, Channel(schedule, seed=2 * seed + 2))
    machine = SimulatedMachine(plant, seed=seed)
    objects = machine.cfg.objects()
    glove_cyl = machine.cfg.glove.geometry
    servo = VelocityServo(ServoConfig())
    estimator = VelocityEstimator(EstimatorConfig())
    latch = SafetyLatch()
    timeout = LinkTimeout(cond.cmd_timeout)
    state_timeout = LinkTimeout(cond.state_timeout)
    operator_latch = OperatorLatch()  # the master's: enable dropped on stale states until re-enabled
    enable_in = False  # the operator's enabling device: pressed again whenever the station dropped enable
    playout: PlayoutBuffer[tuple[_Cmd, float]] = PlayoutBuffer(cond.playout)
    newest_seq = -1
    reaction = AxisReaction(law)
    link = LinkMonitor(recent=State.RECENT)
    arrived: deque[tuple[int, float]] = deque(maxlen=State.RECENT)  # the slave's arrivals since its last state
    arm_model = ArmModel(arm or ArmConfig(), PERIOD_S)
    passivity = PassivityObserver()
    mmt = MediatedReaction(law) if mediated else None  # the master's local model and Fig. 5 on measured states
    tdpa = PassivityController(PassivityConfig(arm_model.cfg.tau_0r_nm, arm_model.cfg.lever_m)) if mediated else None
    steps = paper_scenario({n: o.width_m for n, o in objects.items()}, scenario, mode, approach_m=HAND_APPROACH_M)
    op = ScriptedOperator([s.gesture for s in steps])
    record = GraspRecord(op.cfg.perception_threshold)

    up_q: list = []
    down_q: list = []
    cmd: _Cmd | None = None
    cmd_rx_s = -1.0
    state: _State | None = None
    state_rx_s = -1.0
    t_r = 0.0
    seq = 0
    trips = 0
    trip_causes: dict[str, int] = {}
    placed: str | None = None
    y_trace, tr_trace, t_trace, phase_trace = [], [], [], []
    foam_peak_m = 0.0  # the foam's deepest compression in its grasp (C3), felt or not
    stepwise: list[tuple[float, float]] = []  # (t, T_r) in C4
    rtts_ms: list[float] = []  # every round trip the master measured (the report's histograms)
    # What the link gave each message: (arrival, delay) of the commands, (sent, delay) of the states
    link_up: list[tuple[float, float]] = []
    link_down: list[tuple[float, float]] = []
    t = 0.0
    while not op.done and t < MAX_SIM_S:
        step = steps[min(op.index, len(steps) - 1)]
        if step.object != placed:
            try:
                machine.place_object(objects[step.object] if step.object else None)
                placed = step.object
            except ObjectDoesNotFit:
                pass  # the glove is not open enough yet: the next cycle tries again
        # ---- machine side: the slave's cycle --------------------------------------------
        stroke, p_c, p_r = machine.sense()
        ydot = estimator.update(float(stroke[GLOVE]), PERIOD_S)
        f_s = glove_cyl.driving_force_n(float(p_c[GLOVE]), float(p_r[GLOVE]))
        d = machine.cfg.linkage.finger_distance_m(float(stroke[GLOVE]))
        while up_q and up_q[0][0] <= t:
            arrival, _, c = heapq.heappop(up_q)
            arrived.append((c.seq, arrival))
            if c.seq > newest_seq:  # older than the newest received: dropped, as the slave does
                newest_seq = c.seq
                # as the slave: after a stop from running the gaps are the fault's and teach nothing
                timeout.on_message(arrival, c.stamp_s, c.rtt_ms * 1e-3, learn=not latch.stopped_from_running)
                playout.push(arrival, c.stamp_s, (c, arrival), urgent=not c.enable)
        due = playout.pop(t)
        if due is not None:
            cmd, cmd_rx_s = due
        faults = []
        if cmd is None or timeout.expired(t, cmd.y_m):
            faults.append("cmd_timeout")
        elif cmd.rtt_ms > cond.rtt_budget_ms:
            faults.append("rtt_budget")
        elif not cmd.enable:
            faults.append("enable_released")
        transition = latch.update(tuple(faults), _as_command(cmd), cmd.seq if cmd else -1)
        if transition is not None and transition.state != RUNNING and t > 1.0:
            trips += 1
            for cause in transition.reasons:
                trip_causes[cause] = trip_causes.get(cause, 0) + 1
        running = latch.state == RUNNING
        if guard is not None:
            guard.observe(t, seq, ydot, f_s, d)
        if not running:
            spool = 0.0
            servo.reset()
        elif guard is not None:
            spool, _ = guarded_spool(guard, servo, cmd.y_m, cmd.state_seq, d, ydot, PERIOD_S)
        else:
            spool = servo.update(cmd.y_m, ydot, PERIOD_S)
        machine.command([spool] + [0.0] * (len(AXES) - 1))
        s = _State(seq, t, cmd.seq if cmd else -1, cmd.stamp_s if cmd else 0.0, cmd_rx_s, ydot, f_s, d, running,
                   guard is not None and guard.holding,
                   guard.d_star_m if guard is not None and guard.contact_seq is not None else -1.0,
                   tuple((k, t - at) for k, at in arrived))
        arrived.clear()
        arrival = down(t, 400)
        if arrival is not None:
            heapq.heappush(down_q, (arrival, seq, s))
            link_down.append((t, arrival - t))
        # ---- operator station: the master's cycle ---------------------------------------
        fresh_states: list[tuple[float, _State]] = []  # this cycle's, in order: the master reads each
        while down_q and down_q[0][0] <= t:
            arrival, _, st = heapq.heappop(down_q)
            # Every state that arrives feeds the monitor, an overtaken one too; it measures each
            # command's round trip once, from the first state that reports its arrival
            # (common.latency.LinkMonitor).
            rtts_ms += link.on_state(arrival, st.cmd_seq, st.cmd_stamp_s, st.cmd_rx_s, st.stamp_s, st.cmd_seq >= 0,
                                     st.recent)
            if state is None or st.seq > state.seq:
                state, state_rx_s = st, arrival
                fresh_states.append((arrival, st))
                state_timeout.on_message(arrival, st.stamp_s, link.last_rtt_ms * 1e-3)
        y_m = cmd_y = arm_model.x_m / arm_model.cfg.y_0m_m
        if mmt is not None:
            for rx_s, st in fresh_states:
                mmt.on_state(rx_s, st.stamp_s, st.cmd_seq, st.d_m, st.f_s_n, st.ydot_s_mps, st.guard_holding, cmd_y,
                             st.contact_d_m, st.cmd_stamp_s if st.cmd_seq >= 0 else 0.0)
            sample = mmt.step(t, PERIOD_S, cmd_y)
            if sample is not None:
                pred = mmt.prediction
                t_r = tdpa.step(sample.t_r, arm_model.v_mps, PERIOD_S)
                record.add(step.gesture.phase, t, t_r, sample.k_tm, sample.object_class, sample.d_star_m,
                           sample.f_s_star_n, pred.d_m, normalised_distance(pred.d_m), pred.f_s_n,
                           machine.object_compression_m())
        elif fresh_states:  # the newest of them is ``state``
            sample = reaction.step(state_rx_s, cmd_y, state.ydot_s_mps, state.f_s_n, state.d_m)
            t_r = sample.t_r
            D = normalised_distance(state.d_m)
            record.add(step.gesture.phase, t, t_r, sample.k_tm, sample.object_class, sample.d_star_m,
                       sample.f_s_star_n, state.d_m, D, state.f_s_n, machine.object_compression_m())
        stale = state_timeout.expired(t)  # the station's: it drops enable (no state yet: expired)
        # torque from the last state only while fresh; mediated, the model bridges what the timeout allows
        fresh = state is not None and (t - state_rx_s <= STATE_TIMEOUT_S or (mmt is not None and not stale))
        torque = t_r if fresh else 0.0
        seen_d = state.d_m if state is not None else machine.cfg.linkage.d_open_m
        view_d_m = mmt.model.view_d_m() if mmt is not None else None
        if view_d_m is not None:
            seen_d = view_d_m  # mediated: the station shows the model's glove, now
        if state is not None and not state.running:
            intent = 0.0  # a stopped machine waits for the sticks at centre: the operator centres them
        else:
            intent = op.command(t, torque, seen_d)
        y_m = arm_model.step(intent, torque)
        passivity.add(arm_model.motor_force_n(torque), arm_model.v_mps, PERIOD_S)
        seq += 1
        enable_in = not (operator_latch.need_reenable and enable_in)  # let go, then press again
        enable = operator_latch.update(enable_in, False, not stale).enable
        c = _Cmd(seq, t, y_m, enable, link.last_rtt_ms, state.seq if state is not None else -1)
        link.on_command(seq, t)
        arrival = up(t, 100)
        if arrival is not None:
            heapq.heappush(up_q, (arrival, seq, c))
            link_up.append((arrival, arrival - t))
        if mmt is not None:
            mmt.on_command(seq, y_m, PERIOD_S)
        if step.gesture.phase.startswith("C"):
            y_trace.append(y_m)
        if isinstance(step.gesture, StepwiseSqueeze):
            stepwise.append((t, torque))
        if keep_trace:
            t_trace.append(t)
            tr_trace.append(torque)
            phase_trace.append(step.gesture.phase)
        machine.advance(PERIOD_S)
        if step.gesture.phase == "C3":
            foam_peak_m = max(foam_peak_m, machine.object_compression_m())
        t += PERIOD_S

    grasps = record.summary()
    peaks = stepwise_peaks(stepwise, STEP_PERIOD_S)[:STEPS]
    foam = grasps["foam"]["felt_at"]
    rtt = link.rtt_lifetime.summary()
    result = {
        "profile": cond.profile, "delay_ms": cond.delay_ms, "jitter_ms": cond.jitter_ms, "loss_pct": cond.loss * 100.0,
        "link": cond.model.link,
        "control": cond.control, "trial": cond.trial,
        "rtt_p50_ms": rtt.get("p50", float("nan")), "rtt_p99_ms": rtt.get("p99", float("nan")),
        "link_rtt_p50_ms": link_round_trip_p50_ms(link_up, link_down),
        "link_median_sum_ms": sum(float(np.median([d for _, d in x])) * 1e3 if x else float("nan")
                                  for x in (link_up, link_down)),  # the two directions' medians added
        "foam_compression_felt_m": foam["object_compression_m"] if foam else float("nan"),
        "foam_felt_t_s": foam["t_s"] if foam else float("nan"),
        "foam_k_tm": grasps["foam"]["k_tm"] if foam else float("nan"),
        "foam_peak_compression_m": foam_peak_m,
        **stepwise_figures(peaks, op.cfg.perception_threshold),
        "peak_torque": float(max((abs(x) for x in tr_trace), default=0.0)) if keep_trace else float("nan"),
        "oscillation_energy": oscillation_energy(np.array(y_trace), PERIOD_S),
        "passivity_min_j": passivity.min_j,
        "failsafe_trips": trips,
        "trip_causes": ";".join(f"{k}:{v}" for k, v in sorted(trip_causes.items())),
        "cmd_timeout_longest_ms": round(timeout.longest_s * 1e3, 1),
        "playout_deepest_ms": round(playout.deepest_s * 1e3, 1),
        "guard_holds": guard.held if guard is not None else 0,
        "tdpa_dissipated_j": tdpa.dissipated_j if tdpa is not None else 0.0,
        "completed": op.done,
        "sim_time_s": round(t, 2),
    }
    if keep_trace:
        result["trace"] = {"t_s": t_trace, "T_r": tr_trace, "phase": phase_trace,
                           "rtt_ms": rtts_ms}
    return result


def _as_command(c: _Cmd | None):
    """The latch reads enable, estop, seq and the sticks of a command."""
    if c is None:
        return None
    from common.messages import Command

    return Command(seq=c.seq, master="sim", stamp_ns=0, y_m=(c.y_m, 0.0, 0.0, 0.0), enable=c.enable, estop=False,
                   rtt_ms=max(-1.0, c.rtt_ms))
