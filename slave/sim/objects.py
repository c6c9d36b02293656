"""The paper's three grasped objects, as contact laws between the fork tips.

Each object sits centred between the forks; its compression is δ = w − d (w its width along the
grasp, d the finger distance) and it pushes the tips apart with a force F(δ) and damping c·δ̇.
The laws are constitutive models with physical parameters, not fits to the wanted result:

* ``RigidBlock`` (concrete, 300 × 150 × 200 mm, grasped across its 300 mm length): linear
  contact whose stiffness is the glove structure's and the block surface's in series
  (order 10⁶ N/m at the tips); the block itself does not deform.
* ``Tyre`` (490 mm diameter, squeezed across): a hardening spring F = k₁·δ + k₃·δ³, the usual
  model of a tyre's radial stiffness, with k₁ of a small unloaded tyre's sidewalls.
* ``Foam`` (sponge block 330 × 160 × 200 mm, squeezed along its 330 mm on a 160 × 200 mm face):
  the foam law of Avalle, Belingardi and Ibba (Int. J. Impact Eng. 34, 2007), stress
  σ(ε) = A·(1 − exp(−E·ε/A)) + B·(ε / (1 − ε))ⁿ: elastic at first, a long plateau (cell walls
  buckling), then densification, where the crushed foam behaves like a hard object.
  Parameters of a soft polyurethane foam (E ≈ 0.1 MPa, plateau ≈ 15 kPa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from common.config import require


class GraspObject(Protocol):
    name: str
    width_m: float
    damping_ns_per_m: float

    def reaction(self, compression_m: float) -> tuple[float, float]:
        """(force at the tips in N, its stiffness dF/dδ in N/m) for a compression δ ≥ 0."""
        ...


@dataclass(frozen=True, slots=True)
class RigidBlock:
    name: str = "concrete"
    width_m: float = 0.30
    contact_n_per_m: float = 3e6
    damping_ns_per_m: float = 3e3

    def __post_init__(self) -> None:
        require(self.width_m > 0.0 and self.contact_n_per_m > 0.0, "width and stiffness must be > 0")

    def reaction(self, compression_m: float) -> tuple[float, float]:
        return self.contact_n_per_m * compression_m, self.contact_n_per_m


@dataclass(frozen=True, slots=True)
class Tyre:
    name: str = "tyre"
    width_m: float = 0.49
    k1_n_per_m: float = 1.5e4
    k3_n_per_m3: float = 5e5
    damping_ns_per_m: float = 300.0

    def __post_init__(self) -> None:
        require(self.width_m > 0.0 and self.k1_n_per_m > 0.0 and self.k3_n_per_m3 >= 0.0,
                "tyre needs width_m > 0, k1 > 0, k3 >= 0")

    def reaction(self, compression_m: float) -> tuple[float, float]:
        x = compression_m
        return self.k1_n_per_m * x + self.k3_n_per_m3 * x**3, self.k1_n_per_m + 3.0 * self.k3_n_per_m3 * x * x


@dataclass(frozen=True, slots=True)
class Foam:
    name: str = "foam"
    width_m: float = 0.33
    face_m2: float = 0.16 * 0.20
    e_pa: float = 1.0e5  # initial Young's modulus
    plateau_pa: float = 1.5e4  # A
    densification_pa: float = 3.0e3  # B
    densification_exp: float = 3.0  # n
    max_strain: float = 0.9  # beyond this the crushed foam is taken as solid
    solid_n_per_m: float = 3e6
    damping_ns_per_m: float = 200.0

    def __post_init__(self) -> None:
        require(self.width_m > 0.0 and self.face_m2 > 0.0 and self.e_pa > 0.0 and self.plateau_pa > 0.0,
                "foam needs positive width, face, modulus and plateau")
        require(0.0 < self.max_strain < 1.0, "max_strain must lie in (0, 1)")

    def _stress(self, eps: float) -> tuple[float, float]:
        a, e, b, n = self.plateau_pa, self.e_pa, self.densification_pa, self.densification_exp
        expo = math.exp(-e * eps / a)
        ratio = eps / (1.0 - eps)
        sigma = a * (1.0 - expo) + b * ratio**n
        dsigma = e * expo + b * n * ratio ** (n - 1.0) / (1.0 - eps) ** 2
        return sigma, dsigma

    def reaction(self, compression_m: float) -> tuple[float, float]:
        eps = compression_m / self.width_m
        if eps <= self.max_strain:
            sigma, dsigma = self._stress(eps)
            return sigma * self.face_m2, dsigma * self.face_m2 / self.width_m
        sigma, _ = self._stress(self.max_strain)
        extra = compression_m - self.max_strain * self.width_m
        return sigma * self.face_m2 + self.solid_n_per_m * extra, self.solid_n_per_m


def paper_objects() -> dict[str, GraspObject]:
    """The three objects of the paper's experiment, by name."""
    return {"concrete": RigidBlock(), "tyre": Tyre(), "foam": Foam()}
