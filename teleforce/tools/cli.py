"""The command line of the tools around the machine: ``record``, ``replay``, ``canlog``,
``display`` and ``certs``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.config import ConfigError
from common.keys import DEFAULT_MACHINE, Keys
from teleforce.flags import command
from teleforce.identify.cli import add_plant_flag
from teleforce.roles import (add_can_flags, add_zenoh_flags, can_config, machine_devices, setup_logging,
                             stop_on_signals, zenoh_config)


def cmd_record(args: argparse.Namespace) -> int:
    from teleforce.tools.record import record

    setup_logging(args, "record")
    if (args.split_mb is not None and args.split_mb <= 0) or (args.split_s is not None and args.split_s <= 0):
        print("teleforce record: --split-mb and --split-s must be > 0", file=sys.stderr)
        return 2
    count = record(args.out, Keys(args.machine), zenoh_config(args, listens=False), stop_on_signals(),
                   duration_s=args.duration_s, split_s=args.split_s,
                   split_bytes=int(args.split_mb * 1e6) if args.split_mb is not None else None)
    split = args.split_mb is not None or args.split_s is not None
    print(f"recorded {count} messages to {args.out.with_name(args.out.stem + '-NNNN' + args.out.suffix) if split else args.out}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from teleforce.configs import law_config
    from teleforce.tools.record import replay

    try:
        result = replay(args.file, law_config(args.config), Keys(args.machine))
    except (OSError, ValueError) as exc:
        print(f"teleforce replay: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    same = result["compared"] > 0 and result["max_abs_torque_difference"] <= args.tolerance
    print("replay reproduces the recorded torques" if same else "replay DIFFERS from the recorded torques")
    return 0 if same else 1


def add_record_parsers(sub) -> None:
    rec = command(
        sub, "record", cmd_record, help="record all of a machine's Zenoh traffic to an MCAP file",
        description="Subscribe to teleforce/<machine>/** and write every message, decoded to JSON with a JSON "
                    "Schema per message type (one channel per key), to an MCAP file any MCAP viewer opens. "
                    "Stops on Ctrl-C or after --duration-s. With --split-mb or --split-s it rotates; a write "
                    "that fails (a full disk) is reported on the event key as an alarm, and the recorder is a "
                    "liveliness token (alive/record/record) whose loss a watcher sees.")
    rec.add_argument("--out", type=Path, required=True, metavar="FILE", help="the MCAP file to write")
    rec.add_argument("--duration-s", type=float, metavar="S", help="stop after S seconds")
    rec.add_argument("--split-mb", type=float, metavar="MB",
                     help="rotate: a new file once this one holds MB megabytes of messages (before compression; "
                          "files FILE-0000.mcap, FILE-0001.mcap, ..., each complete when the next opens)")
    rec.add_argument("--split-s", type=float, metavar="S", help="rotate: a new file every S seconds")
    add_zenoh_flags(rec, listens=False)
    rep = command(
        sub, "replay", cmd_replay, help="feed a recording's states through the control law and compare the torques",
        description="Read an MCAP file written by `teleforce record`, run every recorded state through the "
                    "master's control law with the stick command and times the master used, and compare with "
                    "the recorded torques. Exit status 0 when they agree within --tolerance, 1 when not.")
    rep.add_argument("file", type=Path, help="the MCAP file")
    rep.add_argument("--config", type=Path, metavar="FILE", help="TOML file with a [law] table (the master's)")
    rep.add_argument("--machine", default=DEFAULT_MACHINE, help=f"machine name in the keys (default {DEFAULT_MACHINE})")
    rep.add_argument("--tolerance", type=float, default=1e-9, help="largest torque difference accepted")


def cmd_canlog(args: argparse.Namespace) -> int:
    from teleforce.tools.canlog import run_canlog

    setup_logging(args, "canlog")
    devices = machine_devices(args)
    run_canlog(can_config(args, devices), args.out, stop_on_signals(), devices.profile)
    return 0


def add_canlog_parser(sub) -> None:
    canlog = command(
        sub, "canlog", cmd_canlog, help="log the valve commands and valve-driver status on the CAN bus (JSON lines)",
        description="An independent listener: every valve command and valve-driver report on the bus, decoded "
                    "as the machine profile describes them (by cantools from its DBC, or by python-canopen from "
                    "its EDS files), not by the slave's decoders; one JSON line each with its receive stamp (wall "
                    "clock) and the axes it carries. The fault campaign measures times to neutral with it.")
    canlog.add_argument("--out", type=Path, required=True, metavar="FILE", help="the JSON-lines file to write")
    canlog.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_can_flags(canlog)


def cmd_display(args: argparse.Namespace) -> int:
    from teleforce.tools.display import serve

    setup_logging(args, "display")
    from slave.sim.plant import plant_or_default

    serve(Keys(args.machine), zenoh_config(args, listens=False), args.http_host, args.http_port, stop_on_signals(),
          plant=plant_or_default(args.plant))
    return 0


def add_display_parser(sub) -> None:
    display = command(
        sub, "display", cmd_display, help="the virtual space in a browser: machine pose, grasp, gauges, link, e-stop",
        description="Serve a web page (http://HTTP_HOST:HTTP_PORT/) showing the machine in 3-D (three.js, served "
                    "from the package: no network needed) and in a side view, posed from its piston strokes "
                    "through the simulator's kinematics, the object between the forks coloured by the "
                    "classifier (pink soft, red hard) and squeezed as the simulated machine reports, an orbiting "
                    "camera and the view from the cab, live T_r with the T_s "
                    "mark, k_tm, f_s and D, a strip chart, the link's latency, the safety state with an alarm when "
                    "the fail-safe has tripped, and an e-stop button. It subscribes over Zenoh like any client.")
    display.add_argument("--http-host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    display.add_argument("--http-port", type=int, default=8080, help="port to serve on (default 8080)")
    add_plant_flag(display, "the machine the page draws (its linkage and objects)")
    add_zenoh_flags(display, listens=False)


def cmd_certs(args: argparse.Namespace) -> int:
    from teleforce.tools.certs import ROLES, HostCert, make_site

    try:
        hosts = [HostCert.parse(spec) for spec in (args.host or [f"{role}=localhost,127.0.0.1" for role in ROLES])]
        written = make_site(args.out, args.site, hosts, days=args.days)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    for path in written:
        print(path)
    print(f"copy each {args.out}/<host>/ directory to that host's /etc/teleforce/pki; keep ca-key.pem off the hosts")
    return 0


def add_certs_parser(sub) -> None:
    certs = command(
        sub, "certs", cmd_certs, help="make a site CA and a certificate per host role, for Zenoh's mutual TLS",
        description="Write OUT/ca.pem and OUT/ca-key.pem (the site CA; an existing one in OUT is reused, so "
                    "hosts can be added later) and, per --host ROLE[@LABEL]=NAME[,NAME...], a directory "
                    "OUT/LABEL/ (LABEL defaults to the role) with ca.pem, ROLE.pem and ROLE-key.pem, to copy to "
                    "that host's /etc/teleforce/pki. The certificate's common name is the role (what "
                    "deploy/zenoh/access-control.json5 tells apart: master, slave, router, display); its subject "
                    "alternative names are the host's DNS names and IP addresses (what a TLS client checks). "
                    "Without --host: the four roles on localhost.")
    certs.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory for the PEM files")
    certs.add_argument("--site", default="teleforce site", help="organisation name in the certificates")
    certs.add_argument("--host", action="append", metavar="ROLE[@LABEL]=NAME[,NAME...]",
                       help="a host's role and names, e.g. slave=ex5.site.lan,10.0.0.2 or router@north=gw.north.lan "
                            "(repeatable)")
    certs.add_argument("--days", type=int, default=825, help="validity of the host certificates (default 825)")
