"""Zenoh sessions and the small interface the nodes use (the only module that imports zenoh).

Sessions come from an optional json5 file plus flags (mode, listen, connect). Defaults suit
teleoperation: multicast scouting off (explicit endpoints), a short lease so a silent peer is
noticed in well under a second, fast reconnect, a real-time queue of 16 batches per link (Zenoh's
2 drops samples after a stall of two periods), batches of 8 KiB (with Zenoh's 64 KiB, the
backlog after a stall left megabytes resident for good). Publishers are express and real-time
priority; subscribers stamp samples on arrival into a small inbox, from which a loop applies
only the newest (it never replays stale data after a stall) and accounts for the rest. Always
close the session (``with``): a session left open with a Python callback hangs the interpreter
at exit.

Security comes from the json5 file (``deploy/zenoh/*-tls.json5``: TLS endpoints, mutual TLS) plus
two optional files: ``tls_dir`` replaces the directory of every certificate and key the file
names (one config serves any install location), and ``access_control`` inserts a policy file as
the ``access_control`` section (``deploy/zenoh/access-control.json5``). Zenoh logs at WARN and
above go to stderr (``RUST_LOG`` overrides): a peer refused by mutual TLS shows there.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Literal, Protocol

import zenoh

from common.config import ConfigError, require

Mode = Literal["peer", "client", "router"]


TLS_FILES = ("root_ca_certificate", "listen_private_key", "listen_certificate", "connect_private_key",
             "connect_certificate")


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    mode: Mode | None = None  # None: the config file's mode, peer without one
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str = ""  # json5 file applied first; the fields above override it
    multicast_scouting: bool = False
    gossip: bool = True  # off: connect only to the endpoints given (a relay in the path stays in it)
    lease_ms: int = 1000
    keep_alive: int = 4
    tls_dir: str = ""  # directory holding the certificate files the config file names
    access_control: str = ""  # json5 file: the access_control section
    real_time_queue: int = 16  # batches a link holds for real-time samples; Zenoh's default is 2, its most 16
    batch_bytes: int = 8192  # a link's batch, negotiated down to the smaller side's; Zenoh's default 65535

    def __post_init__(self) -> None:
        require(self.mode in (None, "peer", "client", "router"), f"mode must be peer, client or router, got {self.mode!r}")
        for ep in (*self.listen, *self.connect):
            require("/" in ep, f"endpoint {ep!r}: expected PROTOCOL/ADDRESS:PORT, e.g. tcp/127.0.0.1:7447")
        require(self.lease_ms >= 100 and self.keep_alive >= 1, "lease_ms >= 100 and keep_alive >= 1")
        require(1 <= self.real_time_queue <= 16, f"real_time_queue must be 1..16 (Zenoh's bound), got {self.real_time_queue}")
        require(2048 <= self.batch_bytes <= 65535, f"batch_bytes must be 2048..65535, got {self.batch_bytes}")


def lease_ms_for(round_trip_ms: float) -> int:
    """A lease that outlasts an in-order link's stalls: ten of its round trips, at least the default.
    A lost segment holds a TCP stream a round trip, a lost copy two and more; a lease shorter than
    the stall closes the session (and every stall becomes a reconnection)."""
    return max(ZenohConfig().lease_ms, int(math.ceil(10.0 * round_trip_ms)))


def _from_file(path: str, what: str) -> str:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError as exc:
        raise ConfigError(f"{what} {path}: {exc.strerror}") from None


def build_config(cfg: ZenohConfig) -> zenoh.Config:
    if cfg.config_file:
        _from_file(cfg.config_file, "Zenoh config")  # a clear error for a missing file
        conf = zenoh.Config.from_file(cfg.config_file)
    else:
        conf = zenoh.Config()
    if cfg.mode is not None or not cfg.config_file:
        conf.insert_json5("mode", json.dumps(cfg.mode or "peer"))
    if cfg.tls_dir:
        for name in TLS_FILES:
            current = json.loads(conf.get_json(f"transport/link/tls/{name}"))
            if isinstance(current, str) and current:
                moved = os.path.join(cfg.tls_dir, os.path.basename(current))
                require(os.path.exists(moved), f"tls_dir: {moved} (the config's {name}) does not exist")
                conf.insert_json5(f"transport/link/tls/{name}", json.dumps(moved))
    if cfg.access_control:
        conf.insert_json5("access_control", _from_file(cfg.access_control, "access-control policy"))
    if cfg.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    if cfg.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    if not cfg.gossip:
        conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(cfg.lease_ms))
    conf.insert_json5("transport/link/tx/keep_alive", str(cfg.keep_alive))
    # Each express sample takes a batch of its own. With Zenoh's 2, a link whose sender thread is
    # held off for two periods (a host stall, a burst after one) drops the third sample: the
    # recorder lost states so. 16 rides out 160 ms at 100 Hz; a receiver applies the newest anyway.
    conf.insert_json5("transport/link/tx/queue/size/real_time", str(cfg.real_time_queue))
    # A receiver reads each batch into a buffer of the batch's size, held until the sample is
    # dropped; after a stall the backlog comes in at once. With 64 KiB batches a frozen slave
    # grew 3 MB in one step, in a Zenoh thread's arena, and kept it; with 8 KiB it did not.
    # Every message here is under 2 KiB, and a larger one is fragmented.
    conf.insert_json5("transport/link/tx/batch_size", str(cfg.batch_bytes))
    # Whole section: a single sub-key of this null-default section is refused.
    conf.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")
    return conf


_log_ready = False


def _init_zenoh_log() -> None:
    global _log_ready
    if not _log_ready:
        # The orchestrator's "scouting delay elapsed" at every client start is not a problem.
        zenoh.init_log_from_env_or("warn,zenoh::net::runtime::orchestrator=error")
        _log_ready = True


class Publisher(Protocol):
    def put(self, payload: bytes) -> None: ...

    @property
    def matching(self) -> bool:
        """Whether a subscriber is known for the key (a put without one goes nowhere)."""
        ...


class Inbox(Protocol):
    def take_all(self) -> list[tuple[bytes, int]]:
        """Every (payload, arrival time in monotonic ns) since the last call, oldest first."""
        ...


class _ZPublisher:
    """``matching`` is asked on every state by a loop that publishes only while someone listens,
    and it changes a few times a run: the first ask declares a matching listener, which keeps the
    answer (each ``matching_status`` is a call into Zenoh and its locks)."""

    def __init__(self, pub: zenoh.Publisher, keep: Callable[[object], None]) -> None:
        self._pub = pub
        self._keep = keep  # the session undeclares what it keeps, the listener with the rest
        self._listening = False
        self._matching: bool | None = None
        self._lock = threading.Lock()

    def put(self, payload: bytes) -> None:
        self._pub.put(payload)

    @property
    def matching(self) -> bool:
        if not self._listening:
            self._listening = True
            self._keep(self._pub.declare_matching_listener(self._on_matching))
            now = self._pub.matching_status.matching
            with self._lock:
                if self._matching is None:  # else the listener has already said, later than ``now``
                    self._matching = now
        return bool(self._matching)

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        with self._lock:
            self._matching = status.matching


class _ZInbox:
    """Samples stamped on arrival (Zenoh's callback thread), kept until the loop takes them.

    The stamp is what latency is measured from, so a loop's polling delay does not count as
    network time. Bounded: after a stall only the newest ``capacity`` samples remain, and the
    loop applies only the newest one anyway.
    """

    def __init__(self, capacity: int) -> None:
        self._samples: deque[tuple[bytes, int]] = deque(maxlen=capacity)
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        item = (sample.payload.to_bytes(), time.monotonic_ns())
        with self._lock:
            self._samples.append(item)

    def take_all(self) -> list[tuple[bytes, int]]:
        if not self._samples:  # most cycles: nothing new, no lock to take
            return []
        with self._lock:
            items = list(self._samples)
            self._samples.clear()
        return items


class Session:
    """A Zenoh session with the handful of calls teleforce needs."""

    def __init__(self, cfg: ZenohConfig) -> None:
        self.cfg = cfg
        _init_zenoh_log()
        self._z = zenoh.open(build_config(cfg))
        self._keep: list[object] = []  # declared entities live as long as the session
        self._lock = threading.Lock()

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        with self._lock:
            for entity in reversed(self._keep):
                try:
                    entity.undeclare()  # type: ignore[attr-defined]
                except Exception:
                    pass
            self._keep.clear()
            if self._z is not None:
                self._z.close()
                self._z = None

    @property
    def zid(self) -> str:
        return str(self._z.zid())

    def publisher(self, key: str, real_time: bool = True) -> _ZPublisher:
        pub = self._z.declare_publisher(
            key, express=real_time, priority=zenoh.Priority.REAL_TIME if real_time else zenoh.Priority.DATA,
            congestion_control=zenoh.CongestionControl.DROP)
        self._keep.append(pub)
        return _ZPublisher(pub, self._keep.append)

    def inbox(self, key: str, capacity: int = 64) -> _ZInbox:
        box = _ZInbox(capacity)
        self._keep.append(self._z.declare_subscriber(key, box))
        return box

    def subscribe(self, key: str, callback: Callable[[str, bytes], None], backlog: int | None = None) -> None:
        """Call back on a thread of the subscriber's for every sample (keep it short).

        Zenoh hands samples to that thread through a FIFO of 256 and waits when it is full, so a
        subscriber held off the CPU for longer than 256 samples backs up into the publisher, whose
        real-time queue then drops. ``backlog`` sizes that FIFO for a subscriber that must keep
        everything though it runs at low priority (the recorder).
        """
        if backlog is None:
            self._keep.append(self._z.declare_subscriber(key, lambda s: callback(str(s.key_expr), s.payload.to_bytes())))
            return
        sub = self._z.declare_subscriber(key, zenoh.handlers.FifoChannel(backlog))
        self._keep.append(sub)

        def drain() -> None:
            for s in sub:  # ends when the subscriber is undeclared
                callback(str(s.key_expr), s.payload.to_bytes())

        threading.Thread(target=drain, name=f"subscriber {key}", daemon=True).start()

    def sink(self, key: str) -> Callable[[], bool]:
        """A subscriber whose samples stay in Zenoh's own one-slot ring: the router routes every
        sample to this session, Python never handles them (a load generator's receivers). The
        call returned says whether a sample has come since the last call."""
        sub = self._z.declare_subscriber(key, zenoh.handlers.RingChannel(1))
        self._keep.append(sub)
        return lambda: sub.try_recv() is not None

    def put(self, key: str, payload: bytes) -> None:
        self._z.put(key, payload)

    def token(self, key: str) -> None:
        self._keep.append(self._z.liveliness().declare_token(key))

    def departures(self, key: str) -> deque[str]:
        """Keys of liveliness tokens matching ``key`` that disappeared, appended on Zenoh's thread
        for a loop to take (``popleft``)."""
        gone: deque[str] = deque()
        self.watch_alive(key, lambda k, alive: None if alive else gone.append(k))
        return gone

    def watch_alive(self, key: str, callback: Callable[[str, bool], None]) -> None:
        """Liveliness of tokens matching key: callback(key, alive) now for present ones, then on change."""
        sub = self._z.liveliness().declare_subscriber(
            key, lambda s: callback(str(s.key_expr), s.kind == zenoh.SampleKind.PUT), history=True)
        self._keep.append(sub)


def open_session(cfg: ZenohConfig) -> Session:
    return Session(cfg)


# -- the bare binding, as a reference for ``teleforce bench rtt`` -----------------------------------
def _reference_config(endpoint: str, listen: bool) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints" if listen else "connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def reference_echo(endpoint: str, timeout_s: float = 120.0) -> None:
    """Bare zenoh-python: put every sample of bench/ping back on bench/pong, from the callback."""
    done = threading.Event()
    with zenoh.open(_reference_config(endpoint, listen=True)) as session:
        pong = session.declare_publisher("bench/pong", express=True, priority=zenoh.Priority.REAL_TIME)

        def on_ping(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            if data == b"stop":
                done.set()
            else:
                pong.put(data)

        session.declare_subscriber("bench/ping", on_ping)
        done.wait(timeout=timeout_s)


def reference_ping(endpoint: str, n: int, size: int, period_s: float) -> list[float]:
    """Bare zenoh-python ping-pong against ``reference_echo``: RTTs in s, pongs stamped on arrival."""
    arrived: list[int] = []
    got = threading.Event()
    conf = _reference_config(endpoint, listen=False)
    conf.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")
    with zenoh.open(conf) as session:
        def on_pong(sample: zenoh.Sample) -> None:
            arrived.append(time.monotonic_ns())
            got.set()

        session.declare_subscriber("bench/pong", on_pong)
        ping = session.declare_publisher("bench/ping", express=True, priority=zenoh.Priority.REAL_TIME)
        deadline = time.monotonic() + 10.0
        while not ping.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        payload = b"x" * size
        rtts = []
        for _ in range(n):
            got.clear()
            t0 = time.monotonic_ns()
            ping.put(payload)
            if got.wait(1.0):
                rtts.append((arrived[-1] - t0) * 1e-9)
            time.sleep(period_s)
        ping.put(b"stop")
        time.sleep(0.2)
    return rtts
