"""The site's load: K machine/station pairs' Zenoh traffic through one router, from one process.

Each pair is two client sessions of its own, as a slave and a master would hold them: its own
machine name (``teleforce/site<k>/...``), each side's liveliness token (the slave's ownership
follows the masters' tokens), the master's commands at 250 Hz and the slave's states at 100 Hz
with the real encoded sizes, each side's latency report twice a second, and each side
subscribed to what the other sends. The receivers are Zenoh-side rings (``Session.sink``): the
router routes every sample to them and this process spends no Python on them, so its own CPU
stays small beside the router's, which is what is measured. The pairs' sends are spread over
the milliseconds of each period, as independent stations' would be.

Run by ``teleforce bench site``: ``python -m teleforce.bench.site_load --connect EP --pairs K
--duration-s S`` prints ``ready`` once every session is open, then, after S seconds of traffic,
one JSON line: the messages sent, the pairs whose both sides received, the loop's overruns.
"""

from __future__ import annotations

import argparse
import json
import time

from common.keys import Keys
from common.messages import Command, LatencyReport, State
from common.rate import Rate
from common.transport import ZenohConfig, open_session
from master.core import MasterConfig
from slave.core import SlaveConfig

TICK_S = 0.001
CMD_EVERY = round(MasterConfig().command_every / MasterConfig().rate_hz / TICK_S)  # ticks, as the nodes send
STATE_EVERY = round(1.0 / SlaveConfig().rate_hz / TICK_S)
REPORT_EVERY = 500  # ticks: 2 Hz


def payloads(k: int) -> dict[str, bytes]:
    """Pair ``k``'s messages, encoded as the nodes encode them (their sizes are what matter here)."""
    master, slave = f"station{k}", f"machine{k}"
    four = (0.0, 0.0, 0.0, 0.0)
    cmd = Command(seq=1, master=master, stamp_ns=time.monotonic_ns(), y_m=(0.1, 0.0, 0.0, 0.0), enable=True,
                  estop=False, rtt_ms=1.0, state_seq=1)
    state = State(seq=1, slave=slave, stamp_ns=time.monotonic_ns(), cmd_seq=1, cmd_stamp_ns=1, cmd_rx_ns=1, hold_ns=1,
                  y_s_m=(0.01, 0.125, 0.175, 0.15), ydot_s_mps=four, p_c_pa=(1e6,) * 4, p_r_pa=(1e6,) * 4,
                  f_s_n=four, d_m=0.5, spool=four, safety="running", faults=(), owner=master, cmd_master=master)
    window = {"n": 400, "p50": 1.0, "p95": 1.5, "p99": 2.0, "max": 3.0}
    report = {"rtt_ms": window, "loop": {"period_ms": window, "target_ms": 5.0, "cycles": 1000, "overruns": 0}}
    return {"cmd": cmd.encode(), "state": state.encode(),
            "report_master": LatencyReport("master", time.monotonic_ns(), report).encode(),
            "report_slave": LatencyReport("slave", time.monotonic_ns(), report).encode()}


class Pair:
    def __init__(self, k: int, connect: str) -> None:
        cfg = ZenohConfig(mode="client", connect=(connect,))
        self.keys = Keys(f"site{k}")
        self.payload = payloads(k)
        self.offset = k  # which millisecond of the period this pair sends in
        self.station, self.machine = open_session(cfg), open_session(cfg)
        self.station.token(self.keys.alive("master", f"station{k}"))
        self.machine.token(self.keys.alive("slave", f"machine{k}"))
        self.cmd = self.station.publisher(self.keys.cmd)
        self.state = self.machine.publisher(self.keys.state)
        self.report_master = self.station.publisher(self.keys.latency("master"), real_time=False)
        self.report_slave = self.machine.publisher(self.keys.latency("slave"), real_time=False)
        self.machine_got = self.machine.sink(self.keys.cmd)
        self.station_got = self.station.sink(self.keys.state)
        self.machine.sink(self.keys.estop)
        self.got_cmd = self.got_state = False

    def tick(self, n: int) -> int:
        t = n + self.offset
        sent = 0
        if t % CMD_EVERY == 0:
            self.cmd.put(self.payload["cmd"])
            sent += 1
        if t % STATE_EVERY == 0:
            self.state.put(self.payload["state"])
            sent += 1
        if t % REPORT_EVERY == 0:
            self.report_master.put(self.payload["report_master"])
            self.report_slave.put(self.payload["report_slave"])
            sent += 2
        return sent

    def check(self) -> None:
        self.got_cmd = self.machine_got() or self.got_cmd
        self.got_state = self.station_got() or self.got_state

    def close(self) -> None:
        self.station.close()
        self.machine.close()


def run(connect: str, pairs: int, duration_s: float, first: int = 1, ready=lambda: None) -> dict:
    group = [Pair(first + k, connect) for k in range(pairs)]
    ready()  # every session open: the measurement may begin
    rate = Rate(TICK_S)
    sent = n = 0
    try:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            rate.wait()
            for pair in group:
                sent += pair.tick(n)
            n += 1
            if n % 1000 == 0:
                for pair in group:
                    pair.check()
        for pair in group:
            pair.check()
    finally:
        for pair in group:
            pair.close()
    return {"pairs": pairs, "messages_sent": sent, "ticks": n, "overruns": rate.overruns,
            "pairs_receiving_both_ways": sum(p.got_cmd and p.got_state for p in group)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m teleforce.bench.site_load", description=__doc__.split("\n\n")[0])
    p.add_argument("--connect", required=True, metavar="ENDPOINT", help="the router, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--pairs", type=int, required=True, help="how many pairs to play")
    p.add_argument("--duration-s", type=float, required=True, help="how long to play them")
    p.add_argument("--first", type=int, default=1, help="the first pair's number (default 1)")
    args = p.parse_args(argv)
    if args.pairs < 1 or args.duration_s <= 0:
        p.error("--pairs must be at least 1 and --duration-s > 0")
    result = run(args.connect, args.pairs, args.duration_s, args.first, ready=lambda: print("ready", flush=True))
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
