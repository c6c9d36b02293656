"""Cylinder areas and the fork glove's linkage: what the slave needs to turn sensors into f_s and d.

The simulated machine uses the same geometry, so simulation and iron share one definition.

Fork glove linkage (side view). The front and back forks hinge on one pivot and have the same
length L, so the tip-to-tip distance is the chord d = 2·L·sin(Δθ/2), Δθ the angle between the
forks (negative once the tips cross). The glove cylinder pushes a lever of length b on the front
fork from a base pin at distance a from the pivot; by the law of cosines its length is
l² = a² + b² − 2ab·cos φ. Extending the piston (y_s up) turns the front fork by as much as φ
grows, closing the glove: Δθ = Δθ_open − (φ − φ_open). The stroke is what takes d from its open
limit 0.76 m to its closed limit −0.135 m (control-law.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.config import finite, require
from common.glove import D_CLOSED_M, D_OPEN_M


@dataclass(frozen=True, slots=True)
class CylinderGeometry:
    """A double-acting cylinder: bore and rod diameters, stroke. f_s = a_c·p_c − a_r·p_r."""

    bore_m: float
    rod_m: float
    stroke_m: float
    a_c_m2: float = field(init=False)  # cap-side area
    a_r_m2: float = field(init=False)  # rod-side (annulus) area

    def __post_init__(self) -> None:
        for name in ("bore_m", "rod_m", "stroke_m"):
            finite(getattr(self, name), name)
        require(0.0 < self.rod_m < self.bore_m, "need 0 < rod_m < bore_m")
        require(self.stroke_m > 0.0, "stroke_m must be > 0")
        object.__setattr__(self, "a_c_m2", math.pi / 4.0 * self.bore_m**2)
        object.__setattr__(self, "a_r_m2", math.pi / 4.0 * (self.bore_m**2 - self.rod_m**2))

    def driving_force_n(self, p_c_pa: float, p_r_pa: float) -> float:
        """f_s = a_c·p_c − a_r·p_r (positive pushes the piston out)."""
        return self.a_c_m2 * p_c_pa - self.a_r_m2 * p_r_pa


_CONSTANTS: dict[int, tuple["GloveGeometry", tuple[float, float, float, float]]] = {}


@dataclass(frozen=True, slots=True)
class GloveGeometry:
    """Fork-glove linkage; see the module docstring. Lengths in m, angle in degrees."""

    fork_length_m: float = 0.55  # L, pivot to tip, both forks
    base_m: float = 0.42  # a, pivot to the cylinder's base pin
    lever_m: float = 0.17  # b, pivot to the cylinder's pin on the front fork
    phi_open_deg: float = 35.0  # φ with the glove fully open
    d_open_m: float = D_OPEN_M
    d_closed_m: float = D_CLOSED_M

    def __post_init__(self) -> None:
        for name in ("fork_length_m", "base_m", "lever_m", "phi_open_deg", "d_open_m", "d_closed_m"):
            finite(getattr(self, name), name)
        require(self.fork_length_m > 0.0 and self.base_m > 0.0 and self.lever_m > 0.0, "lengths must be > 0")
        require(-2.0 * self.fork_length_m < self.d_closed_m < 0.0 < self.d_open_m < 2.0 * self.fork_length_m,
                "need −2·fork_length_m < d_closed_m < 0 < d_open_m < 2·fork_length_m")
        require(self._phi_open_rad() > 0.0 and self._phi_closed_rad() < math.pi,
                "the linkage must not pass through a dead centre over the stroke")

    def _phi_open_rad(self) -> float:
        return math.radians(self.phi_open_deg)

    def _dtheta(self, d_m: float) -> float:
        return 2.0 * math.asin(d_m / (2.0 * self.fork_length_m))

    def _phi_closed_rad(self) -> float:
        return self._phi_open_rad() + self._dtheta(self.d_open_m) - self._dtheta(self.d_closed_m)

    def _length(self, phi: float) -> float:
        a, b = self.base_m, self.lever_m
        return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(phi))

    @property
    def stroke_m(self) -> float:
        """The piston stroke that takes the glove from fully open to fully closed."""
        return self._length(self._phi_closed_rad()) - self._length(self._phi_open_rad())

    def _constants(self) -> tuple[float, float, float, float]:
        """(stroke, cylinder length open, Δθ open, φ open): computed once per glove (the loops
        ask every cycle); keyed by identity, a frozen glove's values never change."""
        entry = _CONSTANTS.get(id(self))
        if entry is None or entry[0] is not self:
            values = (self.stroke_m, self._length(self._phi_open_rad()), self._dtheta(self.d_open_m),
                      self._phi_open_rad())
            entry = _CONSTANTS[id(self)] = (self, values)
        return entry[1]

    def _phi(self, y_s_m: float) -> float:
        a, b = self.base_m, self.lever_m
        stroke, length_open, _, _ = self._constants()
        y = min(max(y_s_m, 0.0), stroke)
        length = length_open + y
        return math.acos(max(-1.0, min(1.0, (a * a + b * b - length * length) / (2.0 * a * b))))

    def opening_rad(self, y_s_m: float) -> float:
        """Δθ, the angle between the forks, from the glove piston displacement y_s (clamped)."""
        _, _, dtheta_open, phi_open = self._constants()
        return dtheta_open - (self._phi(y_s_m) - phi_open)

    def opening_at_rad(self, d_m: float) -> float:
        """Δθ at finger distance ``d_m`` (within the glove's range)."""
        return self._dtheta(min(max(d_m, self.d_closed_m), self.d_open_m))

    def finger_distance_m(self, y_s_m: float) -> float:
        """d from the glove piston displacement y_s (clamped to the stroke)."""
        return 2.0 * self.fork_length_m * math.sin(self.opening_rad(y_s_m) / 2.0)

    def jacobian(self, y_s_m: float) -> float:
        """−dd/dy_s (> 0): tip closing per metre of piston; also piston force per N at the tips."""
        phi = self._phi(y_s_m)
        _, _, dtheta_open, phi_open = self._constants()
        dtheta = dtheta_open - (phi - phi_open)
        length = self._length(phi)
        dphi_dl = length / (self.base_m * self.lever_m * math.sin(phi))
        return self.fork_length_m * math.cos(dtheta / 2.0) * dphi_dl


def default_cylinders(glove: GloveGeometry | None = None) -> tuple[CylinderGeometry, ...]:
    """The machine's cylinders, glove, swing, boom, arm (``common.axes.AXES`` order).

    The glove's bore and rod give the paper's stall-force ratio f_c_max / f_e_max = −6.8 / 11.7;
    its stroke is what the linkage needs. The others are sized like a 0.5 t mini excavator's.
    """
    glove = glove or GloveGeometry()
    return (CylinderGeometry(bore_m=0.040, rod_m=0.0259, stroke_m=glove.stroke_m),
            CylinderGeometry(bore_m=0.050, rod_m=0.030, stroke_m=0.25),
            CylinderGeometry(bore_m=0.060, rod_m=0.035, stroke_m=0.35),
            CylinderGeometry(bore_m=0.050, rod_m=0.030, stroke_m=0.30))
