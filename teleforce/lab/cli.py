"""The command line of the lab and its faults: ``teleforce faults`` and ``teleforce relay``."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from master.controls import CONTROL_HELP, CONTROLS
from teleforce.flags import add_out_dir, add_profile_flag, command
from teleforce.identify.cli import add_plant_flag
from teleforce.roles import setup_logging, stop_on_signals


def cmd_faults(args: argparse.Namespace) -> int:
    from slave.sim.plant import plant_or_default
    from teleforce.lab.faults import FAULTS, run_campaign
    from teleforce.lab.hosts import can_create_namespaces

    ok, why = can_create_namespaces()
    if not ok:
        print(f"teleforce faults: needs network namespaces ({why})", file=sys.stderr)
        return 2
    kinds = args.only.split(",") if args.only else None
    unknown = sorted(set(kinds or ()) - {f.name for f in FAULTS})
    if unknown:
        print(f"teleforce faults: unknown fault(s) {', '.join(unknown)}; known: "
              f"{', '.join(f.name for f in FAULTS)}", file=sys.stderr)
        return 2
    plant_or_default(args.plant)  # a bad plant file stops here
    body = run_campaign(args.out, args.trials, kinds, plant=args.plant, control=args.control, profile=args.profile)
    print(f"wrote {args.out}/faults.json and faults.md")
    return 0 if body["all_passed"] else 1


def add_faults_parser(sub) -> None:
    faults = command(
        sub, "faults", cmd_faults,
        help="the fault-injection campaign on real processes and namespace hosts (needs root)",
        description="Each fault kind N times on real processes (a fresh namespace lab per kind), measured on "
                    "the CAN bus by an independent listener: master kill and freeze, slave kill and freeze, "
                    "link cut (veth down), router restart, 20 % loss, a delay spike beyond the stop budget, "
                    "sensor silence, valve-driver power loss, and on a CANopen machine a valve driver leaving "
                    "OPERATIONAL or sending an emergency message (time to neutral against a bound, and whether "
                    "the machine stayed stopped until re-enabled at centre); malformed payloads, replayed "
                    "commands, a second master (no effect allowed). Crashes must be 0. Writes "
                    "DIR/faults.json and DIR/faults.md; exits 1 when any bound is missed.")
    faults.add_argument("--trials", type=int, default=3, help="trials per fault kind (default 3)")
    add_out_dir(faults, "out/faults")
    faults.add_argument("--only", metavar="KIND,...", help="run only these fault kinds")
    faults.add_argument("--control", choices=CONTROLS, default="improved",
                        help=f"the masters' control (default improved; {CONTROL_HELP})")
    add_plant_flag(faults)
    add_profile_flag(faults)


def cmd_relay(args: argparse.Namespace) -> int:
    import asyncio

    from common.impairment import Impairment, Schedule, load_schedule
    from teleforce.lab.profiles import resolve_profile
    from teleforce.lab.relay import parse_address, serve

    setup_logging(args, "relay")
    if args.schedule is not None:
        one_way = load_schedule(resolve_profile(args.schedule)).round_trip_halved()
    else:  # the added round trip is split between the two directions
        one_way = Schedule.constant(Impairment(delay_ms=args.delay_ms / 2.0, jitter_ms=args.jitter_ms,
                                               loss=args.loss / 100.0, bandwidth_kbps=args.bandwidth_kbps,
                                               jitter_shape=args.jitter_shape, loss_burst_packets=args.loss_burst))
    from teleforce.lab.relay import Gate

    stop = stop_on_signals()
    gate = Gate(armed=not args.on_signal)
    if args.on_signal:  # the impairment starts on SIGUSR1 (a fault campaign's injection)
        signal.signal(signal.SIGUSR1, lambda *_: gate.toggle())
    try:
        asyncio.run(_relay_until(serve, parse_address(args.listen), parse_address(args.target), one_way, stop,
                                 args.seed, gate, args.recovery))
    except ValueError as exc:
        print(f"teleforce relay: {exc}", file=sys.stderr)
        return 2
    return 0


async def _relay_until(serve, listen, target, schedule, stop: threading.Event, seed: int, gate,
                       recovery: str) -> None:
    import asyncio

    done = asyncio.Event()
    loop = asyncio.get_running_loop()
    threading.Thread(target=lambda: (stop.wait(), loop.call_soon_threadsafe(done.set)), daemon=True).start()
    await serve(listen, target, schedule, schedule, seed=seed, stop=done, gate=gate, recovery=recovery)


def add_relay_parser(sub) -> None:
    relay = command(
        sub, "relay", cmd_relay, help="a TCP relay that adds delay, jitter, loss and blackouts to a Zenoh link",
        description="Listen on HOST:PORT and relay every connection to the target HOST:PORT, delaying each "
                    "direction by half the added round trip, with jitter, loss (on TCP: a retransmission, "
                    "holding the stream behind it), bandwidth cap, or a schedule file of stages ([[stage]] at_s = ..., delay_ms "
                    "(round trip), jitter_ms, loss, blackout_s, bandwidth_kbps). Point the master's --connect "
                    "at the relay and the relay's --target at the slave.")
    relay.add_argument("--listen", required=True, metavar="HOST:PORT")
    relay.add_argument("--target", required=True, metavar="HOST:PORT")
    relay.add_argument("--delay-ms", type=float, default=0.0, help="added round-trip delay (default 0)")
    relay.add_argument("--jitter-ms", type=float, default=0.0, help="jitter σ per direction (default 0)")
    relay.add_argument("--loss", type=float, default=0.0, help="segment loss, %% (default 0)")
    relay.add_argument("--bandwidth-kbps", type=float, default=0.0, help="bandwidth cap (default: none)")
    relay.add_argument("--jitter-shape", choices=("gaussian", "gamma"), default="gaussian",
                       help="the extra delay's distribution: gaussian (default; clipped at -2 sigma) or gamma "
                            "(shape 2, never early: a queue's delay)")
    relay.add_argument("--loss-burst", type=float, default=1.0, metavar="N",
                       help="mean length of a loss burst in segments (Gilbert model; default 1: independent)")
    relay.add_argument("--schedule", "--profile", dest="schedule", metavar="FILE|PROFILE",
                       help="TOML schedule of stages, or a link profile's name (lab, 4g, 5g, starlink, geo: "
                            "teleforce/lab/profiles, each citing its sources); overrides the above")
    relay.add_argument("--recovery", choices=("fast", "rto"), default="fast",
                       help="how a lost segment is resent: fast (default; on three duplicate acknowledgements, about "
                            "a round trip later, or at the retransmission timeout; a lost copy backs off) or rto "
                            "(always at the timeout, round trip + 0.2 s: the worst case)")
    relay.add_argument("--seed", type=int, default=0)
    relay.add_argument("--on-signal", action="store_true",
                       help="relay cleanly until SIGUSR1, then apply the impairment (its schedule starts then); "
                            "SIGUSR1 again ends it")
    relay.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
