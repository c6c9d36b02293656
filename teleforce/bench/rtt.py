"""``teleforce bench rtt``: the full stack's round trip beside bare zenoh-python and raw UDP.

All three in one run, on loopback, each between two OS processes, at the same message rate and
payload size (a msgpack State's size), times taken on one host's monotonic clock. Bare zenoh and
the full stack alternate over ``rounds`` rounds, so both see the same minutes of a shared host;
the ratio reported is the median of the rounds' ratios (each round's beside it):

* raw UDP: a Python socket ping-pong; the echo side replies at once;
* bare zenoh-python: two sessions, ping and pong keys, the echo replying from its subscriber
  callback, the pinger stamping the pong on arrival in its callback;
* full stack: ``teleforce sim``, ``slave`` and ``master`` as in the demo; the RTT is the master's
  own figure (command send → echo in the state, arrival stamps, the slave's hold time subtracted)
  over its last 5 s, after the stack's start-up.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import transport
from common.axes import AXES
from common.latency import percentiles
from common.messages import State
from slave.core import SlaveConfig

ROLE_ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def state_payload_size() -> int:
    zeros = (0.123456789,) * len(AXES)
    s = State(seq=123456, slave="slave", stamp_ns=time.monotonic_ns(), cmd_seq=123456, cmd_stamp_ns=time.monotonic_ns(),
              cmd_rx_ns=time.monotonic_ns(), hold_ns=1234567, y_s_m=zeros, ydot_s_mps=zeros, p_c_pa=zeros,
              p_r_pa=zeros, f_s_n=zeros, d_m=0.5, spool=zeros, safety="running", faults=())
    return len(s.encode())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _summary(rtts_s: list[float]) -> dict:
    return percentiles([r * 1e3 for r in rtts_s])


# -- raw UDP -----------------------------------------------------------------------------------
def _udp_echo(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        s.settimeout(30)
        while True:
            data, addr = s.recvfrom(65535)
            if data == b"stop":
                return
            s.sendto(data, addr)


def _udp_ping(s: socket.socket, port: int, seq: int, pad: bytes) -> None:
    """Send ping ``seq`` and read until its own echo: a reply to an earlier, retried ping is
    skipped, so no sample pairs one ping with another's echo."""
    tag = seq.to_bytes(8, "big")
    s.sendto(tag + pad, ("127.0.0.1", port))
    while s.recvfrom(65535)[0][:8] != tag:
        pass


def _await_udp_echo(s: socket.socket, port: int, pad: bytes, timeout_s: float = 20.0) -> int:
    """Ping until the echo process answers; returns the next free sequence number. The echo binds
    only once its interpreter has started, which a loaded host delays past any fixed sleep, and a
    datagram sent before the bind is gone."""
    deadline = time.monotonic() + timeout_s
    s.settimeout(0.2)
    seq = 0
    while True:
        seq += 1
        try:
            _udp_ping(s, port, seq, pad)
            return seq + 1
        except TimeoutError:
            if time.monotonic() > deadline:
                raise RuntimeError(f"bench: the UDP echo on port {port} did not answer within {timeout_s:.0f} s") from None


def udp_pingpong(n: int, size: int, period_s: float) -> dict:
    port = free_port()
    echo = subprocess.Popen([sys.executable, "-m", "teleforce.bench.rtt", "udp-echo", str(port)], env=ROLE_ENV)
    try:
        rtts = []
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            pad = b"x" * max(0, size - 8)
            first = _await_udp_echo(s, port, pad)
            s.settimeout(1.0)
            for seq in range(first, first + n + 20):
                t0 = time.monotonic_ns()
                _udp_ping(s, port, seq, pad)
                rtts.append((time.monotonic_ns() - t0) * 1e-9)
                time.sleep(period_s)
            s.sendto(b"stop", ("127.0.0.1", port))
        return _summary(rtts[20:])
    finally:
        try:
            echo.wait(timeout=5)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait()


