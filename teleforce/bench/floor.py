"""A node's I/O alone, for ``teleforce bench cpu --floor``: what its transport costs at its rate.

``python -m teleforce.bench.floor slave --listen EP --can-port N`` does each cycle (10 ms) what the slave
does on its edges and nothing else: takes the commands that came (Zenoh inbox, stamped on
arrival), drains the CAN bus, sends the valve frames, puts a state. ``... master --connect EP``
does each 2 ms what the master does on its edges: takes the states that came, and every second
cycle puts a command. The same sessions, keys, liveliness token, bus and rate as the nodes; the
payloads are built once (the other nodes count them as stale and go on), so the CPU measured is
the transport's, the loop's and the interpreter's floor under the node: what is left of a
node's CPU above it is its logic. Stops on SIGINT.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time

from common.keys import Keys
from common.messages import Command
from common.rate import Rate
from common.transport import ZenohConfig, open_session
from master.core import MasterConfig
from slave.can_bus import CanConfig, CanPort
from slave.core import NEUTRAL, SlaveConfig, SlaveCore
from slave.devices import devices_for


def slave_floor(endpoint: str, can_port: int, stop: threading.Event) -> None:
    """The slave's edges at its rate (100 Hz) until ``stop``."""
    keys, cfg, devices = Keys(), SlaveConfig(), devices_for(None)
    payload = SlaveCore(cfg, devices).encode_state()[1]  # a real state's size
    frames = devices.command_frames(NEUTRAL)
    with open_session(ZenohConfig(listen=(endpoint,))) as session, CanPort(CanConfig(port=can_port)) as port:
        commands = session.inbox(keys.cmd)
        state_pub = session.publisher(keys.state)
        session.token(keys.alive("slave", "slave"))
        rate = Rate(1.0 / cfg.rate_hz)
        while not stop.is_set():
            rate.wait()
            commands.take_all()
            port.drain()
            port.send_all(frames)
            state_pub.put(payload)


def master_floor(endpoint: str, stop: threading.Event, command_every: int | None = None) -> None:
    """The master's edges at 500 Hz until ``stop``, a command every ``command_every`` cycles (the
    master's own interval by default; 0: none, the states read alone)."""
    keys, cfg = Keys(), MasterConfig()
    every = cfg.command_every if command_every is None else command_every
    payload = Command(1, "master", time.monotonic_ns(), (0.0,) * 4, False, False, -1.0).encode()
    with open_session(ZenohConfig(connect=(endpoint,))) as session:
        cmd_pub = session.publisher(keys.cmd)
        states = session.inbox(keys.state)
        session.token(keys.alive("master", "master"))
        rate = Rate(1.0 / cfg.rate_hz)
        while not stop.is_set():
            rate.wait()
            states.take_all()
            if every and rate.cycles % every == 0:
                cmd_pub.put(payload)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m teleforce.bench.floor",
        description="A node's I/O alone, at its rate, on its keys and bus, without its logic: what the transport "
                    "costs it (teleforce bench cpu --floor runs these; docs/bench.md). Stops on Ctrl-C.")
    parser.add_argument("role", choices=("slave", "master"), help="slave: 100 Hz, listening, on the simulated CAN "
                        "bus; master: 500 Hz, connecting")
    parser.add_argument("--listen", metavar="ENDPOINT", help="slave: the endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--connect", metavar="ENDPOINT", help="master: the endpoint to connect to")
    parser.add_argument("--can-port", type=int, default=CanConfig().port, metavar="PORT",
                        help=f"slave: the simulated bus's UDP port (default {CanConfig().port})")
    parser.add_argument("--command-every", type=int, default=None, metavar="N",
                        help="master: a command every N cycles (default the master's own, 2; 0: none, so that "
                             "the slave's floor with and without commands gives what receiving them costs)")
    args = parser.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    if args.role == "slave":
        if not args.listen:
            parser.error("slave needs --listen")
        slave_floor(args.listen, args.can_port, stop)
    else:
        if not args.connect:
            parser.error("master needs --connect")
        if args.command_every is not None and args.command_every < 0:
            parser.error("--command-every must be 0 or more")
        master_floor(args.connect, stop, args.command_every)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
