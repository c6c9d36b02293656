"""The ``sim``, ``slave`` and ``master`` commands: flags → configs → the role's loop.

Started with no flags, the three find each other on loopback: the slave listens on
tcp/127.0.0.1:7447, the others connect to it; CAN is python-can's udp_multicast on its default
IPv4 group and port, confined to loopback.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import logging
import os
import signal
import sys
import threading
from pathlib import Path

from common.axes import AXES
from common.keys import DEFAULT_MACHINE, Keys
from common.transport import ZenohConfig
from master.controls import CONTROL_HELP, CONTROLS
from teleforce.flags import add_profile_flag, command
from teleforce.identify.cli import add_plant_flag

DEFAULT_SLAVE_ENDPOINT = "tcp/127.0.0.1:7447"
LOCAL_LISTEN = "tcp/127.0.0.1:0"


def add_zenoh_flags(p: argparse.ArgumentParser, listens: bool, host_config: bool = True) -> None:
    if host_config:
        p.add_argument("--config", type=Path, metavar="FILE",
                       help=f"host config (TOML) whose [{p.prog.split()[-1]}] table sets this command's options")
    g = p.add_argument_group("network (Zenoh)")
    g.add_argument("--machine", default=DEFAULT_MACHINE, help=f"machine name in the keys (default {DEFAULT_MACHINE})")
    g.add_argument("--mode", choices=("peer", "client", "router"), default=None,
                   help="Zenoh mode (default peer, or the --zenoh-config file's)")
    g.add_argument("--listen", action="append", metavar="ENDPOINT", default=None,
                   help=("endpoint to listen on, repeatable (default " +
                         (DEFAULT_SLAVE_ENDPOINT if listens else LOCAL_LISTEN) + ", or the --zenoh-config file's)"))
    g.add_argument("--connect", action="append", metavar="ENDPOINT", default=None,
                   help="endpoint to connect to, repeatable" +
                        (" (default: the --zenoh-config file's)" if listens else
                         f" (default {DEFAULT_SLAVE_ENDPOINT}, or the --zenoh-config file's)"))
    g.add_argument("--zenoh-config", type=Path, metavar="FILE",
                   help="Zenoh json5 config applied before the flags (deploy/zenoh/ has one per topology)")
    g.add_argument("--tls-dir", type=Path, metavar="DIR",
                   help="take the certificate files the Zenoh config names from DIR (made by `teleforce certs`)")
    g.add_argument("--access-control", type=Path, metavar="FILE",
                   help="Zenoh access-control policy (json5), e.g. deploy/zenoh/access-control.json5")
    g.add_argument("--no-gossip", action="store_true",
                   help="connect only to the given endpoints, never to peers learnt from others (keeps a relay in the path)")
    g.add_argument("--lease-ms", type=int, default=ZenohConfig().lease_ms, metavar="MS",
                   help="Zenoh's lease: a link that delivers nothing this long is closed and reopened. Keep it "
                        "above the link's longest stall: on an in-order link a lost segment holds it a round "
                        "trip, a lost copy more than two (default %(default)s; the fail-safe does not wait for it)")
    g.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def add_can_flags(p: argparse.ArgumentParser) -> None:
    """The bus flags and ``--profile``, the machine profile."""
    g = p.add_argument_group("CAN (python-can) and the machine's devices")
    add_profile_flag(p, g)
    g.add_argument("--can-interface", default=None, choices=("udp_multicast", "socketcan", "virtual"),
                   help="python-can interface (default: the profile's; udp_multicast, for simulation on one "
                        "host, in the shipped ones)")
    g.add_argument("--can-channel", default=None,
                   help="channel: a multicast group for udp_multicast (default 239.74.163.2), can0 for socketcan "
                        "(default: the profile's, else these)")
    g.add_argument("--can-port", type=int, default=43113, help="UDP port of udp_multicast (default 43113)")
    g.add_argument("--can-bitrate", type=int, default=None, help="bit rate (default: the profile's, 500000 in the "
                                                                  "shipped ones)")


def zenoh_config(args: argparse.Namespace, listens: bool) -> ZenohConfig:
    listen = args.listen
    connect = args.connect
    if args.zenoh_config is not None:  # the file's endpoints, unless flags name others
        listen, connect = listen or [], connect or []
    if listen is None and args.mode == "client":
        listen = []  # a client only connects (to a router)
    if listen is None:
        listen = [DEFAULT_SLAVE_ENDPOINT] if listens and not connect else ([] if listens else [LOCAL_LISTEN])
    if connect is None:
        connect = [] if listens else [DEFAULT_SLAVE_ENDPOINT]
    return ZenohConfig(mode=args.mode, listen=tuple(listen), connect=tuple(connect),
                       config_file=str(args.zenoh_config or ""), gossip=not args.no_gossip,
                       tls_dir=str(args.tls_dir or ""), access_control=str(args.access_control or ""),
                       lease_ms=args.lease_ms)


def machine_devices(args: argparse.Namespace):
    """The devices of the ``--profile`` machine profile (checked against its DBC before anything runs)."""
    from slave.devices import devices_for

    return devices_for(args.profile)


def can_config(args: argparse.Namespace, devices=None):
    """The bus: the flags where given, else the machine profile's ``[bus]``."""
    from slave.can_bus import CanConfig

    bus = (devices or machine_devices(args)).profile.bus
    interface = args.can_interface or bus.interface
    channel = args.can_channel or (bus.channel if interface == bus.interface else "") or (
        "can0" if interface == "socketcan" else CanConfig().channel)
    return CanConfig(interface=interface, channel=channel, port=args.can_port,
                     bitrate=args.can_bitrate or bus.bitrate_bps)


