"""``teleforce relay``: a user-space TCP relay that impairs a Zenoh link (delay, jitter, loss,
blackouts, bandwidth), for hosts without ``tc netem``.

Put it in the path: the master connects to the relay, the relay connects to the slave. Each
direction gets its own ``common.impairment.Channel`` (with half the added round trip). A TCP
stream cannot lose bytes: ``common.impairment.StreamChannel`` turns a lost segment into a
retransmission and a blackout into a stalled stream, bytes in order (a late chunk holds back the
ones behind it), as TCP does on a lossy network; the simulated sweep's ``--link stream`` is the
same model.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque

from common.impairment import Channel, Schedule, StreamChannel
from common.latency import Lifetime

log = logging.getLogger("teleforce.relay")


class Gate:
    """When the schedule starts: at once, or (``armed=False``) when ``arm`` or ``toggle`` is called
    (SIGUSR1), so a fault campaign can impair a link that already carries a running session."""

    def __init__(self, armed: bool = True) -> None:
        self.origin = time.monotonic()  # the relay's clock zero (``serve`` sets it)
        self._armed_at: float | None = None if not armed else -1.0

    def arm(self) -> None:
        if self._armed_at is None:
            self._armed_at = time.monotonic()
            log.info("impairment starts")

    def toggle(self) -> None:
        """Start the impairment (its schedule from the beginning), or end it: a clean link again."""
        if self._armed_at is None:
            self.arm()
        else:
            self._armed_at = None
            log.info("impairment ends")

    @property
    def since_s(self) -> float | None:
        """Relay time at which the schedule starts (None: not yet)."""
        if self._armed_at is None:
            return None
        return 0.0 if self._armed_at < 0 else self._armed_at - self.origin


class GatedStream:
    """A ``StreamChannel`` on the relay's clock, impaired only while its gate is open."""

    def __init__(self, channel: Channel, gate: Gate | None = None, recovery: str = "fast") -> None:
        self.channel = channel
        self.gate = gate or Gate()
        self.recovery = recovery
        self._stream: StreamChannel | None = None
        self._since: float | None = None
        self._last_s = 0.0
        # what the relay gave each byte, from its read to its write (head-of-line waits and the
        # relay's own lateness included): a chunk holds as many messages as arrived together, so a
        # burst after a stall weighs as much as the messages in it
        self.delays_ms = Lifetime()

    def arrival(self, now_s: float, size: int) -> float:
        since = self.gate.since_s
        if since is None:  # not armed yet: a clean link
            self._last_s = max(self._last_s, now_s)
        else:
            if since != self._since:  # armed (again): the schedule from its start
                self._stream, self._since = StreamChannel(self.channel, self.recovery), since
            self._last_s = max(self._last_s, self._stream.arrival(now_s - since, size) + since)
        return self._last_s


class RoundTrips:
    """The round trip the relay gave the commands, paired as the simulated sweep's truth is
    (``experiments.links.link_round_trip_p50_ms``): each chunk up (master → slave) with the delay
    down of the first chunk the slave sent after that one was delivered. The sum of the two
    directions' medians is not it: under skewed jitter the median of a sum exceeds the sum of
    medians, and a stall's burst weighs on both directions at once."""

    PENDING = 100_000  # chunks up awaiting a chunk down; older ones are forgotten

    def __init__(self) -> None:
        self._pending: deque[tuple[float, float, int]] = deque(maxlen=self.PENDING)  # (written_s, delay_ms, bytes)
        self.trips_ms = Lifetime()

    def up(self, read_s: float, written_s: float, size: int) -> None:
        self._pending.append((written_s, (written_s - read_s) * 1e3, size))

    def down(self, read_s: float, written_s: float, size: int) -> None:
        delay_ms = (written_s - read_s) * 1e3
        while self._pending and self._pending[0][0] <= read_s:
            _, up_ms, n = self._pending.popleft()
            self.trips_ms.add(up_ms + delay_ms, n)


