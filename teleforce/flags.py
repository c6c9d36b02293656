"""The command line's shared shapes: a subcommand bound to its function, and the output directory."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable


def command(sub, name: str, func: Callable[[argparse.Namespace], int], **kwargs) -> argparse.ArgumentParser:
    """The subcommand ``name`` of ``sub`` (help=, description= as argparse's), run as ``func(args)``."""
    parser = sub.add_parser(name, **kwargs)
    parser.set_defaults(func=func)
    return parser


def add_profile_flag(parser, group=None) -> None:
    """``--profile FILE``: the machine profile (``slave.profile``), for every command that runs a
    slave or a simulated machine."""
    from slave.profile import profile_names

    (group or parser).add_argument(
        "--profile", default=None, metavar="FILE",
        help="machine profile (TOML): which CAN devices the machine carries, which frame and signal each value "
             "comes from and each command goes to, and the bus; a file, or the name of a shipped one "
             f"({', '.join(profile_names())}; default teleforce, its own DBC)")


def add_out_dir(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--out DIR``: required without ``default``; created when missing."""
    if default is None:
        parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory (created)")
    else:
        parser.add_argument("--out", type=Path, default=Path(default), metavar="DIR",
                            help=f"output directory (default {default}; created)")
