"""``teleforce master``: the operator-station process.

A fixed-rate loop (500 Hz): read the operator device, publish the command (every second cycle,
and at once on a change of enable or e-stop), take the newest state, run the reaction law on
each new state, hand the torque to the device (zero when the state is stale), publish a
latency report twice a second. With ``record`` set it also writes
the paper experiment's timeline.csv and the grasp summary, from what the master saw live.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path

from common.axes import AXES, GLOVE
from common.glove import D_OPEN_M
from common.glove import normalised_distance as _D
from common.keys import Keys
from common.messages import Event, LatencyReport, Reaction, SimObject
from common.rate import Rate, settle
from common.transport import ZenohConfig, open_session
from master.core import MasterConfig, MasterCore
from master.operator import OperatorDevice, PlacesObjects, ScriptedDevice, WorkDevice
from master.scenario import STICK_COLUMNS, GraspRecord, timeline_row, write_timeline
from master.work_script import summarise as work_summary
from master.work_script import timeline_row as work_row

log = logging.getLogger("teleforce.master")


def run_master(cfg: MasterConfig, zenoh_cfg: ZenohConfig, keys: Keys, device: OperatorDevice,
               stop: threading.Event, record: Path | None = None, exit_when_done: bool = False) -> dict:
    core = MasterCore(cfg)
    source = f"master/{cfg.master_id}"
    rows: list[dict] = []
    sticks: list[tuple[float, str, float]] = []  # (t_s, phase, Y_m) of every command: the stick's own rate
    scripted = device if isinstance(device, ScriptedDevice) else None
    hand = device if isinstance(device, PlacesObjects) else None  # asks the simulated machine for objects
    work = device if isinstance(device, WorkDevice) else None
    grasps = GraspRecord(scripted.op.cfg.perception_threshold if scripted else cfg.law.t_s)
    with open_session(zenoh_cfg) as session:
        cmd_pub = session.publisher(keys.cmd)
        state_inbox = session.inbox(keys.state)
        latency_pub = session.publisher(keys.latency("master"), real_time=False)
        event_pub = session.publisher(keys.event, real_time=False)
        object_pub = session.publisher(keys.sim_object, real_time=False)
        reaction_pub = session.publisher(keys.reaction, real_time=False)
        session.token(keys.alive("master", cfg.master_id))
        slaves_gone = session.departures(keys.alive_all("slave"))
        published_object: str | None = None
        last_object_put = 0.0
        rate = Rate(1.0 / cfg.rate_hz)
        last_report = time.monotonic()
        last_alarm = "no state"
        t0 = time.monotonic()
        done_at: float | None = None
        log.info("master %s: %s, control %s", cfg.master_id, zenoh_cfg.connect or zenoh_cfg.listen, cfg.control)
        settle()
        while not stop.is_set():
            now = rate.wait()
            now_ns = time.monotonic_ns()
            new_state = None
            while slaves_gone:
                log.info("slave gone (%s): its next run's states are new", slaves_gone.popleft())
                core.slave_gone()
            for payload, arrived_ns in state_inbox.take_all():
                new_state = core.on_state(arrived_ns, payload) or new_state
            d_m = core.state.d_m if core.state is not None else D_OPEN_M
            view_d_m = core.mediated.model.view_d_m() if core.mediated is not None else None
            if view_d_m is not None:
                d_m = view_d_m  # mediated: the station shows the model's glove, now
            op = device.read(now, d_m)
            if hand is not None:
                wanted = hand.wanted_object or ""
                if wanted != published_object or now - last_object_put >= 0.5:  # re-sent: survives a late start
                    object_pub.put(SimObject(wanted).encode())
                    published_object, last_object_put = wanted, now
            if core.command_due(op):
                cmd_pub.put(core.encode_sent(core.command(time.monotonic_ns(), op)))  # stamped as it leaves
                if record is not None and scripted is not None and not scripted.done:
                    sticks.append((now - t0, scripted.step.gesture.phase, op.y_m[GLOVE]))
            mediated = core.mediated is not None and core.state is not None
            if mediated:
                sample = core.react(now_ns, op.y_m[GLOVE])  # every cycle: the local model moves with the stick
            if new_state is not None:
                if not mediated:
                    sample = core.react(now_ns, op.y_m[GLOVE])
                core.react_axes(op.y_m)
                if reaction_pub.matching:  # a display or recorder listens (zenoh would drop it otherwise)
                    model_d = core.prediction.d_m if core.prediction is not None else -1.0
                    reaction_pub.put(Reaction(cfg.master_id, cfg.law.mode, new_state.seq, core.state_rx_ns,
                                              op.y_m[GLOVE], sample.gain, sample.f_pre_n, core.t_r, sample.k_tm,
                                              sample.object_class.value, max(-1.0, min(1.0, model_d))).encode())
                if record is not None and work is not None and not work.done:
                    rows.append(_work_row(core, now - t0, op.y_m, work))
                if record is not None and scripted is not None and not scripted.done:
                    step = scripted.step
                    s = new_state
                    t_s = now - t0
                    rows.append(timeline_row(cfg.control, step.object, step.gesture.phase, t_s, op.y_m[GLOVE],
                                             s.y_s_m[GLOVE], s.ydot_s_mps[GLOVE], s.f_s_n[GLOVE], s.d_m, _D(s.d_m),
                                             sample, step.gesture.label))
                    grasps.add(step.gesture.phase, t_s, core.t_r[GLOVE], sample.k_tm, sample.object_class,
                               sample.d_star_m, sample.f_s_star_n, s.d_m, _D(s.d_m), s.f_s_n[GLOVE])
            device.feedback(now, core.torques(now_ns), core.status())
            if core.alarm != last_alarm:
                core.latch.events.append(("alarm" if core.alarm else "clear", core.alarm or "state fresh"))
                last_alarm = core.alarm
            for kind, reason in core.latch.events:
                log.info("%s: %s (cmd seq %d, RTT %.2f ms)", kind, reason, core.seq, core.link.last_rtt_ms)
                event_pub.put(Event(source, now_ns, kind, reason, core.seq, core.link.last_rtt_ms).encode())
            core.latch.events.clear()
            if now - last_report >= 0.5:
                last_report = now
                latency_pub.put(LatencyReport("master", now_ns, _stats(core, rate, now)).encode())
            if exit_when_done and device.done:
                if done_at is None:
                    done_at = now  # keep sending enable released a moment: the slave stops on it,
                elif now - done_at >= 0.2:  # not on the loss of our liveliness token
                    break
        for _ in range(3):  # give the machine up for the next station (lost commands: the owner times out)
            cmd_pub.put(core.encode_sent(core.release_command(time.monotonic_ns())))
            time.sleep(0.005)
        stats = _stats(core, rate, time.monotonic())
    if record is not None:
        record.mkdir(parents=True, exist_ok=True)
        write_timeline(record / "timeline.csv", rows, list(rows[0]) if work is not None and rows else None)
        if scripted is not None:  # the timeline has a row per new state, which a stalled link spaces unevenly
            write_timeline(record / "stick.csv", [dict(zip(STICK_COLUMNS, s)) for s in sticks], list(STICK_COLUMNS))
        # t0 on this host's monotonic clock: the grasps' t_s are seconds after it
        if work is not None:
            enabled = [AXES[GLOVE], *(AXES[a] for a in core.axis_reactions)]
            results = work_summary(rows, enabled, work.script.cfg.perception_threshold)
        else:
            results = grasps.summary()
        summary = {"work" if work is not None else cfg.control: results, "master": stats, "t0_monotonic_s": t0}
        (record / "master.json").write_text(json.dumps(summary, indent=2) + "\n")
    return stats


def _work_row(core: MasterCore, t_s: float, y_m: tuple[float, ...], work: WorkDevice) -> dict:
    """The work timeline's row for the newest state, as the master saw it."""
    s, law = core.state, core.cfg.law
    f_work = [law.work_force_n(axis, f, s.y_s_m) for axis, f in enumerate(s.f_s_n)]
    samples = {GLOVE: core.sample, **core.axis_samples}
    gains = [samples[a].gain if a in samples else 0.0 for a in range(len(AXES))]
    row = work_row(t_s, y_m, s.y_s_m, s.ydot_s_mps, f_work, gains, core.t_r)
    seg = work.script.segment
    row.update(segment=work.script.index, phase=seg.phase, label=seg.label)
    return row


def _stats(core: MasterCore, rate: Rate, now: float) -> dict:
    return {**core.link.summary(now), "loop": rate.summary(now), "commands_sent": core.sent,
            "states_received": core.link.states.received, "rejected": dict(core.rejected.by_reason),
            "alarm": core.alarm, "latency_level": core.policy.level, "t_r_glove": core.t_r[GLOVE],
            "t_r": [round(t, 4) for t in core.t_r],
            "k_tm": core.sample.k_tm if core.sample else 1,
            "object_class": core.sample.object_class.value if core.sample else "none"}