def stop_on_signals() -> threading.Event:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def setup_logging(args: argparse.Namespace, role: str) -> None:
    """What every node process sets up first: its log, the interpreter's switch interval and the
    allocator's arenas."""
    # A real-time loop shares the interpreter with Zenoh's callback threads: switch often so a
    # sample's arrival stamp is not held back by the 5 ms default switch interval.
    sys.setswitchinterval(0.0005)
    _few_malloc_arenas()
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format=f"%(asctime)s {role} %(levelname)s %(message)s")


def _few_malloc_arenas(arenas: int = 2) -> None:
    """At most ``arenas`` glibc malloc arenas (the default allows 8 per core). Zenoh's threads
    would each take one, and what a thread frees stays in its arena for that thread alone: after a
    stall the backlog decoded at once raised each arena's high-water mark, and the slave's memory
    grew with every freeze of the soak (35 freezes of 0.3 s: +4.2 MB; with two arenas +0.1 MB).
    A MALLOC_ARENA_MAX in the environment wins; other C libraries are left as they are."""
    if "MALLOC_ARENA_MAX" in os.environ:
        return
    try:
        ctypes.CDLL(None).mallopt(-8, arenas)  # M_ARENA_MAX, glibc's malloc.h
    except (OSError, AttributeError):
        pass


def cmd_sim(args: argparse.Namespace) -> int:
    stop = stop_on_signals()  # first: a signal during start-up stops the process cleanly too
    from slave.sim.plant import plant_or_default
    from slave.sim.devices import DeviceFaults
    from slave.sim.process import run_sim

    setup_logging(args, "sim")
    zcfg = None if args.no_zenoh else zenoh_config(args, listens=False)
    faults = DeviceFaults()
    signal.signal(signal.SIGUSR1, lambda *_: faults.toggle_sensors())
    signal.signal(signal.SIGUSR2, lambda *_: faults.toggle_drivers())
    signal.signal(signal.SIGRTMIN, lambda *_: faults.request_leave_operational())
    signal.signal(signal.SIGRTMIN + 1, lambda *_: faults.request_emergency())
    devices = machine_devices(args)
    plant = plant_or_default(args.plant)
    if args.free_space:
        from teleforce.experiments.calibrate_axes import in_free_space

        plant = in_free_space(plant)
    run_sim(can_config(args, devices), zcfg, Keys(args.machine), stop, rate_hz=args.rate_hz,
            initial_object=args.object or "", seed=args.seed, faults=faults, plant=plant,
            devices=devices, reversed_strokes=tuple(AXES.index(a) for a in args.reverse_stroke or ()),
            reversed_valves=tuple(AXES.index(a) for a in args.reverse_valve or ()))
    return 0


