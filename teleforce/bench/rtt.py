"""``teleforce bench rtt``: the full stack's round trip beside bare zenoh-python and raw UDP.

All three in one run, on loopback, each between two OS processes, at the same message rate and
payload size (a msgpack State's size), times taken on one host's monotonic clock:

* raw UDP: a Python socket ping-pong; the echo side replies at once;
* bare zenoh-python: two sessions, ping and pong keys, the echo replying from its subscriber
  callback, the pinger stamping the pong on arrival in its callback;
* full stack: ``teleforce sim``, ``slave`` and ``master`` as in the demo; the RTT is the master's
  own figure (command send → echo in the state, arrival stamps, the slave's hold time subtracted).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import transport
from common.axes import AXES
from common.latency import percentiles
from common.messages import State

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


def udp_pingpong(n: int, size: int, period_s: float) -> dict:
    port = free_port()
    echo = subprocess.Popen([sys.executable, "-m", "teleforce.bench.rtt", "udp-echo", str(port)], env=ROLE_ENV)
    try:
        time.sleep(0.5)
        rtts = []
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(1.0)
            payload = b"x" * size
            for _ in range(n + 20):
                t0 = time.monotonic_ns()
                s.sendto(payload, ("127.0.0.1", port))
                s.recvfrom(65535)
                rtts.append((time.monotonic_ns() - t0) * 1e-9)
                time.sleep(period_s)
            s.sendto(b"stop", ("127.0.0.1", port))
        return _summary(rtts[20:])
    finally:
        echo.wait(timeout=5)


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
def full_stack(duration_s: float) -> dict:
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
                                     "--duration-s", str(duration_s), "--stats", str(stats)],
                                    env=ROLE_ENV, timeout=duration_s + 30)
            if master.returncode != 0:
                raise RuntimeError("the master failed in the full-stack run")
            result = json.loads(stats.read_text())
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                p.wait(timeout=10)
    return {"rtt_ms": result["rtt_lifetime_ms"], "one_way_ms": result["one_way_ms"], "loop": result["loop"],
            "commands_sent": result["commands_sent"], "states_received": result["states_received"]}


def run(quick: bool = False) -> dict:
    n = 500 if quick else 3000
    size = state_payload_size()
    period = 0.005  # the slave's state rate, 200 Hz
    udp = udp_pingpong(n, size, period)
    bare = zenoh_pingpong(n, size, period)
    stack = full_stack(n * period)
    return {"payload_bytes": size, "period_ms": period * 1e3, "raw_udp_rtt_ms": udp, "bare_zenoh_rtt_ms": bare,
            "full_stack": stack,
            "ratio_p50_full_stack_over_bare_zenoh": round(stack["rtt_ms"]["p50"] / bare["p50"], 3),
            "ratio_p50_bare_zenoh_over_raw_udp": round(bare["p50"] / udp["p50"], 3)}


if __name__ == "__main__":
    if sys.argv[1] == "udp-echo":
        _udp_echo(int(sys.argv[2]))
    elif sys.argv[1] == "zenoh-echo":
        transport.reference_echo(sys.argv[2])
