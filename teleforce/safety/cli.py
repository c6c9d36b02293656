"""``teleforce safety-report``: the traceability table, regenerated from this machine's evidence."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from teleforce.flags import add_out_dir, command


def add_parsers(sub) -> None:
    p = command(
        sub, "safety-report", _cmd, help="run the safety evidence and write the traceability table",
        description="Run the checks that produce the safety case's figures — the fault campaign (root: network "
                    "namespaces) at --trials per kind, the tests the table names, the paper's experiment and a "
                    "short simulated latency sweep — and write DIR/safety.md and DIR/safety.json: every safety "
                    "function with its tests' outcomes and this run's figures, marked implemented only when both "
                    "are there. About 15 minutes at --trials 3 here.")
    add_out_dir(p, "out/safety")
    p.add_argument("--trials", type=int, default=3, metavar="N",
                   help="fault-campaign trials per kind, and simulated latency trials (default 3)")
    p.add_argument("--docs", type=Path, metavar="FILE",
                   help="also put the table into FILE between its safety-report markers (docs/safety.md)")


def _cmd(args: argparse.Namespace) -> int:
    from teleforce.safety.report import run

    if args.trials < 1:
        print("teleforce safety-report: --trials must be at least 1", file=sys.stderr)
        return 2
    body = run(args.out, args.trials, args.docs, progress=lambda s: print(s, flush=True))
    print(f"{body['implemented']} of {body['of']} safety functions implemented with a passing test and a measured "
          f"figure ({body['wall_time_s']} s); wrote {args.out}/safety.md and safety.json")
    return 0 if body["implemented"] == body["of"] else 1
