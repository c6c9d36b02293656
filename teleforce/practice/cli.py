"""``teleforce practice``'s command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from master.controls import CONTROL_HELP, CONTROLS
from master.joystick_web import OBJECTS
from teleforce.flags import add_out_dir, command
from teleforce.identify.cli import add_plant_flag


def _cmd_practice(args: argparse.Namespace) -> int:
    from teleforce.practice.run import LOOPBACK, run_practice
    from teleforce.roles import stop_on_signals

    if not args.stale_s > 0.0:
        print(f"teleforce practice: --stale-s must be > 0 (got {args.stale_s})", file=sys.stderr)
        return 2
    if args.http_host not in LOOPBACK:
        if not args.allow_remote:
            print(f"teleforce practice: --http-host {args.http_host} would let anyone who reaches this address "
                  "drive the machine and release its e-stop (the page has no login); add --allow-remote if that "
                  "is what you mean", file=sys.stderr)
            return 2
        print(f"teleforce practice: WARNING: the page, and with it the sticks, is open to {args.http_host}",
              file=sys.stderr)
    stop = stop_on_signals()
    summary = run_practice(args.out, control=args.control, host=args.http_host, http_port=args.http_port,
                           port=args.port, can_port=args.can_port, machine=args.machine, config=args.config,
                           initial_object=args.object, stale_s=args.stale_s, plant=args.plant, stop=stop)
    print(f"wrote {args.out}/summary.json: {len(summary['scores'])} grasps scored")
    for s in summary["scores"]:
        felt = (f"felt at {s['felt_closing_mm']:.1f} mm, {s['felt_force_kn']:+.2f} kN" if s["felt"] else "not felt")
        print(f"  {s['object']:9} {felt:32} squeezed {s['stopped_compression_mm']:5.1f} mm when stopped, "
              f"k_tm {s['k_tm']:2d} {s['object_class']}")
    return 0


def add_parser(sub) -> None:
    p = command(sub, "practice", _cmd_practice,
                help="drive the simulated machine from a browser (gamepad or keyboard) and feel the grasp",
                description="Start the simulated machine and the slave, and serve a page "
                            "(http://HTTP_HOST:HTTP_PORT/) whose gamepad, or keyboard, is the master's sticks: "
                            "the 3-D virtual space, the reaction torque as rumble (pads that have it), a gauge "
                            "and a sound at the noticeable torque, and a score for each grasp (felt at what "
                            "closing and force, the squeeze when you stopped, k_tm, class). Gamepad: left stick "
                            "swing (x) and arm (y), right stick glove (x) and boom (y), hold LB to enable, B "
                            "is the e-stop. Keyboard: hold Space to enable; J/L glove, A/D swing, I/K boom, W/S "
                            "arm; Esc is the e-stop. The enable drops when the page's input stops (tab hidden, "
                            "pad unplugged, page closed): re-enable with the sticks at centre. Writes "
                            "DIR/summary.json on Ctrl-C.")
    add_out_dir(p, "out/practice")
    p.add_argument("--control", choices=CONTROLS, default="improved", help=f"control law (default improved; {CONTROL_HELP})")
    p.add_argument("--object", choices=OBJECTS[1:], default="foam", help="the object between the forks at the start "
                   "(default foam; the page changes it)")
    p.add_argument("--config", type=Path, metavar="FILE", help="TOML file with a [law] table for the master")
    p.add_argument("--http-host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1: "
                   "only this computer)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow an --http-host other than loopback: anyone who reaches it can drive the machine")
    p.add_argument("--http-port", type=int, default=8080, help="the page's port (default 8080)")
    p.add_argument("--stale-s", type=float, default=0.25,
                   help="the page's input older than this drops the enable (default 0.25 s)")
    p.add_argument("--port", type=int, default=7447, help="the slave's Zenoh TCP port on 127.0.0.1 (default 7447)")
    p.add_argument("--can-port", type=int, default=43113, help="udp_multicast CAN port (default 43113)")
    p.add_argument("--machine", default="ex5", help="machine name in the keys (default ex5)")
    add_plant_flag(p)
