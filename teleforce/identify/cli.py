"""``teleforce identify`` and ``teleforce plant show``: the simulated machine from measurements."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common.config import ConfigError
from teleforce.flags import add_out_dir, command


def add_plant_flag(p: argparse.ArgumentParser, what: str = "the simulated machine") -> None:
    """The one ``--plant FILE`` option every command that builds a simulated machine takes."""
    p.add_argument("--plant", type=Path, metavar="FILE",
                   help=f"plant file (TOML) for {what}; default: the paper's machine as identified "
                        "(`teleforce plant show` prints it)")


def add_scenario_flag(p: argparse.ArgumentParser) -> None:
    """``--grasp-stick Y``: the scenario's operator parameter (``master.scenario.ScenarioConfig``)."""
    from master.scenario import ScenarioConfig

    s = ScenarioConfig()
    p.add_argument("--grasp-stick", type=float, metavar="Y",
                   help="the operator's stick level while closing on an object until felt (C1-C3) and in each "
                        "squeeze of C4, the same under every control (default: each run's own, found by the paper "
                        f"machine's identification: {s.grasp_stick} conventional, {s.improved_grasp_stick} improved)")


def scenario_config(args: argparse.Namespace):
    from master.scenario import ScenarioConfig

    return ScenarioConfig() if args.grasp_stick is None else ScenarioConfig.one_operator(args.grasp_stick)


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected one or more parameter paths, comma-separated")
    return names


def _values(text: str) -> dict[str, float]:
    values = {}
    for item in _names(text):
        name, _, value = (part.strip() for part in item.partition("="))
        try:
            if not name:
                raise ValueError
            values[name] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected NAME=VALUE,..., got {item!r}") from None
    return values


def _cmd_plant_show(args: argparse.Namespace) -> int:
    from slave.sim.plant import PAPER_PLANT, dumps_plant, load_plant

    path = args.plant or PAPER_PLANT
    plant = load_plant(path)
    sys.stdout.write(path.read_text() if args.plant is None else dumps_plant(plant))
    return 0


def _progress(line: str) -> None:
    print(f"\ridentify: {line}"[:160].ljust(160), end="", file=sys.stderr, flush=True)


TARGET_STARTS = 64


def _cmd_identify(args: argparse.Namespace) -> int:
    from teleforce.identify import run

    if args.targets is None and not args.recordings:
        raise ConfigError("identify needs --targets FILE or --from RUN.mcap (one or more)")
    if args.targets is not None and args.recordings:
        raise ConfigError("identify takes --targets or --from, not both")
    if args.targets is not None:
        default_starts = 0 if args.start or args.start_values else TARGET_STARTS
        report = run.from_targets(args.targets, args.out, args.plant, args.free, args.workers, args.max_iterations,
                                  _progress, default_starts if args.starts is None else args.starts,
                                  args.start, args.start_values)
    else:
        if args.start or args.start_values:
            raise ConfigError("--start and --start-at refine a --targets identification; --from starts from --plant")
        report = run.from_recordings(args.recordings, args.out, args.plant, args.free, args.workers,
                                     args.max_iterations, _progress, args.starts or 0)
    print(file=sys.stderr)
    for p in report["parameters"]:
        sigma = "∞" if p["sigma_rel"] is None else f"{100 * p['sigma_rel']:.1f} %"
        print(f"  {p['name']:34} {p['prior']:12.5g} -> {p['value']:12.5g}  σ {sigma:>8}  "
              + ("determined" if p["determined"] else f"NOT determined: {p['why']}"))
    bad = [r for r in report["residuals"] if r.get("within") is False]
    print(f"cost {report['cost']['prior']:.4g} -> {report['cost']['fit']:.4g} in {report['simulations']} simulations, "
          f"{report['wall_time_s']} s; {len(bad)} residual(s) outside tolerance")
    print(f"wrote {args.out}/plant.toml, report.md, report.json and fit.png")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    plant = sub.add_parser("plant", help="plant files: the simulated machine as data",
                           description="Plant files (TOML) hold every physical parameter of the simulated machine.")
    plant_sub = plant.add_subparsers(dest="plant_command", metavar="ACTION", required=True)
    show = command(plant_sub, "show", _cmd_plant_show, help="print the default plant (or check and print FILE)",
                                description="Print the default plant file, the paper's machine as identified "
                                            "from the paper's figures of both runs; with --plant FILE, load "
                                            "and validate FILE and print it in full (slave/sim/textbook.toml is the "
                                            "first wave's machine).")
    show.add_argument("--plant", type=Path, metavar="FILE", help="a plant file to validate and print in full")

    ident = command(
        sub, "identify", _cmd_identify,
        help="fit the simulated machine to reported figures or to a machine's recordings",
        description="System identification by bounded least squares (scipy.optimize.least_squares). "
                    "--targets FILE matches reported figures (such as the paper's, "
                    "teleforce/identify/paper-targets.toml) by re-running the paper's scenario in simulated "
                    "time; --from RUN.mcap matches a recording (`teleforce record`, or a demo's run.mcap) by "
                    "replaying its valve commands into the simulated machine and comparing strokes and driving "
                    "forces (output error). Writes DIR/plant.toml, DIR/report.md and report.json (each "
                    "parameter's value, bounds, uncertainty from the Jacobian and whether the data determine "
                    "it; the residuals) and DIR/fit.png (measured against simulated).")
    src = ident.add_argument_group("data (one of)")
    src.add_argument("--targets", type=Path, metavar="FILE", help="reported figures to match (TOML)")
    src.add_argument("--from", dest="recordings", type=Path, action="append", metavar="RUN.mcap",
                     help="a recording to match (repeatable)")
    add_out_dir(ident)
    ident.add_argument("--plant", type=Path, metavar="FILE",
                       help="the prior plant (default: slave/sim/paper-prior.toml for --targets, the default plant "
                            "for --from)")
    ident.add_argument("--free", type=_names, metavar="NAME,...",
                       help="parameters to fit, as paths into the plant (foam.e_pa, glove.valve_k, glove.friction "
                            "scales the whole curve), scenario.grasp_stick, scenario.improved_grasp_stick, law.k_p "
                            "or servo.integral_limit (the slave servo's authority against a load); the rest stay at "
                            "the prior (default: the targets file's list, or for --from glove.valve_k,glove.friction)")
    ident.add_argument("--workers", type=int, metavar="N", help="parallel simulations (default: one per core)")
    ident.add_argument("--max-iterations", type=int, default=40, metavar="N",
                       help="most residual evaluations per pass of the optimiser (two passes; default 40)")
    ident.add_argument("--starts", type=int, metavar="N",
                       help="also try N spread start points (factors 1/5 to 5 of the priors) and descend from the "
                            f"best: reported figures are a staircase with local minima (default {TARGET_STARTS} for "
                            "--targets from the prior, 0 with --start or --start-at and for --from)")
    ident.add_argument("--start", type=Path, metavar="DIR",
                       help="with --targets: descend from an earlier identification's result (DIR as `identify` "
                            "wrote it: its plant, operator sticks, K_p and servo) instead of the prior")
    ident.add_argument("--start-at", dest="start_values", type=_values, metavar="NAME=VALUE,...",
                       help="with --targets: start these parameters at VALUE instead of the prior (or --start), "
                            "such as servo.integral_limit=0.3 for a parameter on a flat tread")