# -- bare zenoh-python -------------------------------------------------------------------------
def zenoh_pingpong(n: int, size: int, period_s: float) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    echo = subprocess.Popen([sys.executable, "-m", "teleforce.bench.rtt", "zenoh-echo", endpoint], env=ROLE_ENV)
    try:
        rtts = transport.reference_ping(endpoint, n + 20, size, period_s)
        return _summary(rtts[20:])
    finally:
        echo.wait(timeout=10)


# -- full stack --------------------------------------------------------------------------------
WARMUP_S = 2.0  # the full stack's start-up (sessions, the simulator's compiled step), not measured


def full_stack(duration_s: float) -> dict:
    """The master's round trip over its last ``duration_s`` (at most its 5 s window), after ``WARMUP_S``."""
    port, can_port = free_port(), 40000 + os.getpid() % 20000
    endpoint = f"tcp/127.0.0.1:{port}"
    base = [sys.executable, "-m", "teleforce.cli"]
    can = ["--can-port", str(can_port), "--log-level", "WARNING"]
    with tempfile.TemporaryDirectory() as tmp:
        stats = Path(tmp) / "master.json"
        procs = [subprocess.Popen([*base, "slave", "--listen", endpoint, *can], env=ROLE_ENV),
                 subprocess.Popen([*base, "sim", "--connect", endpoint, *can], env=ROLE_ENV)]
        try:
            time.sleep(1.0)
            master = subprocess.run([*base, "master", "--connect", endpoint, "--log-level", "WARNING",
                                     "--duration-s", str(WARMUP_S + duration_s), "--stats", str(stats)],
                                    env=ROLE_ENV, timeout=WARMUP_S + duration_s + 30)
            if master.returncode != 0:
                raise RuntimeError("the master failed in the full-stack run")
            result = json.loads(stats.read_text())
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                p.wait(timeout=10)
    return {"rtt_ms": result["rtt_ms"], "rtt_whole_run_ms": result["rtt_lifetime_ms"], "one_way_ms": result["one_way_ms"], "loop": result["loop"],
            "commands_sent": result["commands_sent"], "states_received": result["states_received"]}


def run(quick: bool = False, rounds: int = 5) -> dict:
    if rounds < 1:
        raise ValueError("rounds must be at least 1")
    period = 1.0 / SlaveConfig().rate_hz  # the slave's state rate, 100 Hz
    n = round((2.5 if quick else 5.0) / period)  # 5 s: the master's window
    size = state_payload_size()
    udp = udp_pingpong(n, size, period)
    bare, stack = [], []
    for _ in range(rounds):
        bare.append(zenoh_pingpong(n, size, period))
        stack.append(full_stack(n * period))
    ratios = [round(f["rtt_ms"]["p50"] / b["p50"], 3) for b, f in zip(bare, stack)]
    middle = sorted(range(rounds), key=lambda k: ratios[k])[(rounds - 1) // 2]  # the median round
    return {"payload_bytes": size, "period_ms": period * 1e3, "rounds": rounds, "raw_udp_rtt_ms": udp,
            "bare_zenoh_rtt_ms": bare[middle], "full_stack": stack[middle],
            "ratio_p50_full_stack_over_bare_zenoh": statistics.median(ratios),
            "ratio_p50_full_stack_over_bare_zenoh_per_round": ratios,
            "p50_ms_per_round": {"bare_zenoh": [b["p50"] for b in bare], "full_stack": [f["rtt_ms"]["p50"] for f in stack]},
            "ratio_p50_bare_zenoh_over_raw_udp": round(bare[middle]["p50"] / udp["p50"], 3)}


if __name__ == "__main__":
    if sys.argv[1] == "udp-echo":
        _udp_echo(int(sys.argv[2]))
    elif sys.argv[1] == "zenoh-echo":
        transport.reference_echo(sys.argv[2])
