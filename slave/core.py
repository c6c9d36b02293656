"""The slave's cycle, without I/O: newest command and sensor frames in; spools and state out.

Each cycle (200 Hz by default): take the newest command only, reject malformed ones and any whose
sequence number is not newer than the last applied (counted, never applied); decode the sensor
frames; estimate piston velocities; compute f_s = a_c·p_c − a_r·p_r and the finger distance d; run
a velocity servo per cylinder on ẏ_s,ref = Y_m·ẏ_0s; and build the state with the echo of the
applied command. Any doubt ends in neutral valves: no valid command for ``cmd_timeout_s``, enable
released, e-stop, or a sensor frame older than ``sensor_timeout_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from common.axes import AXES, GLOVE
from common.latency import SequenceTracker, Window
from common.messages import Command, DecodeError, RejectCounter, State
from slave.can_codec import CanCodec, FrameError
from slave.geometry import CylinderGeometry, GloveGeometry, default_cylinders
from slave.servo import EstimatorConfig, ServoConfig, VelocityEstimator, VelocityServo

NEUTRAL = (0.0,) * len(AXES)
SENSOR_FRAMES = ("stroke", "p_cap", "p_rod")


@dataclass(frozen=True, slots=True)
class SlaveConfig:
    slave_id: str = "slave"
    rate_hz: float = 200.0
    cmd_timeout_s: float = 0.1
    sensor_timeout_s: float = 0.05
    servo: ServoConfig = field(default_factory=ServoConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    glove: GloveGeometry = field(default_factory=GloveGeometry)
    cylinders: tuple[CylinderGeometry, ...] = ()

    def __post_init__(self) -> None:
        if not self.cylinders:
            object.__setattr__(self, "cylinders", default_cylinders(self.glove))


class SlaveCore:
    def __init__(self, cfg: SlaveConfig, codec: CanCodec) -> None:
        self.cfg = cfg
        self.codec = codec
        self.servos = [VelocityServo(cfg.servo) for _ in AXES]
        self.estimators = [VelocityEstimator(cfg.estimator) for _ in AXES]
        self.rejected = RejectCounter()
        self.frame_errors = RejectCounter()
        self.commands = SequenceTracker()
        self.cmd_interval_ms = Window()
        self.applied = 0
        self.seq = 0
        self.cmd: Command | None = None
        self.cmd_rx_ns = 0
        self._sensors: dict[str, tuple[float, ...]] = {}
        self._sensor_ns: dict[str, int] = {}
        self._stroke_stamp_s: float | None = None
        self.spools = NEUTRAL
        self.faults: tuple[str, ...] = ("no command",)

    def on_commands(self, arrivals: list[tuple[bytes, int]]) -> None:
        """All commands that arrived since the last cycle: account for each, apply the newest."""
        accepted = [self.on_command(arrived_ns, payload) for payload, arrived_ns in arrivals]
        if any(accepted):
            self.applied += 1

    def on_command(self, now_ns: int, payload: bytes) -> bool:
        """Account for one command; it becomes the one to apply when valid and newer (True)."""
        try:
            cmd = Command.decode(payload)
        except DecodeError as exc:
            self.rejected.count(exc)
            return False
        if not self.commands.accept(cmd.seq):
            self.rejected.count(DecodeError("stale seq", f"{cmd.seq} after {self.commands.highest}"))
            return False
        if self.cmd_rx_ns:
            self.cmd_interval_ms.add(now_ns * 1e-9, (now_ns - self.cmd_rx_ns) * 1e-6)
        self.cmd, self.cmd_rx_ns = cmd, now_ns
        return True

    def on_frame(self, now_ns: int, frame_id: int, data: bytes, stamp_s: float) -> None:
        """One CAN frame; ``stamp_s`` is its receive stamp (sample timing for the velocity)."""
        if not self.codec.is_sensor(frame_id):
            return  # our own valve commands, the drivers' status
        try:
            kind, values = self.codec.decode_sensor(frame_id, data)
        except FrameError as exc:
            self.frame_errors.count(DecodeError(exc.reason))
            return
        if kind == "stroke":
            dt = 0.0 if self._stroke_stamp_s is None else stamp_s - self._stroke_stamp_s
            if dt < 0.0:
                return  # older than the last one: out of order
            for est, y in zip(self.estimators, values):
                est.update(y, dt)
            self._stroke_stamp_s = stamp_s
        self._sensors[kind] = values
        self._sensor_ns[kind] = now_ns

    def _check(self, now_ns: int) -> tuple[str, ...]:
        faults = []
        cmd = self.cmd
        if cmd is None or now_ns - self.cmd_rx_ns > self.cfg.cmd_timeout_s * 1e9:
            faults.append("no command")
        elif cmd.estop:
            faults.append("e-stop")
        elif not cmd.enable:
            faults.append("enable released")
        for kind in SENSOR_FRAMES:
            t = self._sensor_ns.get(kind)
            if t is None or now_ns - t > self.cfg.sensor_timeout_s * 1e9:
                faults.append(f"{kind} silent")
        return tuple(faults)

    def step(self, now_ns: int, period_s: float) -> tuple[float, ...]:
        """The spools to send this cycle."""
        self.faults = self._check(now_ns)
        ydot = tuple(est.ydot_mps for est in self.estimators)
        if self.faults:
            for servo in self.servos:
                servo.reset()
            self.spools = NEUTRAL
        else:
            self.spools = tuple(servo.update(y, v, period_s) for servo, y, v in zip(self.servos, self.cmd.y_m, ydot))
        return self.spools

    def state(self, send_ns: int) -> State:
        """The state to publish, stamped ``send_ns`` (take it just before sending)."""
        ydot = tuple(est.ydot_mps for est in self.estimators)
        zeros = NEUTRAL
        stroke = self._sensors.get("stroke", zeros)
        p_c = self._sensors.get("p_cap", zeros)
        p_r = self._sensors.get("p_rod", zeros)
        f_s = tuple(c.driving_force_n(pc, pr) for c, pc, pr in zip(self.cfg.cylinders, p_c, p_r))
        cmd = self.cmd
        self.seq += 1
        return State(
            seq=self.seq, slave=self.cfg.slave_id, stamp_ns=send_ns,
            cmd_seq=cmd.seq if cmd else -1, cmd_stamp_ns=cmd.stamp_ns if cmd else 0,
            cmd_rx_ns=self.cmd_rx_ns, hold_ns=send_ns - self.cmd_rx_ns if cmd else 0,
            y_s_m=tuple(stroke), ydot_s_mps=ydot, p_c_pa=tuple(p_c), p_r_pa=tuple(p_r), f_s_n=f_s,
            d_m=self.cfg.glove.finger_distance_m(stroke[GLOVE]), spool=self.spools,
            safety="stopped" if self.faults else "running", faults=self.faults)

    def stats(self) -> dict:
        return {"commands": self.commands.summary(), "commands_applied": self.applied,
                "rejected": dict(self.rejected.by_reason), "frame_errors": dict(self.frame_errors.by_reason),
                "cmd_interval_ms": self.cmd_interval_ms.summary(self.cmd_rx_ns * 1e-9),
                "master_rtt_ms": self.cmd.rtt_ms if self.cmd else -1.0}
