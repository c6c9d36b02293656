"""The command line of the experiments and calibrations: ``teleforce experiment`` (paper,
latency, work) and ``teleforce calibrate`` (f-pre, perception)."""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

from common.config import ConfigError, dump_toml, from_mapping, load_toml, to_mapping
from common.law_config import ControlLawConfig
from master.controls import CONTROL_HELP, CONTROLS
from teleforce.configs import law_config
from teleforce.flags import add_out_dir, command
from teleforce.identify.cli import add_plant_flag, add_scenario_flag, scenario_config


def cmd_experiment_paper(args: argparse.Namespace) -> int:
    from teleforce.experiments.paper import run

    law = law_config(args.config)
    controls = ["conventional", "improved"] if args.control == "both" else [args.control]
    summary = run(args.out, controls, law, seed=args.seed, plot=not args.no_plots, plant=plant_of(args),
                  scenario=scenario_config(args))
    print(f"wrote {args.out}/timeline.csv, summary.json" + ("" if args.no_plots else " and figures"))
    print(f"{'control':13} {'object':14} {'felt at t_s':>11} {'closing m':>10} {'D':>6} {'f_s kN':>7} "
          f"{'k_tm':>4}  class")
    for control in controls:
        for obj in ("concrete", "tyre", "foam", "foam_stepwise"):
            entry = summary[control][obj]
            felt = entry["felt_at"]
            if felt is None:
                cols = f"{'not felt':>11} {'':>10} {'':>6} {'':>7}"
            else:
                cols = (f"{felt['t_s']:11.2f} {felt['compression_m']:10.4f} {felt['D']:6.3f} "
                        f"{felt['f_s_n'] / 1e3:7.2f}")
            print(f"{control:13} {obj:14} {cols} {entry['k_tm']:4d}  {entry['class']}")
    print(f"simulated {summary['sim_time_s']:.1f} s in {summary['wall_time_s']:.2f} s of wall time "
          f"({summary['sim_time_s'] / max(summary['wall_time_s'], 1e-9):.0f}x real time)")
    return 0


def plant_of(args: argparse.Namespace):
    from slave.sim.plant import plant_or_default

    return plant_or_default(args.plant)


