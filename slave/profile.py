"""Machine profiles: which CAN devices a machine carries, and where each value comes from and goes.

A profile is a TOML file (``slave/profiles/``), validated like the plant file: an unknown key, a
wrong type or a value out of range is an error naming the key, before anything runs. It says,
per axis, which DBC signal carries the spool command, the stroke, the two chamber pressures and
the valve driver's state, with the corrections a machine needs (a valve plumbed the other way
round, a stroke sensor counting from the other end); the bus (python-can interface, channel,
bit rate); and the valve drivers' own command timeout, which the simulated drivers obey.

The slave's core never sees a profile: ``slave.devices`` turns frames into per-axis readings and
spools into frames as the profile says. teleforce's own DBC is one profile among others
(``teleforce.toml``, the default); ``j1939.toml`` is a machine whose valves and sensors speak SAE
J1939 (29-bit identifiers, one valve per message).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from common.axes import AXES
from common.config import ConfigError, bounded, check_bounds, from_mapping, load_toml, require

PROFILES_DIR = Path(__file__).with_name("profiles")
DEFAULT_PROFILE = PROFILES_DIR / "teleforce.toml"
INTERFACES = ("udp_multicast", "socketcan", "virtual")


def _signal_ref(ref: str, where: str) -> None:
    require(ref.count(".") == 1 and all(ref.split(".")), f"{where}: {ref!r} must be MESSAGE.signal")


@dataclass(frozen=True, slots=True)
class BusConfig:
    interface: str = "udp_multicast"  # python-can interface: socketcan on a machine
    channel: str = ""  # "": the interface's default (the loopback multicast group, can0)
    bitrate_bps: int = bounded(500_000, 10_000, 1_000_000)

    def __post_init__(self) -> None:
        check_bounds(self)
        require(self.interface in INTERFACES, f"interface must be one of {', '.join(INTERFACES)}, got {self.interface!r}")


@dataclass(frozen=True, slots=True)
class AxisIO:
    """One axis: its valve driver's command and state, its stroke sensor, its two pressures."""

    command: str  # MESSAGE.signal of the spool command
    stroke: str
    p_cap: str
    p_rod: str
    status: str  # MESSAGE.signal of the valve driver's state (the slave stops when it is not heard)
    spool_actual: str = ""  # MESSAGE.signal of the spool the driver measures ("": none)
    command_direction: str = ""  # MESSAGE.signal: where the command is a magnitude and a direction (J1939's AVC)
    direction_extend: int = 1  # the direction signal's values: piston out, in, neutral
    direction_retract: int = 2
    direction_neutral: int = 0
    command_full: float = bounded(1.0, -1e6, 1e6)  # the signal's value at spool +1 (negative: plumbed reversed)
    stroke_m_per_unit: float = bounded(1.0, -10.0, 10.0)  # stroke = this · signal + stroke_offset_m
    stroke_offset_m: float = bounded(0.0, -10.0, 10.0)
    pressure_pa_per_unit: float = bounded(1.0, 1e-3, 1e7)  # pressure = this · signal

    def __post_init__(self) -> None:
        check_bounds(self)
        for name in ("command", "stroke", "p_cap", "p_rod", "status", "spool_actual", "command_direction"):
            ref = getattr(self, name)
            if ref or name not in ("spool_actual", "command_direction"):
                _signal_ref(ref, name)
        require(len({self.direction_extend, self.direction_retract, self.direction_neutral}) == 3,
                "direction_extend, direction_retract and direction_neutral must differ")
        require(self.command_full != 0.0, "command_full must not be 0")
        require(self.stroke_m_per_unit != 0.0, "stroke_m_per_unit must not be 0")


@dataclass(frozen=True, slots=True)
class DbcDevices:
    """Devices described by a DBC file (cantools reads it, J1939 frame ids included)."""

    file: str  # relative to the profile's directory
    alive: tuple[str, ...] = ()  # MESSAGE.signal: counters the sender steps with every frame it sends
    crc: tuple[str, ...] = ()  # MESSAGE.signal: a CRC-8 (SAE J1850) over the frame's other bytes, in its last byte
    rejected: str = ""  # MESSAGE.signal: the valve drivers' count of refused command frames
    status_active: int = 0  # the status signal's value while a valve driver follows its commands
    driver_timeout_s: float = bounded(0.05, 0.005, 1.0)  # a valve driver's own command timeout

    def __post_init__(self) -> None:
        check_bounds(self)
        require(bool(self.file), "file must name the DBC")
        for ref in (*self.alive, *self.crc, *((self.rejected,) if self.rejected else ())):
            _signal_ref(ref, "dbc")


@dataclass(frozen=True, slots=True)
class MachineProfile:
    name: str
    bus: BusConfig
    dbc: DbcDevices
    glove: AxisIO
    swing: AxisIO
    boom: AxisIO
    arm: AxisIO
    description: str = ""
    path: str = ""  # where it was read from (set by load_profile); files are relative to it

    def __post_init__(self) -> None:
        require(bool(self.name), "name must not be empty")

    @property
    def axes(self) -> tuple[AxisIO, ...]:
        """Glove, swing, boom, arm (``common.axes.AXES`` order)."""
        return tuple(getattr(self, a) for a in AXES)

    def file(self, relative: str) -> Path:
        """A file the profile names, relative to the profile's own directory."""
        base = Path(self.path).parent if self.path else PROFILES_DIR
        return (base / relative).resolve()


def profile_names() -> list[str]:
    """The shipped profiles, by name."""
    return sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))


def resolve_profile(name_or_path: str | Path | None) -> Path:
    """``--profile``: a file, or the name of a shipped profile (None: teleforce's own)."""
    if name_or_path is None or str(name_or_path) == "":
        return DEFAULT_PROFILE
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = PROFILES_DIR / f"{name_or_path}.toml"
    if path.suffix == "" and shipped.is_file():
        return shipped
    raise ConfigError(f"machine profile {name_or_path}: no such file, nor a shipped profile "
                      f"({', '.join(profile_names())})")


def profile_from_mapping(data: dict, where: str = "profile") -> MachineProfile:
    try:
        return from_mapping(MachineProfile, data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def load_profile(path: str | Path | None = None) -> MachineProfile:
    """Read and validate a machine profile's file (ConfigError naming the file and the key);
    ``None``: teleforce's own. ``slave.devices.devices_for`` checks it against its DBC too."""
    path = Path(path) if path else DEFAULT_PROFILE
    return replace(profile_from_mapping(load_toml(path), str(path)), path=str(path))
