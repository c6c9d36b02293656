"""The master's cycle, without I/O: newest state in; command and reaction torques out.

Each cycle (500 Hz by default): take the newest state, reject malformed or stale ones (counted);
measure the round trip from its echo (master clock only; the slave's hold time subtracted);
run the reaction law on each new state; and, when one is due (``command_due``: every second
cycle, or at once on a switch change), build the command. No fresh state for
``state_timeout_s`` → torque to zero (centring spring only) and an alarm (under mediated control
the local model's torque holds through what the state stream's timeout allows); none for the state
stream's timeout (``common.link_timeout``: ``state_timeout_s`` on a clean link, lengthened by a
jittery one's gaps and round trip within ``state_timeout_max_s``) → enable dropped until the
operator re-enables (``master.safety``); an e-stop input latches. The motion the machine makes
on a command not renewed is the slave's to bound (its blind run): the operator's commands are
fresh, and under mediated control the local model shows the grasp through the gap. The latency policy
(``master.latency_policy``) warns, asks for the slave's grasp guard, degrades (sticks and torque
scaled down) or stops on the RTT and its trend.
The slave decides who owns the machine: while the state names another owner, this master's
commands are refused there, so its torque is zero and its alarm says who has the machine. On
exit it releases the machine (``release_command``).

The reaction law runs on the fork glove, the paper's axis, and on each of swing, boom and arm
whose law is enabled (``[law.<axis>]``, written by ``teleforce calibrate f-pre --axis``): its
own threshold, and for boom and arm the linkage's gravity for the measured pose taken off f_s
first (``AxisLaw.gravity_n``), so that only work on the environment is felt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from common.axes import AXES, GLOVE
from common.config import require
from common.latency import LinkMonitor
from common.link_timeout import LinkTimeout, LinkTimeoutConfig
from common.messages import Command, DecodeError, RejectCounter, State
from common.law_config import ControlLawConfig
from master.operator import LinkStatus, OperatorInput
from master.reaction import AxisReaction, ReactionSample
from master.grasp_model import Prediction
from master.mediated import MediatedReaction
from master.latency_policy import LatencyPolicy, LatencyPolicyConfig
from master.passivity import PassivityConfig, PassivityController
from master.safety import OperatorLatch

ZERO = (0.0,) * len(AXES)


@dataclass(frozen=True, slots=True)
class MasterConfig:
    master_id: str = "master"
    rate_hz: float = 500.0
    # A command every ``command_every`` cycles (250 Hz at 500 Hz), though the slave applies one per
    # 10 ms cycle: on a lossy in-order link the first lost segment, which stalls the stream until
    # the slave's command timeout stops the machine, comes sooner the more segments it carries, and
    # the fault campaign's 200 ms from the loss's onset needs these (docs/bench.md). A change of
    # enable or e-stop goes at once.
    command_every: int = 2
    state_timeout_s: float = 0.1
    state_timeout_max_s: float = 1.5  # the longest a jittery link may lengthen the enable's timeout to
    law: ControlLawConfig = field(default_factory=ControlLawConfig)
    latency: LatencyPolicyConfig = field(default_factory=LatencyPolicyConfig)
    guard: bool = False  # ask for the slave's grasp guard (control "guarded")
    mediated: bool = False  # T_r from the local grasp model, with TDPA on the stick (control "mediated")
    stats_window_s: float = 5.0  # the round trip's and the one-way statistics' window (stats, latency reports)

    def __post_init__(self) -> None:
        require(self.rate_hz > 0.0 and self.state_timeout_s > 0.0, "rate_hz and state_timeout_s must be > 0")
        # at most 60 s: a window keeps 20 000 samples, 80 s of round trips at 250 commands a second
        require(0.5 <= self.stats_window_s <= 60.0, f"stats_window_s must lie in [0.5, 60] s, got {self.stats_window_s}")
        require(self.command_every >= 1, "command_every must be at least 1")
        require(self.state_timeout_max_s >= self.state_timeout_s,
                f"state_timeout_max_s ({self.state_timeout_max_s}) must be >= state_timeout_s ({self.state_timeout_s})")

    @property
    def state_timeout(self) -> LinkTimeoutConfig:
        # in time alone: the blind run is the slave's (it sees what the machine was last told)
        return LinkTimeoutConfig(base_s=self.state_timeout_s, max_s=self.state_timeout_max_s,
                                 blind_run_s=self.state_timeout_max_s)

    @property
    def control(self) -> str:
        """The control's name: the law's mode, guarded (improved with the slave's guard) or
        mediated (guarded, with the master's local grasp model and passivity controller)."""
        return "mediated" if self.mediated else "guarded" if self.guard else self.law.mode


class MasterCore:
    def __init__(self, cfg: MasterConfig) -> None:
        self.cfg = cfg
        self.reaction = AxisReaction(cfg.law)
        self.link = LinkMonitor(cfg.stats_window_s, recent=State.RECENT)
        self.rejected = RejectCounter()
        self.seq = 0
        self.sent = 0
        self.state: State | None = None
        self.state_rx_ns = 0
        self.sample: ReactionSample | None = None
        self.t_r = ZERO
        self.alarm = "no state"
        self.latch = OperatorLatch()
        self.state_timeout = LinkTimeout(cfg.state_timeout)  # the enable's: a jittery link may lengthen it
        self.policy = LatencyPolicy(cfg.latency)
        self.mediated = MediatedReaction(cfg.law) if cfg.mediated else None
        self.tdpa = PassivityController(PassivityConfig(tau_0r_nm=cfg.law.tau_0r_nm)) if cfg.mediated else None
        self.prediction: Prediction | None = None
        # swing, boom and arm: the work reaction on the axes whose law is enabled
        self.axis_reactions: dict[int, AxisReaction] = {}
        for axis in range(1, len(AXES)):
            axis_law = cfg.law.axis_law(axis)
            if axis_law.enabled:
                self.axis_reactions[axis] = AxisReaction(cfg.law.for_axis(axis), variable_gain=axis_law.variable_gain)
        self.axis_samples: dict[int, ReactionSample] = {}
        self._t_axes = [0.0] * len(AXES)
        self._y_glove: float | None = None  # the stick's last position, for its velocity at the torque port
        self._cycles_since_command = 0
        self._last_switches: tuple[bool, bool] | None = None
        self._last_command_ns: int | None = None

    def slave_gone(self) -> None:
        """The slave's liveliness token went: a slave that starts again numbers its states from 1,
        and they must not be refused as older than the last run's."""
        self.link.states.restart()

    def on_state(self, now_ns: int, payload: bytes) -> State | None:
        """Decode and account a state; returns it when it is new (the one to use)."""
        try:
            state = State.decode(payload)
        except DecodeError as exc:
            self.rejected.count(exc)
            return None
        if not self.link.states.accept(state.seq):
            self.rejected.count(DecodeError("stale seq"))
            return None
        # Only the echo of our own command is a round trip on our clock.
        echo = state.cmd_seq >= 0 and state.cmd_stamp_ns > 0 and state.cmd_master == self.cfg.master_id
        self.link.on_state(now_ns * 1e-9, state.cmd_seq, state.cmd_stamp_ns * 1e-9, state.cmd_rx_ns * 1e-9,
                           state.stamp_ns * 1e-9, echo,
                           tuple(zip(state.recent_seqs, (h * 1e-6 for h in state.recent_holds_us))))
        self.state, self.state_rx_ns = state, now_ns
        self.state_timeout.on_message(now_ns * 1e-9, state.stamp_ns * 1e-9, self.link.last_rtt_ms * 1e-3)
        if self.mediated is not None:
            y_now = self._y_glove if self._y_glove is not None else 0.0
            self.mediated.on_state(now_ns * 1e-9, state.stamp_ns * 1e-9, state.cmd_seq if echo else -1, state.d_m,
                                   state.f_s_n[GLOVE], state.ydot_s_mps[GLOVE], state.guard_holding, y_now,
                                   state.contact_d_m, state.cmd_stamp_ns * 1e-9 if echo else 0.0)
        return state

    def react(self, now_ns: int, y_m_glove: float) -> ReactionSample:
        """The reaction law on the newest state (call once per new state), or, mediated, on the
        grasp the local model predicts (call every cycle)."""
        s = self.state
        if self.mediated is None:
            self.sample = self.reaction.step(self.state_rx_ns * 1e-9, y_m_glove, s.ydot_s_mps[GLOVE],
                                             s.f_s_n[GLOVE], s.d_m)
            t_glove = self.sample.t_r
        else:
            dt = 1.0 / self.cfg.rate_hz
            self.sample = self.mediated.step(now_ns * 1e-9, dt, y_m_glove)
            self.prediction = self.mediated.prediction
            previous = y_m_glove if self._y_glove is None else self._y_glove
            v_mps = (y_m_glove - previous) * self.cfg.law.y_0m_m / dt
            self._y_glove = y_m_glove
            t_glove = self.tdpa.step(self.sample.t_r, v_mps, dt)
        self._t_axes[GLOVE] = t_glove
        self.t_r = tuple(self._t_axes)
        return self.sample

    def react_axes(self, y_m: tuple[float, ...]) -> None:
        """Swing, boom and arm on the newest state (call once per new state): their T_r, from f_s
        with the linkage's gravity for the measured pose taken off."""
        s = self.state
        for axis, reaction in self.axis_reactions.items():
            f_s = self.cfg.law.work_force_n(axis, s.f_s_n[axis], s.y_s_m)
            sample = reaction.step(self.state_rx_ns * 1e-9, y_m[axis], s.ydot_s_mps[axis], f_s, s.d_m,
                                   f_pre_shift_n=self.cfg.law.threshold_shift_n(axis, s.y_s_m))
            self.axis_samples[axis] = sample
            self._t_axes[axis] = sample.t_r
        self.t_r = tuple(self._t_axes)

    def fresh(self, now_ns: int) -> bool:
        return self.state is not None and now_ns - self.state_rx_ns <= self.cfg.state_timeout_s * 1e9

    @property
    def other_owner(self) -> str:
        """The master that owns the machine when it is not this one ("" otherwise)."""
        owner = self.state.owner if self.state is not None else ""
        return owner if owner != self.cfg.master_id else ""

    def _bridged(self, now_ns: int) -> bool:
        """Mediated, within the state stream's timeout: the local model's torque holds."""
        return self.mediated is not None and not self.state_timeout.expired(now_ns * 1e-9)

    def torques(self, now_ns: int) -> tuple[float, ...]:
        """The torque to apply now: zero when the state is stale (centring spring only); under
        mediated control the local model's torque bridges a gap the state stream's timeout allows."""
        if not self.fresh(now_ns) and not self._bridged(now_ns):
            self.alarm = "no state" if self.state is None else "state stale"
            return ZERO
        if self.other_owner:
            self.alarm = f"machine owned by {self.other_owner}"
            return ZERO
        self.alarm = ""
        self.link.on_use(now_ns * 1e-9, (now_ns - self.state_rx_ns) * 1e-9)
        scale = self.policy.scale
        return self.t_r if scale == 1.0 else tuple(t * scale for t in self.t_r)

    def command_due(self, op: OperatorInput) -> bool:
        """Whether this cycle sends a command: every ``command_every``-th cycle, and at once when the
        operator's enable or e-stop changes (a stop never waits for the next slot)."""
        self._cycles_since_command += 1
        switches = (op.enable, op.estop)
        if self._cycles_since_command < self.cfg.command_every and switches == self._last_switches:
            return False
        self._cycles_since_command, self._last_switches = 0, switches
        return True

    def command(self, now_ns: int, op: OperatorInput) -> Command:
        before = self.policy.level
        level = self.policy.update(self.link.last_rtt_ms, now_ns * 1e-9)
        if level != before:
            self.latch.events.append(("latency", f"RTT {self.link.last_rtt_ms:.1f} ms: {before} -> {level}"))
        # Above the stop threshold the link counts as lost: enable drops until the operator re-enables.
        stale = self.state_timeout.expired(now_ns * 1e-9)  # (no state yet: expired)
        switches = self.latch.update(op.enable, op.estop, not stale and not self.policy.stop)
        scale = self.policy.scale
        y_m = op.y_m if scale == 1.0 else tuple(y * scale for y in op.y_m)
        self.seq += 1
        self.sent += 1
        if self.mediated is not None:  # the command holds until the next one: its interval, not a cycle
            interval_s = (self.cfg.command_every / self.cfg.rate_hz if self._last_command_ns is None
                          else min(0.05, (now_ns - self._last_command_ns) * 1e-9))
            self.mediated.on_command(self.seq, y_m[GLOVE], interval_s)
        self._last_command_ns = now_ns
        return Command(seq=self.seq, master=self.cfg.master_id, stamp_ns=now_ns, y_m=y_m,
                       enable=switches.enable, estop=switches.estop, rtt_ms=round(self.link.last_rtt_ms, 4),
                       state_seq=self.state.seq if self.state is not None else -1,
                       guard=self.cfg.guard or self.policy.guard)

    def encode_sent(self, cmd: Command, clock: Callable[[], int] = time.monotonic_ns) -> bytes:
        """``cmd``'s payload, stamped from ``clock`` once the rest is packed (``Message.encode_sent``);
        its round trip is measured from that stamp (a command built but never sent awaits none)."""
        payload, sent_ns = cmd.encode_sent(lambda t: {"stamp_ns": t}, clock)
        self.link.on_command(cmd.seq, sent_ns * 1e-9)
        return payload

    def release_command(self, now_ns: int) -> Command:
        """Sticks centred, enable off, and the machine given up."""
        self.seq += 1
        self.sent += 1
        return Command(seq=self.seq, master=self.cfg.master_id, stamp_ns=now_ns, y_m=ZERO, enable=False,
                       estop=False, rtt_ms=round(self.link.last_rtt_ms, 4), release=True)

    def status(self) -> LinkStatus:
        s = self.state
        return LinkStatus(alarm=self.alarm, need_reenable=self.latch.need_reenable, latency_level=self.policy.level,
                          estop_latched=self.latch.estop_latched,
                          slave_safety=s.safety if s else "unknown", slave_faults=s.faults if s else ())
