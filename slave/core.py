"""The slave's cycle, without I/O: newest command and sensor frames in; spools and state out.

Each cycle (100 Hz by default): take the commands that arrived, reject malformed ones and any
whose sequence number is not newer than the last (counted, never applied), and apply the one the
playout buffer (``slave.playout``) says is due: the newest on a clean link, a burst at the pace it
was sent on a jittery one, a stop at once; decode the sensor frames (through the machine
profile's devices, ``slave.devices``: per-axis readings, whatever the profile); estimate piston
velocities; compute f_s = a_c·p_c − a_r·p_r and the finger distance d; run a velocity servo per
cylinder on ẏ_s,ref = Y_m·ẏ_0s; and build the state with the echo of the applied command. Any
doubt ends in neutral valves, latched until the operator re-enables at centre (``slave.safety``):
no valid command for the command timeout (``cmd_timeout_s``, which a jittery link may lengthen
up to ``cmd_timeout_max_s``, or a blind run of ``cmd_blind_run_s`` at full speed on the last one:
``common.link_timeout``), enable released, e-stop, the owning master
gone, any axis's stroke or pressure older than ``sensor_timeout_s`` or out of range, no state
report from any valve driver for as long, a device the profile's protocol reports lost, out of
its operating state or in emergency (a CANopen node), the master's round trip above
``rtt_stop_budget_ms``, the valve drivers reporting they went neutral on their own, or the loop
itself stalled longer than the drivers' timeout. The swing may ramp to neutral over
``swing_ramp_s`` (at most 0.2 s) instead of stopping at once; every other axis stops at once. A
command that asks for the grasp guard (``Command.guard``) has the glove's closing held at neutral
while a contact the master has not yet seen is past the guard's allowance (``slave.grasp_guard``),
and the state says so (``State.guard_holding``).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from common.axes import AXES, GLOVE
from common.config import require
from common.law_config import ControlLawConfig
from common.latency import SequenceTracker, Window
from common.link_timeout import LinkTimeout, LinkTimeoutConfig
from common.messages import Command, DecodeError, EStop, RejectCounter, State
from slave.can_codec import FrameError
from slave.geometry import CylinderGeometry, GloveGeometry, default_cylinders
from slave.grasp_guard import GraspGuard, GuardConfig, guarded_spool
from slave.ownership import Notice, Ownership
from slave.safety import RUNNING, SafetyLatch, Transition
from slave.playout import PlayoutBuffer, PlayoutConfig
from slave.readings import SENSORS, MachineDevices
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo

NEUTRAL = (0.0,) * len(AXES)
SWING = AXES.index("swing")
STROKE_MARGIN_M = 0.005  # a stroke reading this far beyond the cylinder's stroke is a sensor fault
PRESSURE_LIMIT_PA = 60e6  # at or above: a saturated or broken transmitter


@dataclass(frozen=True, slots=True)
class SlaveConfig:
    slave_id: str = "slave"
    # 100 Hz: the 10 ms cycle of the machine's CAN devices (J1939's, the CANopen profile's event
    # timer) and the period the simulated experiments run the loop at (teleforce.loop); a faster
    # loop reads each sensor frame twice and costs its CPU a cycle at a time.
    rate_hz: float = 100.0
    cmd_timeout_s: float = 0.1  # on a clean link; a jittery one may lengthen it (common.link_timeout)
    cmd_timeout_max_s: float = 1.0  # the longest it may be lengthened to (= cmd_timeout_s: fixed)
    cmd_blind_run_s: float = 0.5  # the most motion on a command not renewed, in s at full speed (common.link_timeout)
    playout_max_s: float = 0.25  # the most a command waits in the playout buffer (slave.playout); 0: none
    sensor_timeout_s: float = 0.05
    rtt_stop_budget_ms: float = 250.0
    swing_ramp_s: float = 0.0
    neutral_band: float = 0.05  # |Y_m| at or below this counts as centred for a re-enable
    owner_timeout_s: float = 1.0  # the owner's commands absent this long: ownership is free
    takeover_by: tuple[str, ...] = ()  # masters that may take the machine from its owner
    servo: ServoConfig = field(default_factory=ServoConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    glove: GloveGeometry = field(default_factory=GloveGeometry)
    cylinders: tuple[CylinderGeometry, ...] = ()
    law: ControlLawConfig = field(default_factory=ControlLawConfig)  # the guard's Fig. 5 (the master's [law])
    guard: GuardConfig = field(default_factory=GuardConfig)

    def __post_init__(self) -> None:
        if not self.cylinders:
            object.__setattr__(self, "cylinders", default_cylinders(self.glove))
        require(self.rate_hz > 0.0, "rate_hz must be > 0")
        require(self.cmd_timeout_s > 0.0 and self.sensor_timeout_s > 0.0, "timeouts must be > 0")
        require(self.rtt_stop_budget_ms > 0.0, "rtt_stop_budget_ms must be > 0")
        require(0.0 <= self.swing_ramp_s <= 0.2, "swing_ramp_s must lie in [0, 0.2] (stop category 1 at most 200 ms)")
        require(0.0 < self.neutral_band < 0.5, "neutral_band must lie in (0, 0.5)")
        require(0.0 <= self.playout_max_s <= 2.0, f"playout_max_s ({self.playout_max_s}) must lie in [0, 2] s")
        require(self.cmd_timeout_max_s >= self.cmd_timeout_s,
                f"cmd_timeout_max_s ({self.cmd_timeout_max_s}) must be >= cmd_timeout_s ({self.cmd_timeout_s})")
        require(self.cmd_blind_run_s >= self.cmd_timeout_s,
                f"cmd_blind_run_s ({self.cmd_blind_run_s}) must be >= cmd_timeout_s ({self.cmd_timeout_s})")
        # an owner silent this long is freed, and that stops the machine: a longer timeout would never act
        require(self.owner_timeout_s >= self.cmd_timeout_max_s,
                f"owner_timeout_s ({self.owner_timeout_s}) must be >= cmd_timeout_max_s ({self.cmd_timeout_max_s})")

    @property
    def cmd_timeout(self) -> LinkTimeoutConfig:
        return LinkTimeoutConfig(base_s=self.cmd_timeout_s, max_s=self.cmd_timeout_max_s,
                                 blind_run_s=self.cmd_blind_run_s)


class SlaveCore:
    def __init__(self, cfg: SlaveConfig, devices: MachineDevices) -> None:
        self.cfg = cfg
        self.devices = devices  # the machine profile's frames (slave.devices): the core never sees the profile
        self.servos = [VelocityServo(cfg.servo) for _ in AXES]
        self.estimators = [VelocityEstimator(cfg.estimator) for _ in AXES]
        self.rejected = RejectCounter()
        self.frame_errors = RejectCounter()
        self._streams: dict[str, SequenceTracker] = {}  # per master: each numbers its own commands
        self.commands = SequenceTracker()  # the stream of the command applied last
        self.cmd_interval_ms = Window()
        self.applied = 0
        self.accepted = 0  # valid, new, admitted commands from any master: the latch's freshness count
        self.seq = 0
        self.cmd: Command | None = None
        self.cmd_rx_ns = 0
        self.cmd_timeout = LinkTimeout(cfg.cmd_timeout)
        self.playout: PlayoutBuffer[tuple[Command, int]] = PlayoutBuffer(PlayoutConfig(max_depth_s=cfg.playout_max_s))
        self._arrival_ns = 0  # the newest accepted command's arrival (cmd_rx_ns: the applied one's)
        # (master, seq, arrival ns) of the commands decoded since the last state, stale ones too
        # (the newest when more came): each state tells the master when they came (State.recent_seqs)
        self._recent: deque[tuple[str, int, int]] = deque(maxlen=State.RECENT)
        n = len(AXES)
        # Per quantity and axis: its newest value, when it came (None: never) and whether it is in
        # range. A profile may carry all axes in one frame or each in its own: each is watched.
        self._sensors: dict[str, list[float]] = {k: [0.0] * n for k in SENSORS}
        self._sensor_ns: dict[str, list[int | None]] = {k: [None] * n for k in SENSORS}
        self._range_ok: dict[str, list[bool]] = {k: [True] * n for k in SENSORS}
        self._stroke_stamp_s: list[float | None] = [None] * n
        self._status_ns: list[int | None] = [None] * n  # each valve driver's last report of its state
        self.spools = NEUTRAL
        self.latch = SafetyLatch(cfg.neutral_band)
        self._stall_cycles = 0  # cycles left whose commands teach it nothing (after our own stall)
        self.ownership = Ownership(cfg.owner_timeout_s, cfg.takeover_by, cfg.neutral_band)
        self._ramp_from = 0.0
        self._stopped_ns = 0
        self.remote_estop = ""  # who holds an e-stop from outside the master ("": nobody)
        self.guard = GraspGuard(cfg.guard, cfg.law)
        self.commanded_spools = NEUTRAL  # what the servos asked this cycle, before the guard
        self.devices_named = devices.names
        self.device_faults: dict[str, int] = {}  # by cause and device: each onset counted once
        self.stops: dict[str, int] = {}  # the latch's stops, by their first reason
        self._device_levels: tuple[str, ...] = ()
        self._device_held: set[tuple[int, str]] = set()
        self._devices_up = False  # every device heard and in its state once

    def on_estop(self, payload: bytes) -> None:
        try:
            msg = EStop.decode(payload)
        except DecodeError as exc:
            self.rejected.count(exc)
            return
        self.remote_estop = msg.source if msg.engaged else ""

    @property
    def faults(self) -> tuple[str, ...]:
        return self.latch.faults

    @property
    def owner(self) -> str | None:
        return self.ownership.owner

    def notices(self) -> list[Notice]:
        """Ownership changes and refusals since the last call (for the event key)."""
        out, self.ownership.notices = self.ownership.notices, []
        return out

    def owner_gone(self, master_id: str) -> None:
        """The liveliness token of ``master_id`` disappeared: it stopped, so a restarted master of that
        id numbers its commands afresh (its old stream is forgotten)."""
        self._streams.pop(master_id, None)
        self._recent = deque((r for r in self._recent if r[0] != master_id), maxlen=State.RECENT)
        if self.ownership.lost(master_id):
            self.latch.trigger("owner_lost")

    def _stream(self, master: str) -> SequenceTracker:
        tracker = self._streams.get(master)
        if tracker is None:
            if len(self._streams) >= 16:  # bounded: forget the oldest stream that is not the owner's
                del self._streams[next(m for m in self._streams if m != self.owner)]
            tracker = self._streams[master] = SequenceTracker()
        return tracker

    def on_commands(self, arrivals: list[tuple[bytes, int]]) -> None:
        """All commands that arrived since the last cycle: account for each, apply the newest."""
        accepted = [self.on_command(arrived_ns, payload) for payload, arrived_ns in arrivals]
        if any(accepted):
            self.applied += 1

    def on_command(self, now_ns: int, payload: bytes) -> bool:
        """Account for one command; when valid and newer (True) it goes to the playout buffer,
        which applies it at its time: at once on a clean link or when it stops, else in ``step``."""
        try:
            cmd = Command.decode(payload)
        except DecodeError as exc:
            self.rejected.count(exc)
            return False
        self._recent.append((cmd.master, cmd.seq, now_ns))
        stream = self._stream(cmd.master)
        if not stream.accept(cmd.seq):
            self.rejected.count(DecodeError("stale seq", f"{cmd.seq} after {stream.highest}"))
            return False
        apply, stop = self.ownership.admit(now_ns, cmd)
        if stop:
            self.latch.trigger("released" if cmd.release else "takeover")
        if not apply:
            return False
        self.commands = stream
        self.accepted += 1
        if self._arrival_ns:
            self.cmd_interval_ms.add(now_ns * 1e-9, (now_ns - self._arrival_ns) * 1e-6)
        self._arrival_ns = now_ns
        # Once the machine has run, only its running teaches the timeout: after a stop the gaps
        # are the fault's (common.link_timeout). Nor do the commands taken just after this
        # process's own stall: their gap is this host's, not the link's.
        self.cmd_timeout.on_message(now_ns * 1e-9, cmd.stamp_ns * 1e-9, cmd.rtt_ms * 1e-3,
                                    learn=not self.latch.stopped_from_running and not self._stall_cycles)
        # A stop never waits in the playout buffer: it is applied at the next cycle.
        urgent = stop or cmd.estop or not cmd.enable or cmd.release
        self.playout.push(now_ns * 1e-9, cmd.stamp_ns * 1e-9, (cmd, now_ns), urgent=urgent)
        self._play(now_ns)
        return True

    def _play(self, now_ns: int) -> None:
        """The playout buffer's command due now, if any, becomes the one applied."""
        due = self.playout.pop(now_ns * 1e-9)
        if due is not None:
            self.cmd, self.cmd_rx_ns = due

    def on_frame(self, now_ns: int, frame_id: int, data: bytes, stamp_s: float) -> None:
        """One CAN frame; ``stamp_s`` is its receive stamp (sample timing for the velocity)."""
        try:
            readings = self.devices.decode(frame_id, data, now_ns * 1e-9)
        except FrameError as exc:
            self.frame_errors.count(DecodeError(exc.reason))
            return
        for kind, axis, value in readings:
            if kind == "fault":  # an event (an emergency message): stop, latched
                self._device_fault(axis, value)
                self.latch.trigger(value)
            elif kind == "status":
                self._status_ns[axis] = now_ns
                self._on_status(value)
            elif kind in self._sensors:
                self._on_sensor(now_ns, kind, axis, value, stamp_s)

    def _on_sensor(self, now_ns: int, kind: str, axis: int, value: float, stamp_s: float) -> None:
        if kind == "stroke":
            last = self._stroke_stamp_s[axis]
            dt = 0.0 if last is None else stamp_s - last
            if dt < 0.0:
                return  # older than the last one: out of order
            self.estimators[axis].update(value, dt)
            self._stroke_stamp_s[axis] = stamp_s
            ok = -STROKE_MARGIN_M <= value <= self.cfg.cylinders[axis].stroke_m + STROKE_MARGIN_M
        else:
            ok = 0.0 <= value < PRESSURE_LIMIT_PA
        self._sensors[kind][axis] = value
        self._sensor_ns[kind][axis] = now_ns
        self._range_ok[kind][axis] = ok

    def _on_status(self, state: str) -> None:
        """A valve driver went neutral on its own (our frames late, stalled or corrupt): a resumed
        stream must not reopen the valves without the operator, so stop and latch."""
        if state != "active" and self.latch.state == RUNNING:
            self.latch.trigger("valve_driver")

    def _device_fault(self, device: int, cause: str) -> None:
        key = f"{cause}: {self.devices_named.get(device, device)}"
        self.device_faults[key] = self.device_faults.get(key, 0) + 1

    def stalled(self, gap_s: float) -> None:
        """The loop itself did not run for ``gap_s`` (a frozen or starved process). The commands of
        this cycle and the next arrived in the burst the stall made (their stamps too were held)."""
        self.latch.trigger("loop_stall")
        self._stall_cycles = 2

    def _active_faults(self, now_ns: int) -> tuple[str, ...]:
        faults = []
        cmd = self.cmd
        if cmd is None or self.cmd_timeout.expired(now_ns * 1e-9, max(map(abs, cmd.y_m), default=0.0)):
            faults.append("cmd_timeout")
        else:
            if cmd.estop:
                faults.append("estop")
            if not cmd.enable:
                faults.append("enable_released")
            if cmd.rtt_ms > self.cfg.rtt_stop_budget_ms:
                faults.append("rtt_budget")
        if self.remote_estop:
            faults.append("estop_remote")
        stale_ns = now_ns - self.cfg.sensor_timeout_s * 1e9
        if any(t is None or t < stale_ns for times in self._sensor_ns.values() for t in times):
            faults.append("sensor_timeout")
        if not all(all(ok) for ok in self._range_ok.values()):
            faults.append("sensor_range")
        if any(t is None or t < stale_ns for t in self._status_ns):
            faults.append("valve_driver_silent")  # drivers without power, or their bus link lost
        faults.extend(self._device_levels)
        return tuple(faults)

    def step(self, now_ns: int, period_s: float) -> tuple[tuple[float, ...], Transition | None]:
        """The spools to send this cycle, and the safety transition if one happened."""
        self._stall_cycles = max(0, self._stall_cycles - 1)
        self._play(now_ns)
        self._poll_devices(now_ns)
        cmd = self.cmd
        if self.ownership.expire(now_ns):
            self.latch.trigger("owner_lost")
        transition = self.latch.update(self._active_faults(now_ns), cmd, self.accepted if cmd else -1)
        if transition is not None and transition.state != RUNNING:
            self.stops[transition.reasons[0]] = self.stops.get(transition.reasons[0], 0) + 1
        ydot = tuple(est.ydot_mps for est in self.estimators)
        d_m = self._observe_grasp(now_ns, ydot[GLOVE])
        if self.latch.state == RUNNING:
            guarded = cmd.guard and d_m is not None
            spools = [0.0 if guarded and axis == GLOVE else servo.update(y, v, period_s)
                      for axis, (servo, y, v) in enumerate(zip(self.servos, cmd.y_m, ydot))]
            commanded = list(spools)
            if guarded:  # the glove's closing slowed or held while the master has not seen a contact
                spools[GLOVE], commanded[GLOVE] = guarded_spool(self.guard, self.servos[GLOVE], cmd.y_m[GLOVE],
                                                                cmd.state_seq, d_m, ydot[GLOVE], period_s)
            self.commanded_spools = tuple(commanded)
            self.spools = tuple(spools)
            return self.spools, transition
        self.commanded_spools = NEUTRAL
        if transition is not None:  # just stopped
            self._stopped_ns, self._ramp_from = now_ns, self.spools[SWING]
            for servo in self.servos:
                servo.reset()
        spools = list(NEUTRAL)
        if self.cfg.swing_ramp_s > 0.0:
            left = 1.0 - (now_ns - self._stopped_ns) * 1e-9 / self.cfg.swing_ramp_s
            spools[SWING] = self._ramp_from * max(0.0, left)
        self.spools = tuple(spools)
        return self.spools, transition

    def _poll_devices(self, now_ns: int) -> None:
        """The devices' level faults this cycle (a lost CANopen node, one out of OPERATIONAL), each
        onset counted."""
        held = {(r.axis, r.value) for r in self.devices.poll(now_ns * 1e-9, self.latch.state == RUNNING)}
        if self._devices_up:  # the bring-up's own wait for heartbeats and NMT start is no fault
            for device, cause in held - self._device_held:
                self._device_fault(device, cause)
        self._devices_up = self._devices_up or not held
        self._device_held = held
        self._device_levels = tuple(sorted({cause for _, cause in held}))

    def _observe_grasp(self, now_ns: int, ydot_mps: float) -> float | None:
        """Feed the grasp guard this cycle's glove data (it carries the next state's seq); d, or None."""
        if any(self._sensor_ns[k][GLOVE] is None for k in SENSORS):
            return None
        glove = self.cfg.cylinders[GLOVE]
        f_s = glove.driving_force_n(self._sensors["p_cap"][GLOVE], self._sensors["p_rod"][GLOVE])
        d_m = self.cfg.glove.finger_distance_m(self._sensors["stroke"][GLOVE])
        self.guard.observe(now_ns * 1e-9, self.seq + 1, ydot_mps, f_s, d_m)
        return d_m

    def state(self, send_ns: int) -> State:
        """The state to publish, stamped ``send_ns`` (take it just before sending)."""
        return self._state(send_ns)[0]

    def encode_state(self, clock: Callable[[], int] = time.monotonic_ns) -> tuple[State, bytes]:
        """The state and its payload, stamped from ``clock`` once the rest is packed
        (``Message.encode_sent``): its hold and its arrivals' holds run to the send itself."""
        state, arrivals_ns = self._state(clock())
        rx_ns = self.cmd_rx_ns if self.cmd is not None else None

        def late(sent_ns: int) -> dict:
            return {"stamp_ns": sent_ns, "hold_ns": 0 if rx_ns is None else sent_ns - rx_ns,
                    "recent_holds_us": tuple(max(0, (sent_ns - a) // 1000) for a in arrivals_ns)}

        return state, state.encode_sent(late, clock)[0]

    def _state(self, send_ns: int) -> tuple[State, tuple[int, ...]]:
        """The state stamped ``send_ns``, and the arrival times of the commands it lists."""
        ydot = tuple(est.ydot_mps for est in self.estimators)
        stroke, p_c, p_r = (self._sensors[k] for k in SENSORS)  # zeros until a sensor is heard
        f_s = tuple(c.driving_force_n(pc, pr) for c, pc, pr in zip(self.cfg.cylinders, p_c, p_r))
        cmd = self.cmd
        self.seq += 1
        recent = [(seq, rx_ns) for master, seq, rx_ns in self._recent if cmd is not None and master == cmd.master]
        self._recent.clear()
        return State(
            seq=self.seq, slave=self.cfg.slave_id, stamp_ns=send_ns,
            cmd_seq=cmd.seq if cmd else -1, cmd_stamp_ns=cmd.stamp_ns if cmd else 0,
            cmd_rx_ns=self.cmd_rx_ns, hold_ns=send_ns - self.cmd_rx_ns if cmd else 0,
            y_s_m=tuple(stroke), ydot_s_mps=ydot, p_c_pa=tuple(p_c), p_r_pa=tuple(p_r), f_s_n=f_s,
            d_m=self.cfg.glove.finger_distance_m(stroke[GLOVE]), spool=self.spools,
            safety=self.latch.state, faults=self.faults, owner=self.owner or "",
            cmd_master=cmd.master if cmd else "", guard_holding=self.guard.holding,
            contact_d_m=self.guard.d_star_m if self.guard.contact_seq is not None else -1.0,
            recent_seqs=tuple(seq for seq, _ in recent),
            recent_holds_us=tuple(max(0, (send_ns - rx_ns) // 1000) for _, rx_ns in recent)), \
            tuple(rx_ns for _, rx_ns in recent)

    def stats(self) -> dict:
        return {"commands": self.commands.summary(), "commands_applied": self.applied,
                "rejected": dict(self.rejected.by_reason), "frame_errors": dict(self.frame_errors.by_reason),
                "cmd_interval_ms": self.cmd_interval_ms.summary(self._arrival_ns * 1e-9),
                "cmd_timeout_ms": {"now": round(self.cmd_timeout.timeout_s * 1e3, 1),
                                   "longest": round(self.cmd_timeout.longest_s * 1e3, 1)},
                "playout_depth_ms": {"now": round(self.playout.depth_s * 1e3, 1),
                                     "deepest": round(self.playout.deepest_s * 1e3, 1)},
                "master_rtt_ms": self.cmd.rtt_ms if self.cmd else -1.0, "owner": self.owner or "",
                "refused": self.ownership.refused, "device_faults": dict(self.device_faults),
                "stops": dict(self.stops),
                "safety": self.latch.state, "faults": list(self.faults), "guard_held_cycles": self.guard.held,
                "states_published": self.seq}
