"""``teleforce bringup``: the checklist a technician runs on a new machine (``teleforce.bringup.checks``),
with a prompt per step, and its report: ``bringup.md``, ``bringup.json``, the profile with the
corrections found (``profile.toml``) and the master's law with the thresholds fitted on the
machine (``law.toml``)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from common.axes import AXES
from common.config import dump_toml, from_mapping, load_toml, to_mapping
from common.law_config import ControlLawConfig
from common.rate import settle
from slave.profile import MachineProfile
from teleforce.experiments.calibrate_axes import SPEEDS
from teleforce.flags import add_out_dir, command


def _absolute(profile: MachineProfile) -> MachineProfile:
    """The profile with its files named absolutely, so that it loads from anywhere."""
    if profile.dbc is not None:
        profile = replace(profile, dbc=replace(profile.dbc, file=str(profile.file(profile.dbc.file))))
    if profile.canopen is not None:
        nodes = tuple(replace(n, eds=str(profile.file(n.eds))) for n in profile.canopen.nodes)
        profile = replace(profile, canopen=replace(profile.canopen, nodes=nodes))
    return replace(profile, path="")


def write_report(out: Path, outcome, source: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    steps = [{"step": s.name, "prompt": s.prompt, "passed": s.passed, "measured": s.measured, "check": s.check}
             for s in outcome.steps]
    (out / "bringup.json").write_text(json.dumps({"profile": source, "passed": outcome.passed,
                                                  "corrections": outcome.corrections, "steps": steps}, indent=2) + "\n")
    lines = [f"# Bring-up of {source}: {'passed' if outcome.passed else 'stopped at ' + outcome.steps[-1].name}", "",
             "| step | result | measured | what to check |", "|---|---|---|---|"]
    for s in steps:
        measured = "; ".join(f"{k} {v}" for k, v in s["measured"].items())
        lines.append(f"| {s['step']} | {'pass' if s['passed'] else 'FAIL'} | {measured} | {s['check']} |")
    if outcome.corrections:
        lines += ["", "Corrections written to `profile.toml`:", *[f"- {c}" for c in outcome.corrections]]
    (out / "bringup.md").write_text("\n".join(lines) + "\n")
    header = (f"# {source} as bring-up left it" + (": " + "; ".join(outcome.corrections) if outcome.corrections
                                                   else ", nothing corrected") + "\n")
    (out / "profile.toml").write_text(header + dump_toml(to_mapping(_absolute(outcome.profile))))


def write_law(path: Path, outcome, config: Path | None) -> None:
    """The master's config (``config``, or a bare ``[law]`` table) with the thresholds the bring-up
    fitted: the glove's ``[law.f_pre]``, the other axes' ``[law.AXIS]`` and the linkage they used."""
    data = load_toml(config) if config is not None else {}
    table = data.setdefault("law", {})
    for name in outcome.calibrated:
        if name == AXES[0]:
            table["f_pre"] = to_mapping(outcome.law.f_pre)
        else:
            table[name] = to_mapping(outcome.law.axis_law(AXES.index(name)))
            table["linkage"] = to_mapping(outcome.law.linkage)
    from_mapping(ControlLawConfig, table, "law")  # what we write must load back
    path.write_text(f"# {config or 'the default law'} with f_pre fitted by `teleforce bringup` on the machine "
                    f"({', '.join(outcome.calibrated)}); use it as the master's --config\n" + dump_toml(data))


def cmd_bringup(args: argparse.Namespace) -> int:
    from teleforce.bringup.checks import run_checklist
    from teleforce.bringup.link import MachineLink
    from teleforce.configs import law_config
    from teleforce.roles import can_config, machine_devices, setup_logging

    setup_logging(args, "bringup")
    devices = machine_devices(args)  # a bad profile stops here
    law = law_config(args.config)  # and a bad law file
    source = str(args.profile or "teleforce")

    def confirm(step) -> bool:
        if args.yes:
            print(f"{step.name}: {step.prompt}", flush=True)
            return True
        answer = input(f"{step.name}: {step.prompt}. Go on? [y/N] ").strip().lower()
        return answer in ("y", "yes")

    def report(step) -> None:
        print(f"  {'pass' if step.passed else 'FAIL'}: {step.measured}" + (f"\n  check: {step.check}" if step.check else ""),
              flush=True)

    link = MachineLink(devices, can_config(args, devices))
    # A sweep's recording, growing every cycle, can start a full collection mid-sweep (32-39 ms
    # here, against the valve drivers' 50 ms timeout): the start-up's objects are out of its reach.
    settle()
    try:
        outcome = run_checklist(link, devices.profile, confirm, report, law, tuple(args.f_pre), args.f_pre_speeds)
    finally:
        link.close()
    write_report(args.out, outcome, source)
    written = "bringup.md, bringup.json and profile.toml"
    if outcome.calibrated:
        write_law(args.out / "law.toml", outcome, args.config)
        written = "bringup.md, bringup.json, profile.toml and law.toml"
    print(f"wrote {args.out}/{written}"
          + (f" (corrected: {'; '.join(outcome.corrections)})" if outcome.corrections else ""))
    return 0 if outcome.passed else 1


def _axes(text: str) -> list[int]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if names == ["none"]:
        return []
    unknown = [n for n in names if n not in AXES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"expected axes of {', '.join(AXES)} (comma-separated) or none, got {text!r}")
    return [AXES.index(n) for n in AXES if n in names]


def _speeds(text: str) -> list[float]:
    try:
        values = sorted({float(t) for t in text.split(",") if t.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated stick commands, got {text!r}") from None
    if len(values) < 3 or not all(0.0 < v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError("expected at least 3 distinct stick commands, each 0 < speed <= 1 "
                                         "(a quadratic per direction needs three speeds)")
    return values


def add_parser(sub) -> None:
    from teleforce.roles import add_can_flags

    p = command(sub, "bringup", cmd_bringup, help="the checklist from a new machine to a checked one (real iron)",
                description="Run with the machine's own CAN bus (the profile's, or the flags'), nobody near the "
                            "machine but the technician, who confirms each step: the bus up and error-free; every "
                            "device of the profile answering (frames seen, CANopen nodes heard and started); every "
                            "sensor plausible at rest; each axis jogged at a small opening and back, its stroke "
                            "moving the way the command says (a wrong sign is found and written as a correction) "
                            "and both its pressures responding; each valve driver's own command timeout seen to "
                            "act; then the paper's free grasping experiment on each axis, its f_pre fitted on the "
                            "machine itself. Stops at the first failure with what to check. Writes DIR/bringup.md, "
                            "DIR/bringup.json, DIR/profile.toml (the profile, corrected) and DIR/law.toml (the "
                            "master's --config with the fitted thresholds); exits 1 when a step failed.")
    p.add_argument("--yes", action="store_true", help="confirm every step without asking (tests, a rig)")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="the master's config whose [law] the fitted thresholds go into (DIR/law.toml; FILE itself "
                        "is left as it is; default: the paper's law)")
    p.add_argument("--f-pre", type=_axes, default=list(range(len(AXES))), metavar="AXES",
                   help="the axes whose f_pre is fitted, comma-separated, or none (default: "
                        f"{','.join(AXES)})")
    p.add_argument("--f-pre-speeds", type=_speeds, default=list(SPEEDS), metavar="LIST",
                   help="the stick commands of the free grasping sweep, each way, through the slave's velocity "
                        "servo (1: its standard piston velocity), 0 < speed <= 1, at least 3 (default: "
                        f"{','.join(f'{s:g}' for s in SPEEDS)})")
    add_out_dir(p, "out/bringup")
    p.add_argument("--log-level", default="WARNING", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_can_flags(p)
