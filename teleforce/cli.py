"""The ``teleforce`` command: every group's subcommands under one parser, and ``demo``.

Each group keeps its own command line beside its code: the roles (``roles``), the experiments
and calibrations (``experiments.cli``), the benchmarks (``bench.cli``), the lab and its faults
(``lab.cli``), the tools (``tools.cli``), identification, the safety case and the soak."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common.config import ConfigError
from master.controls import CONTROL_HELP, CONTROLS
from teleforce.bench.cli import add_parser as add_bench_parser
from teleforce.bringup.cli import add_parser as add_bringup_parser
from teleforce.configs import COMMAND_TABLES, apply_command_options, merge_file_lists
from teleforce.experiments.cli import add_parsers as add_experiment_parsers
from teleforce.experiments.cli import print_work
from teleforce.flags import add_out_dir, add_profile_flag, command
from teleforce.identify.cli import add_parsers as add_identify_parsers
from teleforce.identify.cli import add_plant_flag
from teleforce.lab.cli import add_faults_parser, add_relay_parser
from teleforce.practice.cli import add_parser as add_practice_parser
from teleforce.roles import add_role_parsers, add_router_parser
from teleforce.safety.cli import add_parsers as add_safety_parsers
from teleforce.soak.cli import add_parsers as add_soak_parsers
from teleforce.tools.cli import add_canlog_parser, add_certs_parser, add_display_parser, add_record_parsers

DESCRIPTION = """\
teleforce: force-feedback teleoperation for hydraulic construction robots.

The operator's joystick commands piston velocity; cylinder pressures come back as torque on the
stick, by the improved variable-gain velocity control of Yamada and co-workers: a noticeable
torque step when a grasp begins, and a torque gain that grows the softer the object.
Run `teleforce COMMAND --help` for each command."""


def _cmd_demo(args: argparse.Namespace) -> int:
    from teleforce.demo import run_demo
    from teleforce.launch import sigterm_interrupts

    sigterm_interrupts()
    config = args.config
    if args.scenario == "work" and config is None:
        from teleforce.experiments.work import AXES_CONFIG

        config = AXES_CONFIG
    summary = run_demo(args.out, control=args.control, duration_s=args.duration, port=args.port,
                       can_port=args.can_port, machine=args.machine, config=config, status=not args.quiet,
                       http_port=args.http_port, plant=args.plant, scenario=args.scenario, profile=args.profile)
    rtt = summary["rtt_ms"]
    print(f"wrote {args.out}/summary.json and timeline.csv (logs: {args.out}/*.log)")
    if args.scenario == "work":
        print_work(summary["work"])
    for obj in ("concrete", "tyre", "foam", "foam_stepwise") if args.scenario == "paper" else ():
        entry = summary[args.control][obj]
        felt = entry["felt_at"]
        where = (f"felt at {felt['t_s']:6.2f} s, closing {felt['compression_m']:.4f} m, D {felt['D']:.3f}"
                 if felt else "not felt")
        print(f"  {obj:14} {where:52} k_tm {entry['k_tm']:2d}  {entry['class']}")
    if rtt.get("n"):
        print(f"  RTT p50 {rtt['p50']:.3f} ms, p95 {rtt['p95']:.3f}, p99 {rtt['p99']:.3f}, max {rtt['max']:.3f} "
              f"({rtt['n']} samples); commands sent {summary['commands_sent']}, applied "
              f"{summary['commands_applied']}, states received {summary['states_received']}, "
              f"fail-safe events {summary['failsafe_events']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="teleforce", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    add_experiment_parsers(sub)
    add_bench_parser(sub)
    demo = command(
        sub, "demo", _cmd_demo, help="the whole system live: simulated machine, slave and master as three processes",
        description="Start the simulated machine, the slave and the master as three separate processes on "
                    "loopback (Zenoh between master and slave, the slave listening on tcp/127.0.0.1:PORT; CAN "
                    "over udp_multicast), run the paper's grasping scenario live in real time (about a minute) "
                    "with a live status line, stop all three cleanly (also on Ctrl-C), and write "
                    "DIR/summary.json and DIR/timeline.csv.")
    add_out_dir(demo, "out/demo")
    demo.add_argument("--control", choices=CONTROLS, default="improved",
                      help=f"control law (default improved; {CONTROL_HELP})")
    demo.add_argument("--scenario", choices=("paper", "work"), default="paper",
                      help="paper (default): the paper's grasping scenario on the glove; work: every stick, free "
                           "motion, the glove pressed into the ground, the swing against the wall, the block "
                           "lifted (per-axis laws from teleforce/experiments/axes.toml unless --config)")
    demo.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: the whole scenario)")
    demo.add_argument("--config", type=Path, metavar="FILE", help="TOML file with a [law] table for the master")
    demo.add_argument("--port", type=int, default=7447, help="the slave's Zenoh TCP port on 127.0.0.1 (default 7447)")
    demo.add_argument("--can-port", type=int, default=43113, help="udp_multicast CAN port (default 43113)")
    demo.add_argument("--machine", default="ex5", help="machine name in the keys (default ex5)")
    demo.add_argument("--http-port", type=int, default=8080,
                      help="the display's port on 127.0.0.1 (default 8080; another free one if taken)")
    demo.add_argument("--quiet", action="store_true", help="no live status line")
    add_plant_flag(demo)
    add_profile_flag(demo)

    add_certs_parser(sub)
    add_faults_parser(sub)
    add_role_parsers(sub)
    add_relay_parser(sub)
    add_record_parsers(sub)
    add_router_parser(sub)
    add_display_parser(sub)
    add_practice_parser(sub)
    add_canlog_parser(sub)
    add_bringup_parser(sub)
    add_identify_parsers(sub)
    add_safety_parsers(sub)
    add_soak_parsers(sub)
    return parser


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command in COMMAND_TABLES and getattr(args, "config", None) is not None:
            # The host config's [command] table becomes the defaults; parse again so flags win.
            apply_command_options(_subparser(parser, args.command), args.config, args.command)
            args = parser.parse_args(argv)
            merge_file_lists(args)
        return args.func(args)
    except ConfigError as exc:
        print(f"teleforce: config error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"teleforce: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
