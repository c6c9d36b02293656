"""The command line of the benchmarks: ``teleforce bench`` (all, ``rtt``, ``cpu``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.config import ConfigError
from teleforce.flags import command
from teleforce.identify.cli import add_plant_flag


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "rtt":
        from teleforce.bench.rtt import run as run_rtt

        result = run_rtt(quick=args.quick, rounds=args.rounds or 5)
    elif args.what == "cpu":
        from teleforce.bench import cpu as bench_cpu

        profiles = args.profiles.split(",") if args.profiles else None
        if profiles and args.floor:
            raise ConfigError("bench cpu: --floor measures this code's own nodes, not --profiles")
        if profiles:
            from slave.devices import devices_for

            for p in profiles:
                devices_for(p)  # a bad profile stops here
        result = bench_cpu.run(args.against, args.rounds or 3, 5.0 if args.quick else 20.0,
                               progress=lambda line: print(f"bench cpu: {line}", file=sys.stderr),
                               deployed=args.deployed, profiles=profiles, flame=args.flame,
                               together=args.together, floor=args.floor)
    elif args.what == "site":
        from teleforce.bench import site as bench_site

        result = bench_site.run(args.pairs, 5.0 if args.quick else 20.0,
                                progress=lambda line: print(f"bench site: {line}", file=sys.stderr))
    elif args.what == "sim":
        from teleforce.bench import sim as bench_sim

        result = bench_sim.run(args.against, args.rounds or 3, 20.0 if args.quick else 60.0,
                               progress=lambda line: print(f"bench sim: {line}", file=sys.stderr))
    else:
        from slave.sim.plant import plant_or_default
        from teleforce.bench import run_bench

        plant_or_default(args.plant)  # a bad plant file stops here
        result = run_bench(quick=args.quick, progress=lambda line: print(f"bench: {line}", file=sys.stderr),
                           plant_path=args.plant)
    text = json.dumps(result, indent=2)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    print(text)
    return 0


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def _counts(text: str) -> list[int]:
    try:
        values = sorted({int(t) for t in text.split(",") if t.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated counts, got {text!r}") from None
    if not values or values[0] < 1:
        raise argparse.ArgumentTypeError("expected one or more counts of at least 1")
    return values


def add_parser(sub) -> None:
    bench = command(sub, "bench", cmd_bench, help="benchmarks that print figures (JSON)",
                           description="Benchmarks that print figures as JSON. Without WHAT, every figure: "
                                       "the full stack's round trip beside bare zenoh-python and raw UDP "
                                       "ping-pongs (ratios); master and slave loop periods and overruns, CPU per "
                                       "process and the CAN bus load at the default rates; 1 vs 10 "
                                       "machine/station pairs on one Zenoh network (RTT p99 ratio, cost per "
                                       "pair); the simulator's speed. `bench rtt`: the round trips alone. "
                                       "`bench cpu`: CPU per node, loops and RTT at the default rates, in "
                                       "alternating rounds beside another revision's code (--against REV). "
                                       "`bench sim`: the simulator's and the closed loop's speed and the paper "
                                       "experiment's speed and figures, beside --against REV's. `bench site "
                                       "--pairs 1,10,25,50`: one router carrying N machine/station pairs (N − 1 "
                                       "generated, one real pair running the paper scenario): the real pair's RTT "
                                       "and lost states, the router's CPU and memory, the generator's CPU.")
    bench.add_argument("what", nargs="?", choices=("rtt", "cpu", "sim", "site"),
                       help="rtt: the round-trip comparison; cpu: CPU per node, this code beside --against; sim: "
                            "the simulator's speed and the paper experiment's figures, beside --against; site: "
                            "one router carrying --pairs")
    bench.add_argument("--against", metavar="REV", help="cpu, sim: also run this git revision's code (e.g. a "
                                                        "commit before a change), round by round beside this code")
    bench.add_argument("--deployed", action="store_true",
                       help="cpu: also run this code with each role at its deployed priority (SCHED_FIFO where "
                            "permitted, as teleforce demo, soak and the systemd units start them), round by round "
                            "beside it at this process's priority")
    bench.add_argument("--together", action="store_true",
                       help="cpu: run the sides of each round at once (each stack on its own ports), so every "
                            "side sees the same seconds of a shared host; each node then shares the cores with "
                            "the other stacks")
    bench.add_argument("--floor", action="store_true",
                       help="cpu: each round also runs this code with the slave, then the master, replaced by its "
                            "I/O alone (its Zenoh session, keys and rate, the slave's CAN bus; no logic): what the "
                            "transport costs each node, and the share of its CPU that is its logic")
    bench.add_argument("--rounds", type=_positive, metavar="N",
                       help="rtt, cpu, sim: rounds per side, alternating (default 5 for rtt, whose host-wide swings "
                            "are the largest, 3 for cpu and sim)")
    bench.add_argument("--profiles", metavar="NAME,...",
                       help="cpu: this code on each of these machine profiles (files or shipped names, e.g. "
                            "teleforce,j1939,canopen), round by round, the first the reference of the CPU ratios: "
                            "RTT, CPU per node, loops, bus load and the slave's fail-safe stops")
    bench.add_argument("--pairs", type=_counts, default=[1, 10, 25, 50], metavar="N,...",
                       help="site: the numbers of pairs through the router, one run each (default 1,10,25,50)")
    bench.add_argument("--flame", type=Path, metavar="DIR",
                       help="cpu: after the rounds, one more run per side under py-spy (pip install py-spy), "
                            "writing DIR/SIDE-ROLE.svg flame graphs of the sim, slave and master")
    bench.add_argument("--quick", action="store_true", help="shorter runs")
    bench.add_argument("--out", type=Path, metavar="FILE", help="also write the JSON to FILE")
    add_plant_flag(bench)
