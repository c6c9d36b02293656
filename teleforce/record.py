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
         "latency": m.LatencyReport, "sim": m.SimObject}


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
    return key[len(root) + 1:].split("/", 1)[0]


def _stamp(msg) -> int:
    return getattr(msg, "stamp_ns", 0) or getattr(msg, "state_rx_ns", 0)


class Recorder:
    """Write samples (key, payload, arrival ns) into an MCAP file; ``add`` is thread-safe."""

    def __init__(self, path: Path, keys: Keys) -> None:
        self.keys = keys
        self._fh = open(path, "wb")
        self._writer = Writer(self._fh)
        self._writer.start(profile="", library="teleforce")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._queue: queue.Queue = queue.Queue()
        self.count = 0
        self.undecoded = 0

    def add(self, key: str, payload: bytes) -> None:
        self._queue.put((key, payload, time.time_ns()))

    def flush(self) -> None:
        while True:
            try:
                key, payload, arrived = self._queue.get_nowait()
            except queue.Empty:
                return
            self._write(key, payload, arrived)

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
        self._writer.add_message(channel_id=self._channel(key, cls), log_time=arrived_ns, publish_time=stamp,
                                 data=json.dumps(data).encode(), sequence=self.count)
        self.count += 1

    def close(self) -> None:
        self.flush()
        self._writer.finish()
        self._fh.close()


def record(path: Path, keys: Keys, zenoh_cfg: ZenohConfig, stop: threading.Event,
           duration_s: float | None = None) -> int:
    recorder = Recorder(path, keys)
    started = time.monotonic()
    try:
        with open_session(zenoh_cfg) as session:
            session.subscribe(keys.everything, recorder.add)
            while not stop.is_set() and (duration_s is None or time.monotonic() - started < duration_s):
                time.sleep(0.05)
                recorder.flush()
    finally:
        recorder.close()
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
