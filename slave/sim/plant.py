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

``MachineConfig``'s defaults, the textbook machine: the fork glove's cylinder areas and relief
pressure are chosen so that its stall forces are the paper's f_e_max = 11.7 kN and
f_c_max = −6.8 kN (bore 40 mm, rod 25.9 mm, 9.31 MPa); its friction reproduces the paper's
free-motion curve (``hydraulics.FrictionCurve``); its valve gives about 0.12 m/s free extension
at full opening, a little above ẏ_0s. Swing, boom and arm are sized like a 0.5 t mini
excavator's (bores 50–60 mm); boom and arm carry part of the machine's weight as a gravity load.
Their friction is the glove's curve scaled by cap area.

The data flow one way: the plant is data, ``slave.sim.machine`` builds the machine from it.

The slave computes f_s and d from its own geometry (``slave.geometry``, the slave's config), as
it must on iron: a plant whose bores, rods or linkage differ from it needs the slave configured
to match, or f_s and d are computed for another machine.
"""

from __future__ import annotations

import functools
from pathlib import Path

from dataclasses import dataclass, field

from common.axes import ARM, AXES, BOOM, GLOVE
from common.config import (ConfigError, bounded, check_bounds, dump_toml, from_mapping, load_toml, loads_toml,
                           require, to_mapping)
from common.kinematics import BoomArm
from slave import geometry
from slave.geometry import GloveGeometry
from slave.sim import hydraulics as hy
from slave.sim.environment import Environment
from slave.sim.objects import Foam, GraspObject, RigidBlock, Tyre
from slave.sim.sensors import SensorParams

HERE = Path(__file__).parent
PAPER_PLANT = HERE / "paper.toml"
PAPER_PRIOR = HERE / "paper-prior.toml"
TEXTBOOK_PLANT = HERE / "textbook.toml"
HEADER = "# teleforce plant file: the simulated machine's physical parameters (SI units, as named)\n"


def _scaled_friction(scale: float) -> hy.FrictionCurve:
    base = hy.FrictionCurve()
    return hy.FrictionCurve(tuple(c * scale for c in base.expand_n), tuple(c * scale for c in base.contract_n))


_GEOMETRY = geometry.default_cylinders(GloveGeometry())
_GLOVE_AREA = _GEOMETRY[GLOVE].a_c_m2


def _cylinder(i: int, **kw) -> hy.CylinderParams:
    return hy.CylinderParams(_GEOMETRY[i], friction=_scaled_friction(_GEOMETRY[i].a_c_m2 / _GLOVE_AREA), **kw)


@dataclass(frozen=True, slots=True)
class MachineConfig:
    """The whole simulated machine as data: what a plant file holds.

    The defaults are the textbook machine described in the module docstring (rigid forks: the
    contact laws carry the structure's give), ``textbook.toml``; the default plant is the paper's
    machine as identified, ``default_plant()``.
    """

    linkage: GloveGeometry = field(default_factory=GloveGeometry)
    fork_stiffness_n_per_m: float = bounded(1e9, 1e4, 1e9)  # forks and pins at the tips, in series with any object
    glove: hy.CylinderParams = field(default_factory=lambda: hy.CylinderParams(_GEOMETRY[GLOVE]))
    swing: hy.CylinderParams = field(default_factory=lambda: _cylinder(1, mass_kg=400.0, valve_k=1.02e-7))
    boom: hy.CylinderParams = field(default_factory=lambda: _cylinder(
        2, mass_kg=600.0, valve_k=1.6e-7, gravity_n=6e3, gravity_slope_n_per_m=-8e3))
    arm: hy.CylinderParams = field(default_factory=lambda: _cylinder(
        3, mass_kg=300.0, valve_k=1.02e-7, gravity_n=2.5e3, gravity_slope_n_per_m=-4e3))
    # Boom and arm as a linkage (common.kinematics): gravity on their cylinders with the pose. Its
    # masses are 0 unless a plant gives them, and the cylinders' own gravity_n terms then stay.
    boom_arm: BoomArm = field(default_factory=BoomArm)
    environment: Environment = field(default_factory=Environment)  # ground, wall (slave.sim.environment)
    sensors: SensorParams = field(default_factory=SensorParams)
    concrete: RigidBlock = field(default_factory=RigidBlock)
    tyre: Tyre = field(default_factory=Tyre)
    foam: Foam = field(default_factory=Foam)
    step_s: float = bounded(0.0025, 1e-5, 0.01)  # the integration step in free motion (the integrator is implicit)
    contact_step_s: float = bounded(0.001, 1e-5, 0.01)  # boom and arm, while the glove presses on the ground
    initial_stroke_m: tuple[float, float, float, float] = (0.0, 0.125, 0.175, 0.15)

    def __post_init__(self) -> None:
        check_bounds(self)
        stroke = self.linkage.stroke_m
        require(abs(self.glove.geometry.stroke_m - stroke) < 1e-4,
                f"glove.geometry.stroke_m = {self.glove.geometry.stroke_m:.4f} must be the linkage's stroke {stroke:.4f}")
        for name, cyl, y in zip(AXES, self.cylinders, self.initial_stroke_m):
            require(0.0 <= y <= cyl.geometry.stroke_m,
                    f"initial_stroke_m: {name} at {y} m lies outside its stroke [0, {cyl.geometry.stroke_m:.4f}]")
        for axis, joint in ((BOOM, self.boom_arm.boom_joint), (ARM, self.boom_arm.arm_joint)):
            require(abs(joint.stroke_m - self.cylinders[axis].geometry.stroke_m) < 1e-4,
                    f"boom_arm: the {AXES[axis]} joint's stroke_m {joint.stroke_m} must be the cylinder's "
                    f"{self.cylinders[axis].geometry.stroke_m}")
        for obj in self.objects().values():
            require(obj.width_m < self.linkage.d_open_m,
                    f"{obj.name}: {obj.width_m} m across does not fit the open glove ({self.linkage.d_open_m} m)")

    @property
    def cylinders(self) -> tuple[hy.CylinderParams, ...]:
        """Glove, swing, boom, arm (``common.axes.AXES`` order)."""
        return (self.glove, self.swing, self.boom, self.arm)

    def objects(self) -> dict[str, GraspObject]:
        """The paper's three objects, by name."""
        return {"concrete": self.concrete, "tyre": self.tyre, "foam": self.foam}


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
