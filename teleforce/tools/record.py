"""``teleforce record`` and ``teleforce replay``: all of a machine's traffic to MCAP, and back.

The recorder subscribes to ``teleforce/<machine>/**`` and writes every sample, decoded, as JSON
with a JSON Schema per message type (one MCAP channel per key), so standard MCAP viewers open it;
log time is the arrival (wall clock, ns), publish time the sender's stamp where it has one.
Undecodable samples are written to a ``raw`` channel as base64, never dropped silently.

Replay feeds the recorded states through the master's control law, with the stick command and
the arrival times the master used (from the recorded reactions), and compares the torques.
"""

from __future__ import annotations

import base64
import json
import logging
import queue
import threading
import time
from dataclasses import fields
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import Writer

from common import messages as m
from common.keys import Keys
from common.transport import ZenohConfig, open_session

TYPES = {"estop": m.EStop, "cmd": m.Command, "state": m.State, "event": m.Event, "reaction": m.Reaction,
         "latency": m.LatencyReport, "sim/object": m.SimObject, "sim/world": m.SimWorld}


BACKLOG = 1 << 15  # samples Zenoh holds for a recorder held off the CPU (about 50 s of a machine's traffic)
MESSAGE_OVERHEAD = 31  # an MCAP message record's bytes besides its data (before compression)


def json_schema(cls) -> dict:
    props = {}
    for f in fields(cls):
        hint = str(f.type)
        if hint.startswith("tuple[float"):
            props[f.name] = {"type": "array", "items": {"type": "number"}}
        elif hint.startswith("tuple[str"):
            props[f.name] = {"type": "array", "items": {"type": "string"}}
        else:
            props[f.name] = {"type": {"int": "integer", "float": "number", "bool": "boolean", "str": "string",
                                      "dict": "object"}.get(hint, "string")}
    return {"title": cls.__name__, "type": "object", "properties": props, "required": list(props)}


def _kind(key: str, root: str) -> str:
    """The message kind a key carries: its first part below the machine's root (``latency/master``:
    latency), both parts under ``sim``."""
    rest = key[len(root) + 1:]
    kind = rest.split("/", 1)[0]
    return rest if kind == "sim" else kind


def _stamp(msg) -> int:
    return getattr(msg, "stamp_ns", 0) or getattr(msg, "state_rx_ns", 0)


class Recorder:
    """Write samples (key, payload, arrival ns) into MCAP files; ``add`` is thread-safe.

    With ``split_bytes`` or ``split_s`` the recording rotates: ``run.mcap`` becomes ``run-0000.mcap``,
    ``run-0001.mcap``, ... each finished (summary and footer written) before the next opens, so
    every file but the one being written is complete and any MCAP reader opens it; each file has
    all its schemas and channels. Without them, one file at ``path``.
    """

    def __init__(self, path: Path, keys: Keys, split_bytes: int | None = None, split_s: float | None = None) -> None:
        self.keys = keys
        self.path = path
        self.split_bytes, self.split_s = split_bytes, split_s
        self.files: list[Path] = []
        self._queue: queue.Queue = queue.Queue()
        self.count = 0
        self.undecoded = 0
        self.lost = 0  # received after a write failed, not written
        self._open()

    @property
    def rotating(self) -> bool:
        return self.split_bytes is not None or self.split_s is not None

    def _open(self) -> None:
        path = self.path.with_name(f"{self.path.stem}-{len(self.files):04d}{self.path.suffix}") if self.rotating \
            else self.path
        self._fh = open(path, "wb")
        self._writer = Writer(self._fh)
        self._writer.start(profile="", library="teleforce")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._opened = time.monotonic()
        self._bytes = 0  # the messages' bytes in this file (the writer buffers a chunk: tell() lags)
        self.files.append(path)

    def _rotate_if_due(self) -> None:
        if not self.rotating:
            return
        too_big = self.split_bytes is not None and self._bytes >= self.split_bytes
        too_old = self.split_s is not None and time.monotonic() - self._opened >= self.split_s
        if too_big or too_old:
            self._finish()
            self._open()

    def _finish(self) -> None:
        self._writer.finish()
        self._fh.close()

    def add(self, key: str, payload: bytes) -> None:
        self._queue.put((key, payload, time.time_ns()))

    def drop(self) -> int:
        """Empty the queue without writing (after a failure); how many were dropped."""
        n = 0
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return n
            n += 1

    def flush(self) -> None:
        while True:
            try:
                key, payload, arrived = self._queue.get_nowait()
            except queue.Empty:
                break
            self._write(key, payload, arrived)
        self._rotate_if_due()

    def _channel(self, key: str, cls) -> int:
        if key not in self._channels:
            name = cls.__name__ if cls else "raw"
            if name not in self._schemas:
                schema = json_schema(cls) if cls else {"type": "object", "properties": {"base64": {"type": "string"}}}
                self._schemas[name] = self._writer.register_schema(name=f"teleforce.{name}", encoding="jsonschema",
                                                                   data=json.dumps(schema).encode())
            self._channels[key] = self._writer.register_channel(topic=key, message_encoding="json",
                                                                schema_id=self._schemas[name])
        return self._channels[key]

    def _write(self, key: str, payload: bytes, arrived_ns: int) -> None:
        cls = TYPES.get(_kind(key, self.keys.root))
        try:
            msg = cls.decode(payload) if cls else None
        except m.DecodeError:
            msg = None
        if msg is None:
            self.undecoded += 1
            data, stamp, cls, key = {"base64": base64.b64encode(payload).decode()}, arrived_ns, None, f"{key}#raw"
        else:
            data = msg.as_dict()
            stamp = _stamp(msg) or arrived_ns
        body = json.dumps(data).encode()
        self._writer.add_message(channel_id=self._channel(key, cls), log_time=arrived_ns, publish_time=stamp,
                                 data=body, sequence=self.count)
        self._bytes += len(body) + MESSAGE_OVERHEAD
        self.count += 1

    def close(self) -> None:
        self.flush()
        self._finish()


