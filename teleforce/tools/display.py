"""``teleforce display``: the paper's virtual space in a browser, fed over Zenoh from any host.

A small HTTP server: ``/`` is the page, ``/snapshot`` the newest state, reaction, latency
reports and events as JSON (the page polls it ten times a second), ``POST /estop`` and
``POST /estop/release`` publish an e-stop on ``teleforce/<machine>/estop``, which the slave
holds until it is released and the operator re-enables at centre. It subscribes like any
third-party client: nothing of the master or slave runs here.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from common.keys import Keys
from common.messages import EStop, Event, LatencyReport, Reaction, State
from common.transport import ZenohConfig, open_session

log = logging.getLogger("teleforce.display")
PAGE = Path(__file__).with_name("display.html")


class Snapshot:
    """The newest of everything, updated from Zenoh callbacks."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.state: dict | None = None
        self.state_at = 0.0
        self.reaction: dict | None = None
        self.latency: dict[str, dict] = {}
        self.events: deque[dict] = deque(maxlen=20)

    def on_state(self, key: str, payload: bytes) -> None:
        self._on(State, payload, "state")

    def on_reaction(self, key: str, payload: bytes) -> None:
        self._on(Reaction, payload, "reaction")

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

    def as_json(self) -> bytes:
        with self.lock:
            age = time.monotonic() - self.state_at if self.state is not None else None
            return json.dumps({"state": self.state, "state_age_s": age, "reaction": self.reaction,
                               "latency": self.latency, "events": list(self.events)}).encode()


def serve(keys: Keys, zenoh_cfg: ZenohConfig, host: str, port: int, stop: threading.Event,
          ready: threading.Event | None = None) -> None:
    snap = Snapshot()
    page = PAGE.read_bytes()
    with open_session(zenoh_cfg) as session:
        session.subscribe(keys.state, snap.on_state)
        session.subscribe(keys.reaction, snap.on_reaction)
        session.subscribe(f"{keys.root}/latency/*", snap.on_latency)
        session.subscribe(keys.event, snap.on_event)
        estop_pub = session.publisher(keys.estop)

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
                    self._send(200, snap.as_json(), "application/json")
                else:
                    self._send(404, b"not found", "text/plain")

            def do_POST(self) -> None:  # noqa: N802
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
