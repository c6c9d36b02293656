"""Host config files: the control law's [law] table, over the paper's defaults."""

from __future__ import annotations

from pathlib import Path

from common.config import ConfigError, from_mapping, load_toml
from master.law_config import ControlLawConfig


def law_config(path: Path | None) -> ControlLawConfig:
    """The control law's config: the paper's defaults, overridden by a TOML file's [law] table."""
    if path is None:
        return ControlLawConfig()
    data = load_toml(path)
    unknown = sorted(set(data) - {"law"})
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {', '.join(unknown)}; this command reads [law]")
    return from_mapping(ControlLawConfig, data.get("law", {}), "law")