def record(path: Path, keys: Keys, zenoh_cfg: ZenohConfig, stop: threading.Event,
           duration_s: float | None = None, split_bytes: int | None = None, split_s: float | None = None,
           recorder_id: str = "record") -> int:
    """Record until ``stop``. The recorder is a liveliness token (``alive/record/<id>``): a display
    or soak that watches it sees a recorder that died. A write that fails (a full disk) raises an
    alarm on the event key, once, and the recorder goes on receiving and counting what it could
    not write; it never touches the machine's loops, which do not wait for it."""
    log = logging.getLogger("teleforce.record")
    recorder = Recorder(path, keys, split_bytes, split_s)
    started = time.monotonic()
    failed = None
    try:
        with open_session(zenoh_cfg) as session:
            session.token(keys.alive("record", recorder_id))
            events = session.publisher(keys.event, real_time=False)
            session.subscribe(keys.everything, recorder.add, backlog=BACKLOG)
            while not stop.is_set() and (duration_s is None or time.monotonic() - started < duration_s):
                time.sleep(0.05)
                try:
                    recorder.flush()
                except OSError as exc:
                    recorder.lost += recorder.drop()
                    if failed is None:
                        failed = exc
                        log.error("recording stopped: %s (%s); messages are counted, not written", exc, recorder.files[-1])
                        events.put(m.Event(f"record/{recorder_id}", time.monotonic_ns(), "alarm",
                                           f"recording stopped: {exc.strerror or exc}"[:256], -1, -1.0).encode())
    finally:
        try:
            recorder.close()
        except OSError as exc:
            log.error("could not finish %s: %s", recorder.files[-1], exc)
    if recorder.lost:
        log.error("%d messages not written after the failure", recorder.lost)
    return recorder.count


def read(path: Path) -> dict[str, list[dict]]:
    """Every message by topic, decoded from JSON."""
    out: dict[str, list[dict]] = {}
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def replay(path: Path, law=None, keys: Keys | None = None) -> dict:
    """Feed recorded states through the control law; compare with the recorded torques."""
    from dataclasses import replace

    from common.axes import GLOVE
    from common.law_config import ControlLawConfig
    from master.reaction import AxisReaction

    keys = keys or Keys()
    topics = read(path)
    states = {s["seq"]: s for s in topics.get(keys.state, [])}
    reactions = topics.get(keys.reaction, [])
    if not reactions:
        raise ValueError(f"{path}: no recorded reactions on {keys.reaction} to compare with")
    law = replace(law or ControlLawConfig(), mode=reactions[0]["mode"])
    axis = AxisReaction(law)
    worst, compared, missing = 0.0, 0, 0
    for r in sorted(reactions, key=lambda r: r["state_rx_ns"]):
        s = states.get(r["state_seq"])
        if s is None:
            missing += 1
            continue
        sample = axis.step(r["state_rx_ns"] * 1e-9, r["y_m"], s["ydot_s_mps"][GLOVE], s["f_s_n"][GLOVE], s["d_m"])
        worst = max(worst, abs(sample.t_r - r["t_r"][GLOVE]))
        compared += 1
    return {"compared": compared, "missing_states": missing, "max_abs_torque_difference": worst,
            "mode": law.mode}