async def _pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, channel: GatedStream,
                t0: float, delivered=None) -> None:
    """Copy ``reader`` to ``writer`` through ``channel``; ``delivered(read_s, written_s, bytes)``
    is told of every chunk written."""
    queue: asyncio.Queue = asyncio.Queue()

    async def deliver() -> None:
        while True:
            item = await queue.get()
            if item is None:
                break
            when, data, read_s = item
            delay = when - (time.monotonic() - t0)
            if delay > 0:
                await asyncio.sleep(delay)
            writer.write(data)
            written_s = time.monotonic() - t0
            channel.delays_ms.add((written_s - read_s) * 1e3, len(data))
            if delivered is not None:
                delivered(read_s, written_s, len(data))
            await writer.drain()

    task = asyncio.create_task(deliver())
    try:
        while data := await reader.read(65536):
            read_s = time.monotonic() - t0
            await queue.put((channel.arrival(read_s, len(data)), data, read_s))
    finally:
        await queue.put(None)
        try:
            await task
        except (ConnectionError, asyncio.CancelledError):
            pass
        writer.close()


async def serve(listen: tuple[str, int], target: tuple[str, int], up: Schedule, down: Schedule,
                seed: int = 0, stop: asyncio.Event | None = None, gate: Gate | None = None,
                recovery: str = "fast") -> None:
    """Relay every connection to ``listen`` onto ``target``; ``up`` impairs listen → target;
    ``recovery``: how a lost segment is resent (``common.impairment.StreamChannel``)."""
    t0 = time.monotonic()
    gate = gate or Gate()
    gate.origin = t0
    counter = [0]
    open_links: dict[int, tuple[GatedStream, GatedStream, RoundTrips]] = {}

    async def handle(client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        counter[0] += 1
        k = counter[0]
        try:
            server_r, server_w = await asyncio.open_connection(*target)
        except OSError as exc:
            log.warning("cannot reach %s:%d: %s", *target, exc)
            client_w.close()
            return
        log.info("connection %d: %s → %s:%d", k, client_w.get_extra_info("peername"), *target)
        a = GatedStream(Channel(up, seed=2 * seed + 2 * k), gate, recovery)
        b = GatedStream(Channel(down, seed=2 * seed + 2 * k + 1), gate, recovery)
        trips = RoundTrips()
        open_links[k] = (a, b, trips)
        await asyncio.gather(_pump(client_r, server_w, a, t0, trips.up), _pump(server_r, client_w, b, t0, trips.down),
                             return_exceptions=True)
        _log_delays(k, *open_links.pop(k))

    server = await asyncio.start_server(handle, *listen)
    log.info("relay %s:%d → %s:%d", *listen, *target)
    async with server:
        if stop is None:
            await server.serve_forever()
        else:
            await stop.wait()
            for k, link in sorted(open_links.items()):
                _log_delays(k, *link)


DELAYS_LOGGED = "delays given"  # the relay log's line per connection: what it gave each direction


def _log_delays(k: int, up: GatedStream, down: GatedStream, trips: RoundTrips) -> None:
    """What the link gave each direction's bytes and the commands' round trip (the live sweep
    reads the round trip from the log)."""
    u, d, r = up.delays_ms.summary(), down.delays_ms.summary(), trips.trips_ms.summary()
    log.info("connection %d: %s: up p50 %s ms over %d bytes, down p50 %s ms over %d bytes, "
             "round trip p50 %s ms over %d bytes", k, DELAYS_LOGGED, u.get("p50", "nan"), u["n"],
             d.get("p50", "nan"), d["n"], r.get("p50", "nan"), r["n"])


def link_rtt_p50_ms(relay_log: str) -> float:
    """The round trip the relay gave its busiest connection's commands (``RoundTrips``)."""
    import re

    best = (-1, float("nan"))
    for m in re.finditer(rf"{DELAYS_LOGGED}: .* round trip p50 (\S+) ms over (\d+) bytes", relay_log):
        if int(m.group(2)) > best[0]:
            best = (int(m.group(2)), float(m.group(1)))
    return best[1]


def parse_address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)
