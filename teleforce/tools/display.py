"""``teleforce display``: the paper's virtual space in a browser, fed over Zenoh from any host.

A small HTTP server: ``/`` is the page, ``/scene`` the machine's fixed dimensions
(``teleforce.tools.scene``), ``/web/…`` the page's vendored three.js, ``/snapshot`` the newest
state with the pose its strokes give, the reaction, the simulated machine's world, latency
reports and events as JSON (the page polls it ten times a second), ``POST /estop`` and
``POST /estop/release`` publish an e-stop on ``teleforce/<machine>/estop``, which the slave
holds until it is released and the operator re-enables at centre. It subscribes like any
third-party client: nothing of the master or slave runs here. ``teleforce practice`` adds its
sticks (``POST /input``) and its scores through a ``Practice`` hook.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Protocol

from common.keys import Keys
from common.messages import EStop, Event, LatencyReport, Reaction, SimWorld, State
from common.transport import ZenohConfig, open_session
from slave.sim.plant import MachineConfig, default_plant
from teleforce.tools import scene

log = logging.getLogger("teleforce.display")
PAGE = Path(__file__).with_name("display.html")
WEB = Path(__file__).with_name("web")
KINDS = {".js": "text/javascript; charset=utf-8", ".md": "text/plain; charset=utf-8", "": "text/plain; charset=utf-8"}


class Practice(Protocol):
    """What practice mode adds to the display: the page's sticks in, the grasps' scores out."""

    def on_input(self, body: bytes) -> tuple[int, dict]:
        """An input message from the page: (HTTP status, reply); bad input is counted, never raised."""
        ...

    def observe(self, state: dict | None, reaction: dict, world: dict | None) -> None:
        """Each reaction as it arrives, with the newest state and world (the grasp's score)."""
        ...

    def as_dict(self) -> dict: ...


class Snapshot:
    """The newest of everything, updated from Zenoh callbacks."""

    def __init__(self, observe=None) -> None:
        self.observe = observe  # called with (state, reaction, world) on each reaction
        self.lock = threading.Lock()
        self.state: dict | None = None
        self.state_at = 0.0
        self.reaction: dict | None = None
        self.latency: dict[str, dict] = {}
        self.events: deque[dict] = deque(maxlen=20)
        self.world: dict | None = None

    def on_state(self, key: str, payload: bytes) -> None:
        self._on(State, payload, "state")

    def on_reaction(self, key: str, payload: bytes) -> None:
        self._on(Reaction, payload, "reaction")

    def on_world(self, key: str, payload: bytes) -> None:
        self._on(SimWorld, payload, "world")

    def on_latency(self, key: str, payload: bytes) -> None:
        report = LatencyReport.try_decode(payload)
        if report is None:
            return
        with self.lock:
            self.latency[report.side] = report.stats

    def on_event(self, key: str, payload: bytes) -> None:
        event = Event.try_decode(payload)
        if event is None:
            return
        with self.lock:
            self.events.appendleft({"source": event.source, "kind": event.kind, "reason": event.reason,
                                    "at": time.time()})

    def _on(self, cls, payload: bytes, field: str) -> None:
        msg = cls.try_decode(payload)
        if msg is None:
            return
        with self.lock:
            setattr(self, field, msg.as_dict())
            if field == "state":
                self.state_at = time.monotonic()
            seen = (self.state, self.reaction, self.world)
        if field == "reaction" and self.observe is not None:
            self.observe(*seen)

    def as_dict(self, plant: MachineConfig) -> dict:
        with self.lock:
            age = time.monotonic() - self.state_at if self.state is not None else None
            state = self.state
            snap = {"state": state, "state_age_s": age, "reaction": self.reaction, "world": self.world,
                    "latency": dict(self.latency), "events": list(self.events)}
        model = snap["reaction"]["model_d_m"] if snap["reaction"] else -1.0
        snap["pose"] = (scene.pose(plant, state["y_s_m"], model if model >= plant.linkage.d_closed_m else None)
                        if state is not None else None)
        return snap


def web_file(name: str) -> Path | None:
    """A vendored file under ``web/`` by its path, or None: nothing outside it is served."""
    path = (WEB / name).resolve()
    return path if path.is_file() and WEB.resolve() in path.parents else None


def serve(keys: Keys, zenoh_cfg: ZenohConfig, host: str, port: int, stop: threading.Event,
          ready: threading.Event | None = None, plant: MachineConfig | None = None,
          practice: Practice | None = None) -> None:
    """``plant``: the machine whose geometry the page draws (the default plant unless given)."""
    snap = Snapshot(practice.observe if practice is not None else None)
    page = PAGE.read_bytes()
    plant = plant or default_plant()
    described = json.dumps({**scene.describe(plant), "practice": practice is not None}).encode()
    with open_session(zenoh_cfg) as session:
        session.subscribe(keys.state, snap.on_state)
        session.subscribe(keys.reaction, snap.on_reaction)
        session.subscribe(keys.sim_world, snap.on_world)
        session.subscribe(f"{keys.root}/latency/*", snap.on_latency)
        session.subscribe(keys.event, snap.on_event)
        estop_pub = session.publisher(keys.estop)

        def snapshot() -> bytes:
            body = snap.as_dict(plant)
            if practice is not None:
                body["practice"] = practice.as_dict()
            return json.dumps(body).encode()

        class Handler(BaseHTTPRequestHandler):
            def _send(self, code: int, body: bytes, kind: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Cache-Control", "no-store")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                if self.path in ("/", "/index.html"):
                    self._send(200, page, "text/html; charset=utf-8")
                elif self.path == "/snapshot":
                    self._send(200, snapshot(), "application/json")
                elif self.path == "/scene":
                    self._send(200, described, "application/json")
                elif self.path.startswith("/web/") and (path := web_file(self.path[len("/web/"):])) is not None:
                    self._send(200, path.read_bytes(), KINDS.get(path.suffix, "application/octet-stream"))
                else:
                    self._send(404, b"not found", "text/plain")

            def do_POST(self) -> None:  # noqa: N802
                if self.path == "/input" and practice is not None:
                    length = self.headers.get("Content-Length", "")
                    body = self.rfile.read(int(length)) if length.isdigit() and int(length) <= 4096 else b""
                    code, reply = practice.on_input(body)  # an empty or oversized body is refused there
                    self._send(code, json.dumps(reply).encode(), "application/json")
                    return
                if self.path not in ("/estop", "/estop/release"):
                    self._send(404, b"not found", "text/plain")
                    return
                engaged = self.path == "/estop"
                for _ in range(3):  # a few times: the e-stop must not be lost
                    estop_pub.put(EStop(f"display/{host}:{port}", time.monotonic_ns(), engaged).encode())
                log.warning("e-stop %s from the display (%s)", "engaged" if engaged else "released",
                            self.client_address[0])
                self._send(200, b'{"ok": true}', "application/json")

            def log_message(self, fmt: str, *args: object) -> None:
                log.debug(fmt, *args)

        httpd = ThreadingHTTPServer((host, port), Handler)
        log.info("display on http://%s:%d/", host, httpd.server_address[1])
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        if ready is not None:
            ready.set()
        try:
            stop.wait()
        finally:
            httpd.shutdown()
            httpd.server_close()
