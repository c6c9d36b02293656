"""``teleforce soak``: a whole shift's run, continuously, with faults if asked."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from teleforce.flags import add_out_dir, add_profile_flag, command


def add_parsers(sub) -> None:
    p = command(
        sub, "soak", _cmd, help="run the whole system continuously (a shift), with random faults if asked",
        description="The simulated machine, slave, master, recorder and display run as their own processes on "
                    "loopback, never restarted, while the master's simulated operator plays the paper's scenario "
                    "over and over (a pause of 1 to 10 s between runs). Every 5 s each process's resident "
                    "memory, open file descriptors and CPU time are read from /proc. With --chaos, faults that "
                    "leave the processes alive (master or slave frozen 0.3 s, sensors or valve drivers silent "
                    "0.3 s) are injected at random times, about one a minute; the operator re-enables at centre "
                    "after each stop. Writes DIR/soak.json (at its top: unrecovered_trips, unlatched_trips, "
                    "missing_states) and DIR/soak.md with plots; exits 1 when a bound is missed: a trip "
                    "unrecovered or unlatched, a state missing from the recording, memory growing more than "
                    "2 MB/h after warm-up, open file descriptors not flat, the RTT p99 of a window above 1.5x "
                    "the first window's.")
    p.add_argument("--duration", metavar="D", help="how long: seconds, or 90s, 3m, 2h (required unless --reread)")
    add_out_dir(p, "out/soak")
    p.add_argument("--chaos", action="store_true", help="inject faults at random times")
    p.add_argument("--chaos-every-s", type=float, default=60.0, metavar="S",
                   help="mean time between faults (default 60 s, at least 10 s apart)")
    p.add_argument("--seed", type=int, default=0, help="fault times and kinds, the operator's pauses (default 0)")
    p.add_argument("--warmup-s", type=float, default=None, metavar="S",
                   help="memory growth is measured after this (default a tenth of the run, at most 10 min)")
    p.add_argument("--window-s", type=float, default=600.0, metavar="S",
                   help="RTT percentiles per window of this length (default 600; at most a third of the run)")
    p.add_argument("--split-mb", type=float, default=100.0, metavar="MB",
                   help="the recording rotates at this many megabytes of messages (default 100)")
    p.add_argument("--kill-recorder-at-s", type=float, metavar="S",
                   help="SIGKILL the recorder at S seconds: the machine's loops must keep their rate, the soak "
                        "reports when it saw the recorder's liveliness go, and the files so far must read")
    p.add_argument("--reread", type=Path, metavar="DIR",
                   help="run no soak: recompute DIR/soak.json's RTT windows from DIR's recording (every round "
                        "trip the master measured), rewrite soak.md and check the bounds again (a soak written "
                        "by a version that judged each window by its largest 5 s p99)")
    p.add_argument("--port", type=int, default=7457, help="the slave's Zenoh port on 127.0.0.1 (default 7457)")
    p.add_argument("--can-port", type=int, default=43131, help="the CAN bus's udp_multicast port (default 43131)")
    p.add_argument("--http-port", type=int, default=8091, help="the display's port (default 8091)")
    add_profile_flag(p)


def _cmd(args: argparse.Namespace) -> int:
    from common.keys import Keys
    from teleforce.launch import sigterm_interrupts
    from teleforce.soak.report import reread, summarise
    from teleforce.soak.run import SoakConfig, parse_duration, run_soak

    if args.reread is not None:
        keys = Keys()
        try:
            summary = reread(args.reread, keys.state, keys.reaction, keys.event)
        except (OSError, ValueError, KeyError) as exc:
            print(f"teleforce soak --reread: {exc}", file=sys.stderr)
            return 2
        return _verdict(summary, args.reread)
    if args.duration is None:
        print("teleforce soak: --duration is required (or --reread DIR)", file=sys.stderr)
        return 2
    try:
        duration_s = parse_duration(args.duration)
    except ValueError as exc:
        print(f"teleforce soak: {exc}", file=sys.stderr)
        return 2
    if args.chaos_every_s < 10.0:
        print("teleforce soak: --chaos-every-s must be at least 10", file=sys.stderr)
        return 2
    warmup = args.warmup_s if args.warmup_s is not None else min(600.0, duration_s / 10.0)
    cfg = SoakConfig(duration_s, args.chaos, args.seed, chaos_every_s=args.chaos_every_s, warmup_s=warmup,
                     window_s=args.window_s, port=args.port, can_port=args.can_port, http_port=args.http_port,
                     split_mb=args.split_mb, kill_recorder_at_s=args.kill_recorder_at_s,
                     profile=str(args.profile or ""))
    if cfg.profile:
        from slave.devices import devices_for

        devices_for(cfg.profile)  # a bad profile stops here, before any process starts
    sigterm_interrupts()
    raw = run_soak(args.out, cfg, progress=_progress)
    sys.stderr.write("\n")
    keys = Keys(cfg.machine)
    return _verdict(summarise(raw, args.out, keys.state, keys.reaction), args.out)


def _verdict(summary: dict, out) -> int:
    from teleforce.soak.report import checks_failed

    bad = checks_failed(summary)
    print(f"soak {summary['duration_s']:.0f} s: {len(summary['trips'])} trip(s), unrecovered "
          f"{summary['unrecovered_trips']}, unlatched {summary['unlatched_trips']}, missing states "
          f"{summary['missing_states']}; RTT p99 per window up to {summary['rtt_p99_worst_over_first']}x the "
          f"first's; wrote {out}/soak.json and soak.md")
    for line in bad:
        print(f"  bound missed: {line}")
    return 1 if bad else 0


_last = [0.0]


def _progress(now_s: float, total_s: float, watch, injections) -> None:
    if now_s - _last[0] < 1.0:
        return
    _last[0] = now_s
    with watch.lock:
        rtt = watch.rtt[-1] if watch.rtt else None
        stops = sum(1 for _, kind, _ in watch.events if kind == "stopped")
        seen = watch.states_seen
    rtt_text = f"RTT p50 {rtt[1]:.2f} p99 {rtt[2]:.2f} ms" if rtt else "RTT -"
    sys.stderr.write(f"\rsoak {now_s:7.0f} / {total_s:.0f} s | {rtt_text} | states {seen} | "
                     f"faults {len(injections)} | stop events {stops}   ")
    sys.stderr.flush()