def _floats(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError("expected one or more numbers >= 0")
    return values


DEFAULT_DELAYS_MS = [0.0, 50.0, 100.0, 150.0, 200.0, 250.0, 300.0]


def cmd_experiment_latency(args: argparse.Namespace) -> int:
    known = tuple(CONTROLS)
    unknown = [c for c in args.control if c not in known]
    if unknown or not args.control:
        raise ConfigError(f"--control: unknown control(s) {', '.join(unknown) or '(none given)'}; "
                          f"known: {', '.join(known)}")
    if args.profile:
        given = [flag for flag, value in (("--delays", args.delays), ("--jitter-ms", args.jitter_ms),
                                          ("--loss", args.loss), ("--jitter-shape", args.jitter_shape),
                                          ("--loss-burst", args.loss_burst)) if value is not None]
        if given:
            raise ConfigError(f"--profile gives the link's delay, jitter and loss: {', '.join(given)} cannot be "
                              "given with it")
    if args.live:
        from teleforce.experiments.latency_live import run_live_sweep

        if args.link == "datagram" or args.cmd_timeout_max_s is not None:
            raise ConfigError("--live runs TCP through the relay against the slave as deployed: --link datagram "
                              "and --cmd-timeout-max-s are for --simulated")
        results = run_live_sweep(args.out, args.delays or DEFAULT_DELAYS_MS, args.control, args.trials,
                                 args.jitter_ms or 0.0, args.loss or 0.0,
                                 law_config(args.config), config=args.config, duration_s=args.live_duration_s,
                                 rtt_budget_ms=args.rtt_budget_ms, profiles=args.profile,
                                 jitter_shape=args.jitter_shape or "gaussian", loss_burst=args.loss_burst or 1.0)
        print(f"wrote {args.out}/results.csv, report.md and plots ({len(results)} live runs)")
        return 0
    from common.link_timeout import LinkTimeoutConfig
    from teleforce.experiments.latency import run_sweep
    from teleforce.experiments.links import LinkModel

    base = LinkTimeoutConfig()
    timeout = LinkTimeoutConfig(max_s=base.max_s if args.cmd_timeout_max_s is None else args.cmd_timeout_max_s)
    model = LinkModel(args.link or "stream", args.jitter_shape or "gaussian", args.loss_burst or 1.0)
    results = run_sweep(args.out, args.delays or DEFAULT_DELAYS_MS, args.control, args.trials, args.jitter_ms or 0.0,
                        args.loss or 0.0, law_config(args.config), rtt_budget_ms=args.rtt_budget_ms,
                        plant=plant_of(args), scenario=scenario_config(args), model=model, profiles=args.profile,
                        cmd_timeout=timeout)
    print(f"wrote {args.out}/results.csv, report.md and plots ({len(results)} runs)")
    return 0


def cmd_experiment_work(args: argparse.Namespace) -> int:
    from teleforce.experiments.work import AXES_CONFIG, run_work, write_work

    config = args.config or AXES_CONFIG
    rows, summary = run_work(law_config(config), plant=plant_of(args), seed=args.seed)
    write_work(args.out, rows, summary, plots=not args.no_plots)
    print(f"wrote {args.out}/summary.json, timeline.csv" + ("" if args.no_plots else " and work.png")
          + f" (law: {config})")
    print_work(summary)
    return 0


def print_work(summary: dict) -> None:
    print("free motion, largest T: " + ", ".join(f"{a} {t:g}" for a, t in summary["free_motion_max_T"].items()))
    for c in summary["contacts"]:
        print(f"{c['name']:7} {c['axis']:6} {'felt' if c['felt'] else 'NOT felt':9} |T_r| peak {c['t_r_peak']:.3f}, "
              f"f_s rose {c['f_s_rise_n'] / 1e3:.2f} kN")


def cmd_calibrate_f_pre(args: argparse.Namespace) -> int:
    from common.axes import AXES
    from teleforce.experiments.calibrate import calibrate
    from teleforce.experiments.calibrate_axes import calibrate_axis

    law = law_config(args.config)
    plant = plant_of(args)
    data = load_toml(args.out) if args.out.exists() else {}
    law_table = data.setdefault("law", {})

    def fmt(c: tuple[float, float, float]) -> str:
        return f"({c[0] / 1e3:8.2f}·ẏ² + {c[1] / 1e3:6.2f}·ẏ + {c[2] / 1e3:6.3f}) kN"

    for name in AXES if args.axis == "all" else (args.axis,):
        if name == "glove":
            result = calibrate(law, seed=args.seed, offset_step_n=args.offset_step_n, plant=plant)
            law_table["f_pre"] = to_mapping(result.curve)
            rms = f"{result.rms_residual_n[0]:.0f} N (expand), {result.rms_residual_n[1]:.0f} N (contract)"
            written = "[law.f_pre]"
        else:
            result = calibrate_axis(AXES.index(name), law, plant, gravity=args.gravity, seed=args.seed)
            law_table[name] = to_mapping(result.law)
            law_table["linkage"] = to_mapping(result.linkage)
            rms = f"{result.rms_residual_n:.0f} N"
            written = f"[law.{name}]" + (f", gravity {result.law.gravity}: q_boom {result.law.q_boom_kgm:.1f}, "
                                         f"q_arm {result.law.q_arm_kgm:.1f} kg·m" if name in ("boom", "arm") else "")
        print(f"{name}: {result.samples} free-motion samples; fit RMS residual {rms}")
        print(f"  fit      ẏ ≥ 0: {fmt(result.fitted.expand_n)}   ẏ < 0: {fmt(result.fitted.contract_n)}")
        print(f"  f_pre    ẏ ≥ 0: {fmt(result.curve.expand_n)}   ẏ < 0: {fmt(result.curve.contract_n)}")
        print(f"  free-motion cycles with T > 0 per offset step: {', '.join(map(str, result.trips_per_iteration))}"
              f"; {written}")
    from_mapping(ControlLawConfig, law_table, "law")  # what we write must load back
    args.out.parent.mkdir(parents=True, exist_ok=True)
    header = "# f_pre written by `teleforce calibrate f-pre` (free grasping experiment)\n"
    if args.out.exists():  # an existing file's opening comment says what it is for: keep it
        lines = args.out.read_text().splitlines(keepends=True)
        kept = "".join(itertools.takewhile(lambda line: line.startswith("#"), lines))
        header = kept or header
    args.out.write_text(header + dump_toml(data))
    print(f"wrote {args.out}; use it with --config {args.out}")
    return 0


def cmd_calibrate_perception(args: argparse.Namespace) -> int:
    from master.perception import PerceptionConfig, SimulatedFeeler, calibrate_simulated

    cfg = PerceptionConfig(step=args.step, step_s=args.step_s, runs=args.runs)
    if args.simulated:
        stairs = calibrate_simulated(cfg, SimulatedFeeler(threshold=args.operator_threshold, seed=args.seed))
    else:
        import time

        from master.joystick_sdl import SdlJoystick
        from master.operator import LinkStatus
        from master.perception import calibrate_device
        from teleforce.configs import joystick_config

        try:
            stick = SdlJoystick(joystick_config(args.config, args.joystick_index))
        except RuntimeError as exc:
            print(f"teleforce calibrate perception: {exc} (or use --simulated)", file=sys.stderr)
            return 2
        print(f"{stick.name}: move the sticks; press button {args.button} the moment you feel the push "
              f"(axis {args.axis}, {cfg.runs} runs)", flush=True)
        live = LinkStatus("", False, "ok", False, "running", ())
        stairs = calibrate_device(cfg, stick, args.axis, args.button, time.monotonic, time.sleep, live)
        stick.close()
    t_s = round(stairs.t_s, 4)
    print(f"readings: {', '.join(f'{r:.2f}' for r in stairs.readings)}; mean T_s = {t_s:.4f} "
          f"(the simulated operator's threshold: {args.operator_threshold:g}, step {cfg.step:g})")
    if args.out is not None:
        data = load_toml(args.out) if args.out.exists() else {}
        data.setdefault("law", {})["t_s"] = t_s
        from_mapping(ControlLawConfig, data["law"], "law")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("# t_s written by `teleforce calibrate perception`\n" + dump_toml(data))
        print(f"wrote {args.out} ([law] t_s)")
    return 0


def add_parsers(sub) -> None:
    exp = sub.add_parser("experiment", help="run experiments on the simulated machine",
                         description="Experiments on the simulated machine, in simulated time.")
    exp_sub = exp.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    paper = command(
        exp_sub, "paper", cmd_experiment_paper, help="re-run the paper's grasping experiment (concrete, tyre, foam)",
        description="Re-run the paper's experiment on the simulated machine: free motion (A), closing "
                    "(B), grasping concrete, tyre and foam until the reaction is felt (C1-C3), a "
                    "stepwise squeeze of the foam (C4), release (D), under conventional and/or improved "
                    "control, with a simulated operator who feels |T_r| >= T_s. Writes timeline.csv "
                    "(one row per control cycle), summary.json (when each grasp was felt, k_tm, class), "
                    "fig-<control>.png laid out like the paper's Figs. 9 and 10 and, with both controls, "
                    "paper.md: every figure the paper reports beside this run's.")
    add_out_dir(paper)
    paper.add_argument("--control", choices=("conventional", "improved", "both"), default="both",
                       help="which control law to run (default: both)")
    paper.add_argument("--config", type=Path, metavar="FILE",
                       help="TOML file whose [law] table overrides the paper's parameters and readings "
                            "(for instance one written by `teleforce calibrate f-pre`, or noticeable_torque = "
                            "\"contact\")")
    paper.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    paper.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    add_plant_flag(paper)
    add_scenario_flag(paper)

    work = command(
        exp_sub, "work", cmd_experiment_work,
        help="the whole machine felt: free motion, the ground, the wall, lifting a block",
        description="A work scenario on the simulated machine, every axis under the reaction law: swing, "
                    "boom and arm swept through free space, the glove pressed into the ground, the swing "
                    "pushed against a wall, the boom lifting without a load and then with the concrete "
                    "block gripped. Writes summary.json (free_motion_max_T per axis; contacts, each with "
                    "felt, t_r_peak and f_s_rise_n), timeline.csv and work.png.")
    add_out_dir(work)
    work.add_argument("--config", type=Path, metavar="FILE",
                      help="TOML file with the [law] table and its [law.swing], [law.boom], [law.arm] tables "
                           "(default: teleforce/experiments/axes.toml, written by `teleforce calibrate f-pre "
                           "--axis` on the default plant)")
    work.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    work.add_argument("--no-plots", action="store_true", help="skip the PNG figure")
    add_plant_flag(work)

    lat = command(
        exp_sub, "latency", cmd_experiment_latency,
        help="sweep network delay, jitter and loss; report what the operator feels",
        description="Run the paper's scenario with the operator's hand-stick model under added network "
                    "delay (round trip, split between the directions), jitter and loss, for each control "
                    "and trial. --simulated (default) models the network inside one process in simulated "
                    "time: fast and seeded. --live runs the real processes on two network-namespace hosts "
                    "with `teleforce relay` in the Zenoh link, in real time (about a minute per condition; "
                    "root). Writes results.csv, report.md and plots.")
    add_out_dir(lat)
    lat.add_argument("--delays", type=_floats, metavar="MS,MS,...",
                     help="added round-trip delays in ms (default 0,50,...,300)")
    lat.add_argument("--jitter-ms", type=float, help="jitter, σ per direction, ms (default 0)")
    lat.add_argument("--loss", type=float, help="message loss per direction, %% (default 0)")
    lat.add_argument("--profile", type=lambda t: [p for p in t.split(",") if p], metavar="LIST",
                     help="link profiles in place of --delays, --jitter-ms and --loss, comma-separated: "
                          "names of the shipped ones (lab, 4g, 5g, starlink, geo; teleforce/lab/profiles, each "
                          "citing its sources) or schedule files")
    lat.add_argument("--link", choices=("datagram", "stream"),
                     help="--simulated: how the link carries messages: stream (default; TCP or QUIC, as Zenoh's "
                          "links here are: in order, a lost message resent about a round trip later, head-of-line "
                          "blocking) or datagram (each on its own, jitter may reorder them). --live is TCP "
                          "through the relay: stream")
    lat.add_argument("--jitter-shape", choices=("gaussian", "gamma"),
                     help="the extra delay's distribution: gaussian (default; clipped at -2 sigma, "
                          "some messages early) or gamma (shape 2, never early: a queue's delay)")
    lat.add_argument("--loss-burst", type=float, metavar="N",
                     help="mean length of a loss burst in messages (Gilbert model; default 1: "
                          "independent losses)")
    lat.add_argument("--cmd-timeout-max-s", type=float, metavar="S",
                     help="--simulated: the longest a jittery link may lengthen the slave's command timeout "
                          "to (default 1 s; 0.1: the fixed timeout); the blind run at full speed stays 0.5 s")
    lat.add_argument("--control", type=lambda t: [c for c in t.split(",") if c], default=["conventional", "improved"],
                     metavar="LIST", help=f"controls, comma-separated, of {', '.join(CONTROLS)} ({CONTROL_HELP}; "
                                          "default conventional,improved)")
    lat.add_argument("--trials", type=int, default=1, help="trials per condition (default 1)")
    lat.add_argument("--rtt-budget-ms", type=float, default=250.0, help="the slave's RTT stop budget (default 250)")
    lat.add_argument("--config", type=Path, metavar="FILE", help="TOML file with a [law] table")
    add_plant_flag(lat)
    add_scenario_flag(lat)
    mode = lat.add_mutually_exclusive_group()
    mode.add_argument("--simulated", action="store_true", help="simulated time, one process (default)")
    mode.add_argument("--live", action="store_true", help="real processes through the relay, in real time (root)")
    lat.add_argument("--live-duration-s", type=float, metavar="S",
                     help="--live: stop each condition after S seconds (default: the whole scenario)")

    cal = sub.add_parser("calibrate", help="calibrations from the paper",
                         description="Calibrations from the paper.")
    cal_sub = cal.add_subparsers(dest="calibration", metavar="CALIBRATION", required=True)
    fpre = command(
        cal_sub, "f-pre", cmd_calibrate_f_pre, help="fit the free-motion threshold f_pre on the simulated machine",
        description="The paper's free grasping experiment on the simulated machine: an axis is "
                    "driven through free space at many velocities and poses, a quadratic is fitted per "
                    "direction, and its offset raised until T stays 0 over free motion. The glove's "
                    "coefficients go to FILE's [law.f_pre] table. Swing, boom and arm are swept in five "
                    "poses of the others at eleven speeds each way; for boom and arm the fit also finds "
                    "the linkage's mass moments, so gravity (which depends on the pose) comes off f_s "
                    "(--gravity compensated), and each axis's law goes to [law.<axis>] with the "
                    "geometry in [law.linkage]. Other keys of an existing FILE are kept.")
    fpre.add_argument("--axis", choices=("glove", "swing", "boom", "arm", "all"), default="glove",
                      help="the axis to calibrate (default glove; all: the four in turn)")
    fpre.add_argument("--gravity", choices=("compensated", "pose", "none"), default="compensated",
                      help="boom and arm: take the fitted gravity off f_s (default); pose: leave f_s as "
                           "measured and add the pose's fitted gravity to the threshold; none: fit f_pre to "
                           "f_s as measured over every pose")
    fpre.add_argument("--out", type=Path, required=True, metavar="FILE", help="TOML config to write or update")
    fpre.add_argument("--config", type=Path, metavar="FILE", help="TOML file with a [law] table to start from")
    fpre.add_argument("--offset-step-n", type=float, default=20.0, metavar="N",
                      help="glove: offset raised per step, in N (default 20); swing, boom and arm are "
                           "raised at once past the largest excess seen, plus 100 N")
    fpre.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    add_plant_flag(fpre)

    perc = command(
        cal_sub, "perception", cmd_calibrate_perception,
        help="measure the noticeable torque T_s (the paper's staircase, five runs)",
        description="The paper's measurement of the noticeable torque: the torque on one axis rises in small "
                    "fixed steps while the operator moves the sticks; the operator presses a button when they "
                    "feel it; five runs; the mean is T_s, written to FILE's [law] table. Without --simulated it runs "
                    "on a force-feedback stick through SDL2; --simulated runs it against the simulated operator "
                    "(a threshold and a reaction time).")
    perc.add_argument("--simulated", action="store_true", help="against the simulated operator")
    perc.add_argument("--out", type=Path, metavar="FILE", help="TOML config to write t_s into (other keys kept)")
    perc.add_argument("--step", type=float, default=0.01, help="torque step, units of τ_0r (default 0.01)")
    perc.add_argument("--step-s", type=float, default=0.5, help="seconds per step (default 0.5)")
    perc.add_argument("--runs", type=int, default=5, help="runs (default 5)")
    perc.add_argument("--operator-threshold", type=float, default=0.17,
                      help="--simulated: the simulated operator's perception threshold (default 0.17)")
    perc.add_argument("--seed", type=int, default=0, help="--simulated: reaction-time seed")
    perc.add_argument("--config", type=Path, metavar="FILE", help="station config with the [joystick] mapping")
    perc.add_argument("--joystick-index", type=int, metavar="N", help="SDL device index of the stick")
    perc.add_argument("--axis", type=int, default=0, help="cylinder axis whose stick pushes (0 = glove)")
    perc.add_argument("--button", type=int, default=2, help="the button the operator presses when felt (default 2)")
