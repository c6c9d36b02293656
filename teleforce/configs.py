"""Host config files (TOML): one per host, passed with ``--config``.

``[law]`` overrides the paper's control-law parameters, ``[joystick]`` maps the station's stick,
and a table named after a command (``[slave]``, ``[master]``, ``[sim]``, ``[router]``,
``[display]``, ``[record]``) gives that command's options: its long option names with ``_`` for
``-`` (``can_interface = "socketcan"``, ``listen = ["tls/0.0.0.0:7447"]``). Flags on the command
line override the file. ``deploy/slave.toml`` and ``deploy/master.toml`` are examples.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from common.config import ConfigError, from_mapping, load_toml
from common.law_config import ControlLawConfig


def law_config(path: Path | None) -> ControlLawConfig:
    """The control law's config: the paper's defaults, overridden by a TOML file's [law] table."""
    if path is None:
        return ControlLawConfig()
    data = _host(path)
    return from_mapping(ControlLawConfig, data.get("law", {}), "law")


def _host(path: Path) -> dict:
    data = load_toml(path)
    unknown = sorted(set(data) - {"law", "joystick", *COMMAND_TABLES})
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {', '.join(unknown)}; a host config has [law], [joystick] "
                          f"and tables of command options: {', '.join(f'[{t}]' for t in COMMAND_TABLES)}")
    return data


COMMAND_TABLES = ("slave", "master", "sim", "router", "display", "record")


def apply_command_options(parser: argparse.ArgumentParser, path: Path, command: str) -> None:
    """Make the ``[command]`` table of ``path`` the defaults of ``parser`` (flags still win)."""
    table = _host(path).get(command, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{command}] must be a table")
    actions = {a.dest: a for a in parser._actions if a.option_strings and a.dest not in ("help", "config")}
    defaults = {}
    for key, value in table.items():
        action = actions.get(key)
        if action is None:
            raise ConfigError(f"{path}: [{command}] has no option {key!r}; options: {', '.join(sorted(actions))}")
        many = isinstance(action, argparse._AppendAction)
        values = value if many else [value]
        if many and not isinstance(value, list):
            raise ConfigError(f"{path}: [{command}] {key} must be a list")
        converted = []
        for v in values:
            if action.type is not None and isinstance(v, str):
                v = action.type(v)
            if action.choices is not None and v not in action.choices:
                raise ConfigError(f"{path}: [{command}] {key} = {v!r}: choose from {', '.join(map(str, action.choices))}")
            if isinstance(action, argparse._StoreTrueAction) and not isinstance(v, bool):
                raise ConfigError(f"{path}: [{command}] {key} must be true or false")
            converted.append(v)
        # argparse appends flags to a list default: keep the file's list aside (merge_file_lists).
        defaults[f"{key}{_FILE_LIST}" if many else key] = converted if many else converted[0]
    parser.set_defaults(**defaults)


_FILE_LIST = "__from_file"


def merge_file_lists(args: argparse.Namespace) -> None:
    """A repeatable option takes the file's list only when no flag gave it: flags replace, not add."""
    for name in [n for n in vars(args) if n.endswith(_FILE_LIST)]:
        value = getattr(args, name)
        delattr(args, name)
        option = name[: -len(_FILE_LIST)]
        if getattr(args, option, None) is None:
            setattr(args, option, value)


def joystick_config(path: Path | None, device_index: int | None = None, pattern: str | None = None):
    """The joystick mapping: defaults, a TOML file's [joystick] table, then the index and pattern flags."""
    from dataclasses import replace

    from master.joystick_sdl import JoystickConfig

    cfg = JoystickConfig() if path is None else from_mapping(JoystickConfig, _host(path).get("joystick", {}), "joystick")
    cfg = cfg if device_index is None else replace(cfg, device_index=device_index)
    return cfg if pattern is None else replace(cfg, pattern=pattern)