def cmd_slave(args: argparse.Namespace) -> int:
    stop = stop_on_signals()  # first: a signal during start-up stops the process cleanly too
    from slave.core import SlaveConfig
    from slave.node import run_slave

    from slave.grasp_guard import GuardConfig
    from teleforce.configs import law_config

    setup_logging(args, "slave")
    cfg = SlaveConfig(slave_id=args.id, rate_hz=args.rate_hz, cmd_timeout_s=args.cmd_timeout_s,
                      cmd_timeout_max_s=(args.cmd_timeout_max_s if args.cmd_timeout_max_s is not None else max(
                          min(SlaveConfig().cmd_timeout_max_s, args.owner_timeout_s), args.cmd_timeout_s)),
                      cmd_blind_run_s=(args.cmd_blind_run_s if args.cmd_blind_run_s is not None
                                       else max(SlaveConfig().cmd_blind_run_s, args.cmd_timeout_s)),
                      playout_max_s=args.playout_max_s,
                      rtt_stop_budget_ms=args.rtt_budget_ms, swing_ramp_s=args.swing_ramp_s,
                      owner_timeout_s=args.owner_timeout_s, takeover_by=tuple(args.takeover_by or ()),
                      law=law_config(args.config),
                      guard=GuardConfig(past_contact_m=args.guard_past_contact_m, creep=args.guard_creep,
                                        release_rate_per_s=args.guard_release_rate))
    devices = machine_devices(args)
    run_slave(cfg, zenoh_config(args, listens=True), can_config(args, devices), Keys(args.machine), stop,
              stats_path=args.stats, devices=devices)
    return 0


def cmd_master(args: argparse.Namespace) -> int:
    stop = stop_on_signals()  # first: a signal during start-up stops the process cleanly too
    from dataclasses import replace

    from master.core import MasterConfig
    from master.node import run_master
    from master.operator import ScriptedDevice
    from master.scenario import paper_scenario

    from teleforce.configs import law_config

    setup_logging(args, "master")
    law = law_config(args.config)
    guard = mediated = False
    if args.control:
        mode, guard, mediated = CONTROLS[args.control]
        law = replace(law, mode=mode)
    from master.latency_policy import LatencyPolicyConfig

    policy = LatencyPolicyConfig(warn_ms=args.rtt_warn_ms, guard_ms=args.rtt_guard_ms, degrade_ms=args.rtt_degrade_ms,
                                 stop_ms=args.rtt_stop_ms, degrade_scale=args.degrade_scale,
                                 trend_horizon_s=args.rtt_trend_s)
    cfg = MasterConfig(master_id=args.id, rate_hz=args.rate_hz, command_every=args.command_every,
                       state_timeout_s=args.state_timeout_s, law=law,
                       state_timeout_max_s=max(args.state_timeout_s, MasterConfig().state_timeout_max_s
                                               if args.state_timeout_max_s is None else args.state_timeout_max_s),
                       latency=policy, guard=guard, mediated=mediated, stats_window_s=args.stats_window_s)
    if args.operator == "lines":
        from master.operator import LineDevice

        device = LineDevice(sys.stdin)
    elif args.operator == "work":
        from master.operator import WorkDevice

        device = WorkDevice()
    elif args.operator == "evdev":
        from master.joystick_evdev import EvdevConfig, EvdevJoystick, open_device

        if not args.evdev_device or len(args.evdev_device) > 2:
            print("teleforce master: --operator evdev needs --evdev-device /dev/input/eventN, once (both sticks "
                  "on one device) or twice (left stick, then right)", file=sys.stderr)
            return 2
        device = EvdevJoystick([open_device(path) for path in args.evdev_device], EvdevConfig(pattern=args.sticks or "iso"))
    elif args.operator == "sdl":
        from master.joystick_sdl import SdlJoystick
        from teleforce.configs import joystick_config

        device = SdlJoystick(joystick_config(args.config, args.joystick_index, args.sticks))
        logging.getLogger("teleforce.master").info("joystick: %s", device.name)
    else:
        from slave.sim.plant import plant_or_default

        widths = {name: obj.width_m for name, obj in plant_or_default(args.plant).objects().items()}
        from functools import partial

        scenario = partial(paper_scenario, widths, mode=law.mode)  # a fresh one per run
        device = ScriptedDevice(scenario(), repeat=scenario if args.repeat else None, seed=args.seed)
    if args.duration_s is not None:
        threading.Timer(args.duration_s, stop.set).start()
    stats = run_master(cfg, zenoh_config(args, listens=False), Keys(args.machine), device, stop,
                       record=args.record, exit_when_done=args.exit_when_done)
    if args.stats is not None:
        args.stats.write_text(json.dumps(stats, indent=2) + "\n")
    return 0


