"""Machine profiles: which CAN devices a machine carries, and where each value comes from and goes.

A profile is a TOML file (``slave/profiles/``), validated like the plant file: an unknown key, a
wrong type or a value out of range is an error naming the key, before anything runs. It says,
per axis, where the spool command goes and where the stroke, the two chamber pressures and the
valve driver's state come from, with the corrections a machine needs (a valve plumbed the other
way round, a stroke sensor counting from the other end), and the bus (python-can interface,
channel, bit rate). The devices are described either by a DBC (``[dbc]``; references
``MESSAGE.signal``) or as CANopen nodes with their EDS files (``[canopen]``; references
``NODE:INDEX:SUB``, the object PDO-mapped by the node).

The slave's core never sees a profile: ``slave.devices`` (DBC) and ``slave.canopen_devices``
turn frames into per-axis readings and spools into frames as the profile says. teleforce's own
DBC is one profile among others (``teleforce.toml``, the default); ``j1939.toml`` is a machine
whose valves and sensors speak SAE J1939, ``canopen.toml`` one of CANopen devices (CiA 301 with
CiA 408 valve drivers, CiA 404 pressure transmitters, CiA 406 stroke sensors).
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


def object_ref(ref: str, where: str = "") -> tuple[int, int, int]:
    """``NODE:INDEX[:SUB]`` (numbers in decimal or 0x hex) as (node, index, subindex)."""
    parts = ref.split(":")
    try:
        node, index, sub = (int(p, 0) for p in (parts + ["0"])[:3]) if 2 <= len(parts) <= 3 else (None,) * 3
    except ValueError:
        node = index = sub = None
    require(node is not None and 1 <= node <= 127 and 0 <= index <= 0xFFFF and 0 <= sub <= 0xFF,
            f"{where}: {ref!r} must be NODE:INDEX:SUB, e.g. 16:0x6300:1 (node 1..127)")
    return node, index, sub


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
        require(len({self.direction_extend, self.direction_retract, self.direction_neutral}) == 3,
                "direction_extend, direction_retract and direction_neutral must differ")
        require(self.command_full != 0.0, "command_full must not be 0")
        require(self.stroke_m_per_unit != 0.0, "stroke_m_per_unit must not be 0")


@dataclass(frozen=True, slots=True)
class DbcConfig:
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
class CanopenNode:
    id: int = bounded(1, 1, 127)
    eds: str = ""  # relative to the profile's directory
    name: str = ""  # what it is, for messages ("glove valve")

    def __post_init__(self) -> None:
        check_bounds(self)
        require(bool(self.eds), f"node {self.id}: eds must name its EDS file")


@dataclass(frozen=True, slots=True)
class CanopenConfig:
    """Devices on a CANopen network (python-canopen: NMT, heartbeat, SYNC, SDO, PDO from EDS files)."""

    nodes: tuple[CanopenNode, ...]
    heartbeat_timeout_s: float = bounded(0.15, 0.01, 5.0)  # a node whose heartbeat is older is lost
    status_active: int = 0  # the valve drivers' status word while they follow their setpoint
    status_names: tuple[str, ...] = ("active", "neutral_timeout", "neutral_alive", "neutral_crc", "neutral_range")

    def __post_init__(self) -> None:
        check_bounds(self)
        ids = [n.id for n in self.nodes]
        require(len(ids) == len(set(ids)), f"nodes: node ids must differ, got {ids}")


@dataclass(frozen=True, slots=True)
class MachineProfile:
    name: str
    bus: BusConfig
    glove: AxisIO
    swing: AxisIO
    boom: AxisIO
    arm: AxisIO
    dbc: DbcConfig | None = None
    canopen: CanopenConfig | None = None
    description: str = ""
    path: str = ""  # where it was read from (set by load_profile); files are relative to it

    def __post_init__(self) -> None:
        require(bool(self.name), "name must not be empty")
        require((self.dbc is None) != (self.canopen is None), "a profile has one of [dbc] and [canopen]")
        for axis, io in zip(AXES, self.axes):
            for name in ("command", "stroke", "p_cap", "p_rod", "status", "spool_actual", "command_direction"):
                ref = getattr(io, name)
                if not ref and name in ("spool_actual", "command_direction"):
                    continue
                if self.canopen is not None:
                    node, _, _ = object_ref(ref, f"{axis}.{name}")
                    require(node in {n.id for n in self.canopen.nodes},
                            f"{axis}.{name}: node {node} is not among [canopen] nodes")
                else:
                    _signal_ref(ref, f"{axis}.{name}")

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
