"""``teleforce bringup``: the checklist a technician runs on a new machine (``teleforce.bringup.checks``),
with a prompt per step, and its report: ``bringup.md``, ``bringup.json`` and the profile with the
corrections found (``profile.toml``)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from common.config import dump_toml, to_mapping
from slave.profile import MachineProfile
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


def cmd_bringup(args: argparse.Namespace) -> int:
    from teleforce.bringup.checks import run_checklist
    from teleforce.bringup.link import MachineLink
    from teleforce.roles import can_config, machine_devices, setup_logging

    setup_logging(args, "bringup")
    devices = machine_devices(args)  # a bad profile stops here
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
    try:
        outcome = run_checklist(link, devices.profile, confirm, report)
    finally:
        link.close()
    write_report(args.out, outcome, source)
    print(f"wrote {args.out}/bringup.md, bringup.json and profile.toml"
          + (f" (corrected: {'; '.join(outcome.corrections)})" if outcome.corrections else ""))
    return 0 if outcome.passed else 1


def add_parser(sub) -> None:
    from teleforce.roles import add_can_flags

    p = command(sub, "bringup", cmd_bringup, help="the checklist from a new machine to a checked one (real iron)",
                description="Run with the machine's own CAN bus (the profile's, or the flags'), nobody near the "
                            "machine but the technician, who confirms each step: the bus up and error-free; every "
                            "device of the profile answering (frames seen, CANopen nodes heard and started); every "
                            "sensor plausible at rest; each axis jogged at a small opening and back, its stroke "
                            "moving the way the command says (a wrong sign is found and written as a correction) "
                            "and both its pressures responding; each valve driver's own command timeout seen to "
                            "act. Stops at the first failure with what to check. Writes DIR/bringup.md, "
                            "DIR/bringup.json and DIR/profile.toml (the profile, corrected); exits 1 when a step "
                            "failed.")
    p.add_argument("--yes", action="store_true", help="confirm every step without asking (tests, a rig)")
    add_out_dir(p, "out/bringup")
    p.add_argument("--log-level", default="WARNING", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_can_flags(p)
