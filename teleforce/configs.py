"""Host config files: the control law's [law] table, over the paper's defaults."""

from __future__ import annotations

from pathlib import Path

from common.config import ConfigError, from_mapping, load_toml
from master.law_config import ControlLawConfig


def law_config(path: Path | None) -> ControlLawConfig:
    """The control law's config: the paper's defaults, overridden by a TOML file's [law] table."""
    if path is None:
        return ControlLawConfig()
    data = _host(path)
    return from_mapping(ControlLawConfig, data.get("law", {}), "law")


def _host(path: Path) -> dict:
    data = load_toml(path)
    unknown = sorted(set(data) - {"law", "joystick"})
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {', '.join(unknown)}; a host config has [law] and [joystick]")
    return data


def joystick_config(path: Path | None, device_index: int | None = None):
    """The joystick mapping: defaults, a TOML file's [joystick] table, then the index flag."""
    from dataclasses import replace

    from master.joystick_sdl import JoystickConfig

    cfg = JoystickConfig() if path is None else from_mapping(JoystickConfig, _host(path).get("joystick", {}), "joystick")
    return cfg if device_index is None else replace(cfg, device_index=device_index)