def add_role_parsers(sub) -> None:
    from slave.grasp_guard import GuardConfig  # the guard's defaults for the slave's flags

    sim = command(
        sub, "sim", cmd_sim, help="the simulated machine: valve drivers and sensor modules on the CAN bus",
        description="The simulated machine as its own process: it reads VALVE_CMD frames (going neutral on "
                    "its own after 50 ms without a fresh, intact command), steps the hydraulics in real time, "
                    "and sends STROKE, PRESSURE_CAP, PRESSURE_ROD and VALVE_STATUS frames. Over Zenoh it takes "
                    "requests for the object between the forks. Device failures for fault campaigns: SIGUSR1 "
                    "silences the sensor modules (again: they send again), SIGUSR2 cuts the valve drivers' power "
                    "(again: they boot again); on a CANopen machine SIGRTMIN drops the glove's valve driver out "
                    "of OPERATIONAL and SIGRTMIN+1 makes it send an emergency message.")
    sim.add_argument("--object", choices=("concrete", "tyre", "foam"), help="object between the forks at start")
    sim.add_argument("--rate-hz", type=float, default=200.0,
                     help="physics and sensor-frame rate (default 200: its valve drivers check their 50 ms "
                          "timeout once a cycle)")
    sim.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    sim.add_argument("--no-zenoh", action="store_true", help="CAN only: no object requests")
    sim.add_argument("--reverse-stroke", action="append", choices=AXES, metavar="AXIS",
                     help="wire this axis's stroke sensor backwards (it counts from the other end), repeatable: "
                          "what `teleforce bringup` must find")
    sim.add_argument("--reverse-valve", action="append", choices=AXES, metavar="AXIS",
                     help="plumb this axis's valve the other way round (the piston moves against its command), "
                          "repeatable: what `teleforce bringup` must find")
    sim.add_argument("--free-space", action="store_true",
                     help="nothing in reach: the ground and the wall out of the way, as for the free grasping "
                          "experiment (a real machine on its stand; `teleforce bringup`'s f_pre steps)")
    add_plant_flag(sim)
    add_zenoh_flags(sim, listens=False)
    add_can_flags(sim)

    slave = command(
        sub, "slave", cmd_slave, help="the machine-side node: commands in over Zenoh, valves and sensors over CAN",
        description="The slave: a fixed-rate loop taking the newest command (stale or malformed ones are "
                    "counted and dropped), a velocity servo per cylinder, valve frames out and sensor frames in "
                    "over CAN, the state published over Zenoh with the echo of the applied command. Valves go "
                    "neutral, latched until a centred, enabled command, on: no fresh valid command, e-stop, "
                    "enable released, the owning master gone, sensors silent or out of range, the RTT over "
                    "budget, the valve drivers gone neutral, a stalled loop. One master owns the machine: the "
                    "first to enable at centre; others are refused (reported on the event key) until it "
                    "releases, is lost (liveliness) or is silent for --owner-timeout-s.")
    slave.add_argument("--id", default="slave", help="this slave's id (default slave)")
    slave.add_argument("--rate-hz", type=float, default=100.0,
                       help="loop rate (default 100: the CAN devices' 10 ms cycle)")
    slave.add_argument("--cmd-timeout-s", type=float, default=0.1,
                       help="command timeout on a clean link (default 0.1 s)")
    slave.add_argument("--cmd-timeout-max-s", type=float, default=None, metavar="S",
                       help="the safe maximum a jittery link may lengthen the command timeout to: it allows twice "
                            "the longest gap between commands of the last 30 s that the link made (the master's "
                            "stamps continuous) and the timeout allowed; a gap that stopped the machine never "
                            "counts, and it never grows while the link is silent (default 1 s, at most "
                            "--owner-timeout-s, at least --cmd-timeout-s; equal to --cmd-timeout-s: a fixed timeout)")
    slave.add_argument("--cmd-blind-run-s", type=float, default=None, metavar="S",
                       help="the most the machine may move on a command not renewed, in seconds at full speed: "
                            "the commanded speed is integrated from the last command, so a gap the lengthened "
                            "timeout allows stops the machine anyway once it has moved this far (default 0.5 s, "
                            "60 mm of the glove's stroke; at least --cmd-timeout-s)")
    slave.add_argument("--playout-max-s", type=float, default=0.25, metavar="S",
                       help="the most a command waits in the playout buffer, which applies commands at the pace "
                            "they were sent when a jittery link delivers them in bursts; its depth follows the "
                            "measured jitter (0 on a clean link); a stop never waits (default 0.25 s; 0: none)")
    slave.add_argument("--rtt-budget-ms", type=float, default=250.0,
                       help="stop when the master's measured round trip exceeds this (default 250 ms)")
    slave.add_argument("--swing-ramp-s", type=float, default=0.0,
                       help="ramp the swing to neutral over this time on a stop, at most 0.2 s (default 0: at once)")
    slave.add_argument("--owner-timeout-s", type=float, default=1.0,
                       help="free the machine when its owning master sends nothing this long (default 1 s)")
    slave.add_argument("--takeover-by", action="append", metavar="MASTER_ID",
                       help="a master that may take the machine from its owner (repeatable; default none: "
                            "another station waits until the owner releases or is lost)")
    guard = GuardConfig()
    slave.add_argument("--guard-past-contact-m", type=float, default=guard.past_contact_m, metavar="M",
                       help="grasp guard, for masters that ask for it (controls guarded and mediated): how far past "
                            f"d* the glove may close on a contact the master has not seen yet (default "
                            f"{guard.past_contact_m:g} m); the config's [law] table gives its contact test")
    slave.add_argument("--guard-release-rate", type=float, default=guard.release_rate_per_s, metavar="PER_S",
                       help="grasp guard: once the master has seen the contact, the held closing rises to the "
                            f"operator's command at this rate, Y_m per second (default {guard.release_rate_per_s:g}: "
                            "no jolt against the object)")
    slave.add_argument("--guard-creep", type=float, default=guard.creep, metavar="SHARE",
                       help="grasp guard: share of the commanded closing let through where it holds, in [0, 0.9] "
                            "(default 0: the closing stops; more lets the glove on into the object)")
    slave.add_argument("--stats", type=Path, metavar="FILE", help="write the final statistics as JSON on exit")
    add_zenoh_flags(slave, listens=True)
    add_can_flags(slave)

    master = command(
        sub, "master", cmd_master, help="the operator-station node: operator in, commands out, reaction torque back",
        description="The master: a fixed-rate loop reading the operator, publishing commands, taking the "
                    "newest state and computing the reaction torque with the control law (zero torque when "
                    "the state is stale). --operator scripted is the simulated operator playing the paper's "
                    "grasping scenario.")
    master.add_argument("--id", default="master", help="this master's id (default master)")
    master.add_argument("--operator", choices=("scripted", "work", "lines", "sdl", "evdev"), default="scripted",
                        help="operator device: scripted (default), the simulated operator playing the paper's "
                             "scenario; work, a simulated operator on every stick playing the work scenario "
                             "(free motion, the ground, the wall, the block lifted; give the per-axis laws with "
                             "--config, e.g. teleforce/experiments/axes.toml); lines, sticks and switches as "
                             "lines on stdin: 'stick Y', 'axes G S B A', "
                             "'enable 0|1', 'estop 0|1', 'quit'; sdl, a force-feedback joystick through SDL2 "
                             "(mapping in the config's [joystick] table), a plain gamepad rumbling instead; evdev, a Linux "
                             "force-feedback stick through /dev/input (FF_CONSTANT and FF_SPRING)")
    master.add_argument("--evdev-device", metavar="PATH", action="append",
                        help="--operator evdev: the event device, /dev/input/eventN; twice for two joysticks, the "
                             "left stick's first")
    master.add_argument("--sticks", choices=("iso", "paper"),
                        help="sdl, evdev: which stick axis moves which cylinder (default iso, or the [joystick] "
                             "table's pattern): iso, left stick swing and arm, right stick boom and glove; paper, "
                             "the glove alone on the left stick's fore-aft axis, swing on its side-to-side, boom "
                             "and arm on the right stick")
    master.add_argument("--joystick-index", type=int, metavar="N", help="--operator sdl: SDL device index")
    master.add_argument("--control", choices=CONTROLS, help=f"override the config's mode; {CONTROL_HELP}")
    master.add_argument("--config", type=Path, metavar="FILE",
                        help="host config (TOML): [law] parameters, the [joystick] mapping, [master] options")
    master.add_argument("--rate-hz", type=float, default=500.0, help="loop rate (default 500)")
    master.add_argument("--command-every", type=int, default=2, metavar="N",
                        help="publish a command every N cycles (default 2: 250 Hz; a change of enable or "
                             "e-stop goes at once)")
    master.add_argument("--state-timeout-s", type=float, default=0.1,
                        help="no fresh state this long: torque to zero, and on a clean link enable dropped "
                             "(default 0.1 s)")
    master.add_argument("--state-timeout-max-s", type=float, default=None, metavar="S",
                        help="the longest a jittery link may lengthen the timeout that drops enable: twice the "
                             "longest gap between states it allowed, or three times the path's round trip (the "
                             "least of the last 5 s); never while the link is silent (default 1.5 s; at least "
                             "--state-timeout-s)")
    master.add_argument("--stats-window-s", type=float, default=5.0, metavar="S",
                        help="the window of the round-trip and one-way statistics in --stats and the latency "
                             "reports, the newest S seconds (default 5; 0.5 to 60)")
    master.add_argument("--record", type=Path, metavar="DIR", help="write timeline.csv and master.json into DIR")
    add_plant_flag(master, "the scripted operator: the sizes of the objects it sees")
    pol = master.add_argument_group("latency policy (by the measured round trip; master/latency_policy.py)")
    pol.add_argument("--rtt-warn-ms", type=float, default=100.0, metavar="MS", help="warn above (default 100)")
    pol.add_argument("--rtt-guard-ms", type=float, default=150.0, metavar="MS",
                     help="ask for the slave's grasp guard above, whatever the control (default 150)")
    pol.add_argument("--rtt-degrade-ms", type=float, default=200.0, metavar="MS",
                     help="scale sticks and torque by --degrade-scale above (default 200)")
    pol.add_argument("--rtt-stop-ms", type=float, default=250.0, metavar="MS",
                     help="drop enable above (default 250; keep it at the slave's --rtt-budget-ms)")
    pol.add_argument("--degrade-scale", type=float, default=0.5, help="the degrade level's scale (default 0.5)")
    pol.add_argument("--rtt-trend-s", type=float, default=0.5, metavar="S",
                     help="decide on the RTT this far ahead, from its rise over the last 2 s (default 0.5; 0: "
                          "the measured RTT alone)")
    master.add_argument("--exit-when-done", action="store_true",
                        help="exit when the operator is done (the scenario ends, or stdin closes / 'quit')")
    master.add_argument("--duration-s", type=float, metavar="S", help="stop after S seconds")
    master.add_argument("--repeat", action="store_true",
                        help="the scripted operator plays the scenario over and over, a pause of 1 to 10 s between "
                             "runs, until --duration-s or a signal (teleforce soak)")
    master.add_argument("--seed", type=int, default=0, help="the scripted operator's pauses (default 0)")
    master.add_argument("--stats", type=Path, metavar="FILE", help="write the final statistics as JSON on exit")
    add_zenoh_flags(master, listens=False, host_config=False)


def cmd_router(args: argparse.Namespace) -> int:
    from common.transport import open_session

    setup_logging(args, "router")
    args.mode = "router"
    cfg = zenoh_config(args, listens=True)
    stop = stop_on_signals()
    with open_session(cfg):
        logging.getLogger("teleforce.router").info("Zenoh router listening on %s", ", ".join(cfg.listen))
        stop.wait()
    return 0


def add_router_parser(sub) -> None:
    router = command(
        sub, "router", cmd_router, help="a Zenoh router (for tests and small sites; use zenohd in production)",
        description="A Zenoh router in a Python session (router mode, no plugins), for tests and small sites. "
                    "Across sites, run master and slave in client mode (--mode client --connect tcp/ROUTER:7447): "
                    "two peers that reach each other only through a router exchange nothing. In production use "
                    "Eclipse's zenohd router from its own packages.")
    add_zenoh_flags(router, listens=True)
