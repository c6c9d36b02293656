"""The paper's three grasped objects, as contact laws between the fork tips.

Each object sits centred between the forks; its compression is δ = w − d (w its width along the
grasp, d the finger distance) and it pushes the tips apart with a force F(δ) and damping c·δ̇.
The laws are constitutive models with physical parameters, not fits to the wanted result:

* ``RigidBlock`` (concrete, 300 × 150 × 200 mm): linear contact of the block's surface (order
  10⁶ N/m at the tips); the block itself does not deform. The forks' own compliance is the
  machine's (``MachineConfig.fork_stiffness_n_per_m``), in series with every object.
* ``Tyre`` (490 mm diameter, squeezed across): a hardening spring F = k₁·δ + k₃·δ³, the usual
  model of a tyre's radial stiffness, with k₁ of a small unloaded tyre's sidewalls.
* ``Foam`` (sponge block 330 × 160 × 200 mm, squeezed across one dimension on the face the
  other two make):
  the foam law of Avalle, Belingardi and Ibba (Int. J. Impact Eng. 34, 2007), stress
  σ(ε) = A·(1 − exp(−E·ε/A)) + B·(ε / (1 − ε))ⁿ: elastic at first, a long plateau (cell walls
  buckling), then densification, where the crushed foam behaves like a hard object.
  Parameters of a soft polyurethane foam (E ≈ 0.1 MPa, plateau ≈ 15 kPa).

A block's ``size_m`` is its three dimensions and ``across`` says which of them lies between the
forks (0, 1 or 2): its width along the grasp, and for the foam the face the other two make.
Every parameter carries physical bounds (``common.config.bounded``), which a plant file and an
identification must respect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

from common.config import bounded, check_bounds, require


class GraspObject(Protocol):
    name: str
    width_m: float
    damping_ns_per_m: float

    def reaction(self, compression_m: float) -> tuple[float, float]:
        """(force at the tips in N, its stiffness dF/dδ in N/m) for a compression δ ≥ 0."""
        ...


def _across(size_m: tuple[float, float, float], across: int) -> tuple[float, float]:
    """(width between the forks, area of the face the other two dimensions make)."""
    require(across in (0, 1, 2), f"across must be 0, 1 or 2 (an index into size_m), got {across}")
    others = [d for i, d in enumerate(size_m) if i != across]
    return size_m[across], others[0] * others[1]


@dataclass(frozen=True, slots=True)
class RigidBlock:
    name: ClassVar[str] = "concrete"
    size_m: tuple[float, float, float] = bounded((0.30, 0.15, 0.20), 0.01, 2.0)
    across: int = 0  # the 300 mm (the paper's D' ≈ 0.24 once grasped says the 200 mm: paper-prior.toml)
    contact_n_per_m: float = bounded(3e6, 1e4, 1e9)
    damping_ns_per_m: float = bounded(3e3, 0.0, 1e6)

    def __post_init__(self) -> None:
        check_bounds(self)
        _across(self.size_m, self.across)

    @property
    def width_m(self) -> float:
        return self.size_m[self.across]

    def reaction(self, compression_m: float) -> tuple[float, float]:
        return self.contact_n_per_m * compression_m, self.contact_n_per_m


@dataclass(frozen=True, slots=True)
class Tyre:
    name: ClassVar[str] = "tyre"
    width_m: float = bounded(0.49, 0.05, 2.0)  # across the tread: its diameter
    k1_n_per_m: float = bounded(1.5e4, 1e2, 1e7)
    k3_n_per_m3: float = bounded(5e5, 0.0, 1e9)
    damping_ns_per_m: float = bounded(300.0, 0.0, 1e6)

    def __post_init__(self) -> None:
        check_bounds(self)

    def reaction(self, compression_m: float) -> tuple[float, float]:
        x = compression_m
        return self.k1_n_per_m * x + self.k3_n_per_m3 * x**3, self.k1_n_per_m + 3.0 * self.k3_n_per_m3 * x * x


@dataclass(frozen=True, slots=True)
class Foam:
    name: ClassVar[str] = "foam"
    size_m: tuple[float, float, float] = bounded((0.33, 0.16, 0.20), 0.01, 2.0)
    across: int = 0  # the 330 mm (the paper's D' ≈ 0.05 when felt says the 160 mm: paper-prior.toml)
    e_pa: float = bounded(1.0e5, 1e3, 1e8)  # initial Young's modulus
    plateau_pa: float = bounded(1.5e4, 1e2, 1e7)  # A
    densification_pa: float = bounded(3.0e3, 0.0, 1e7)  # B
    densification_exp: float = bounded(3.0, 0.5, 10.0)  # n
    max_strain: float = bounded(0.9, 0.5, 0.99)  # beyond this the crushed foam is taken as solid
    solid_n_per_m: float = bounded(3e6, 1e4, 1e9)
    damping_ns_per_m: float = bounded(200.0, 0.0, 1e6)
    width_m: float = field(init=False)  # from size_m and across, once: reaction() runs every contact step
    face_m2: float = field(init=False)

    def __post_init__(self) -> None:
        check_bounds(self)
        width, face = _across(self.size_m, self.across)
        object.__setattr__(self, "width_m", width)
        object.__setattr__(self, "face_m2", face)

    def _stress(self, eps: float) -> tuple[float, float]:
        a, e, b, n = self.plateau_pa, self.e_pa, self.densification_pa, self.densification_exp
        expo = math.exp(-e * eps / a)
        ratio = eps / (1.0 - eps)
        sigma = a * (1.0 - expo) + b * ratio**n
        dsigma = e * expo + b * n * ratio ** (n - 1.0) / (1.0 - eps) ** 2
        return sigma, dsigma

    def reaction(self, compression_m: float) -> tuple[float, float]:
        width, face = self.width_m, self.face_m2
        eps = compression_m / width
        if eps <= self.max_strain:
            sigma, dsigma = self._stress(eps)
            return sigma * face, dsigma * face / width
        sigma, _ = self._stress(self.max_strain)
        extra = compression_m - self.max_strain * width
        return sigma * face + self.solid_n_per_m * extra, self.solid_n_per_m

