"""Plant files: the simulated machine as data (TOML, units in the names, physical bounds).

A plant file holds every physical parameter of ``MachineConfig``: the glove's linkage and the
forks' compliance, each cylinder's valve, oil supply, mass, friction and loads, the sensors'
noise, and the three objects' contact laws, sizes and the dimension that lies between the forks.
Each value is checked against its physical bounds (``common.config.bounded``) and any unknown
key, wrong type or value out of bounds is a ``ConfigError`` naming the key: a half-loaded plant
never runs.

``paper.toml`` beside this module is the default: the paper's machine as identified by
``teleforce identify --targets`` from the paper's figures of both runs, starting from
``paper-prior.toml`` (the textbook machine with the faces between the forks that the paper's D
says, and forks of finite stiffness). ``textbook.toml`` is ``MachineConfig()``'s defaults, the
first wave's machine.

The slave computes f_s and d from its own geometry (``slave.geometry``, the slave's config), as
it must on iron: a plant whose bores, rods or linkage differ from it needs the slave configured
to match, or f_s and d are computed for another machine.
"""

from __future__ import annotations

import functools
from pathlib import Path

from common.config import ConfigError, dump_toml, from_mapping, load_toml, loads_toml, to_mapping
from slave.sim.machine import MachineConfig

HERE = Path(__file__).parent
PAPER_PLANT = HERE / "paper.toml"
PAPER_PRIOR = HERE / "paper-prior.toml"
TEXTBOOK_PLANT = HERE / "textbook.toml"
HEADER = "# teleforce plant file: the simulated machine's physical parameters (SI units, as named)\n"


def plant_from_mapping(data: dict, where: str = "plant") -> MachineConfig:
    try:
        return from_mapping(MachineConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def load_plant(path: str | Path) -> MachineConfig:
    """Read and validate a plant file (ConfigError naming the file and the key)."""
    return plant_from_mapping(load_toml(path), str(path))


def loads_plant(text: str, where: str = "plant") -> MachineConfig:
    return plant_from_mapping(loads_toml(text.encode(), where), where)


def dumps_plant(plant: MachineConfig, header: str = "") -> str:
    return HEADER + header + dump_toml(to_mapping(plant))


def write_plant(path: Path, plant: MachineConfig, header: str = "") -> None:
    text = dumps_plant(plant, header)
    loads_plant(text, str(path))  # what is written must load back
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


@functools.cache
def default_plant() -> MachineConfig:
    """The default plant: the paper's machine, identified (``paper.toml``)."""
    return load_plant(PAPER_PLANT)


def plant_or_default(path: str | Path | None) -> MachineConfig:
    """``--plant FILE`` if given, else the default plant."""
    return default_plant() if path is None or str(path) == "" else load_plant(path)
