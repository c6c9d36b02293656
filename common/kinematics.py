"""The boom and arm as a planar linkage: joint angles from cylinder strokes, and gravity on the cylinders.

Side view, the boom's foot pin at the origin, x forward, z up. Each cylinder closes a triangle
with its joint: the pin, the cylinder's fixed eye at ``a_m`` from the pin and its moving eye at
``b_m``; the cylinder's length is ``closed_m`` plus its stroke, and the angle at the pin follows
from the law of cosines, φ(L) = acos((a² + b² − L²) / 2ab). The joint angle is its value at zero
stroke plus ``sense`` · (φ(L) − φ(closed)):

- boom: θ₁, the boom's elevation above horizontal; extending the cylinder raises the boom;
- arm: θ₂, the elbow's interior angle between boom and arm (π: the arm continues the boom);
  extending the cylinder crowds the arm in, so ``sense`` is −1. The arm points down the
  direction ψ = θ₁ − (π − θ₂).

Gravity: the potential energy V = g·Σ mᵢ·zᵢ of the boom (its centre of mass at ``boom_com_m``
along it), the arm with the fork glove (at ``arm_com_m`` along the arm) and a payload in the glove
(at the arm's tip, ``arm_m``). By virtual work the force that gravity puts on a cylinder,
resisting its extension, is ∂V/∂y of its stroke: so the boom carries the arm and the load with a
share that changes with both poses, which a threshold on the boom's own stroke cannot know.
The inertia each cylinder moves is left to its ``mass_kg`` (reflected, constant).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

from common.axes import ARM, BOOM
from common.config import bounded, check_bounds, require

G_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class CylinderJoint:
    """A cylinder driving a pin joint through a triangle (see the module docstring)."""

    a_m: float = bounded(0.40, 0.01, 5.0)  # pin to the cylinder's fixed eye
    b_m: float = bounded(0.70, 0.01, 5.0)  # pin to the cylinder's moving eye
    closed_m: float = bounded(0.55, 0.01, 10.0)  # eye-to-eye length at zero stroke
    stroke_m: float = bounded(0.35, 0.01, 5.0)
    angle_at_zero_rad: float = bounded(-0.6, -math.pi, math.pi)
    sense: float = bounded(1.0, -1.0, 1.0)  # +1: extending opens φ into the joint angle; −1: the other way

    def __post_init__(self) -> None:
        check_bounds(self)
        require(abs(self.sense) == 1.0, "sense must be +1 or -1")
        for length in (self.closed_m, self.closed_m + self.stroke_m):
            require(abs(self.a_m - self.b_m) < length < self.a_m + self.b_m,
                    f"a cylinder {length:.3f} m long cannot close a triangle with a_m {self.a_m}, b_m {self.b_m}")

    def _phi(self, length_m: float) -> float:
        c = (self.a_m ** 2 + self.b_m ** 2 - length_m ** 2) / (2.0 * self.a_m * self.b_m)
        return math.acos(min(1.0, max(-1.0, c)))

    def angle_rad(self, y_m: float) -> float:
        """The joint angle at stroke ``y_m`` (clamped to the stroke)."""
        y = min(max(y_m, 0.0), self.stroke_m)
        return self.angle_at_zero_rad + self.sense * (self._phi(self.closed_m + y) - _phi_closed(self))


_PHI_CLOSED: dict[int, tuple[CylinderJoint, float]] = {}


def _phi_closed(joint: CylinderJoint) -> float:
    """φ at zero stroke, computed once per joint (the simulator asks for it every step): keyed
    by identity, a frozen joint's value never changes."""
    entry = _PHI_CLOSED.get(id(joint))
    if entry is None or entry[0] is not joint:
        entry = _PHI_CLOSED[id(joint)] = (joint, joint._phi(joint.closed_m))
    return entry[1]


def swing_joint() -> CylinderJoint:
    """The swing cylinder turning the upper structure about its vertical axis (seen from above, 0
    at the machine's start stroke 0.125 m, positive to the left): about −37° to +51° over the 0.25 m
    stroke. The dynamics keep the swing in its stroke (the wall is met at a stroke); this is where
    the body points, for the virtual space."""
    return CylinderJoint(a_m=0.22, b_m=0.22, closed_m=0.14, stroke_m=0.25, angle_at_zero_rad=-0.6458, sense=1.0)


def _boom_joint() -> CylinderJoint:
    return CylinderJoint(a_m=0.40, b_m=0.70, closed_m=0.55, stroke_m=0.35, angle_at_zero_rad=-0.6, sense=1.0)


def _arm_joint() -> CylinderJoint:
    return CylinderJoint(a_m=0.45, b_m=0.40, closed_m=0.45, stroke_m=0.30, angle_at_zero_rad=2.6, sense=-1.0)


@dataclass(frozen=True, slots=True)
class BoomArm:
    """The boom–arm linkage with its masses. All masses 0 (the default): no gravity from it."""

    boom_joint: CylinderJoint = field(default_factory=_boom_joint)
    arm_joint: CylinderJoint = field(default_factory=_arm_joint)
    boom_m: float = bounded(1.8, 0.1, 20.0)  # foot pin to elbow pin
    arm_m: float = bounded(1.0, 0.1, 20.0)  # elbow pin to the glove
    boom_mass_kg: float = bounded(0.0, 0.0, 1e5)
    boom_com_m: float = bounded(0.9, 0.0, 20.0)  # along the boom from its foot
    arm_mass_kg: float = bounded(0.0, 0.0, 1e5)  # arm and fork glove
    arm_com_m: float = bounded(0.6, 0.0, 20.0)  # along the arm from the elbow

    def __post_init__(self) -> None:
        check_bounds(self)

    def angles_rad(self, y_boom_m: float, y_arm_m: float) -> tuple[float, float]:
        """(θ₁ boom elevation, ψ the arm's direction), both from horizontal."""
        theta1 = self.boom_joint.angle_rad(y_boom_m)
        theta2 = self.arm_joint.angle_rad(y_arm_m)
        return theta1, theta1 - (math.pi - theta2)

    def tip_m(self, y_boom_m: float, y_arm_m: float) -> tuple[float, float]:
        """(x, z) of the glove from the boom's foot pin."""
        theta1, psi = self.angles_rad(y_boom_m, y_arm_m)
        return (self.boom_m * math.cos(theta1) + self.arm_m * math.cos(psi),
                self.boom_m * math.sin(theta1) + self.arm_m * math.sin(psi))

    def potential_j(self, y_boom_m: float, y_arm_m: float, payload_kg: float = 0.0) -> float:
        """V = g·Σ m·z of boom, arm and payload."""
        return self._potential(self.boom_joint.angle_rad(y_boom_m), self.arm_joint.angle_rad(y_arm_m), payload_kg)

    def _potential(self, theta1: float, theta2: float, payload_kg: float) -> float:
        psi = theta1 - (math.pi - theta2)
        z_elbow = self.boom_m * math.sin(theta1)
        return G_MPS2 * (self.boom_mass_kg * self.boom_com_m * math.sin(theta1)
                         + self.arm_mass_kg * (z_elbow + self.arm_com_m * math.sin(psi))
                         + payload_kg * (z_elbow + self.arm_m * math.sin(psi)))

    def gravity_n(self, y_boom_m: float, y_arm_m: float, payload_kg: float = 0.0) -> tuple[float, float]:
        """(boom, arm) cylinder forces that gravity puts on the pistons, resisting extension:
        ∂V/∂y by central differences (1 mm), one-sided at the stroke's ends. Each joint's angle
        is computed once per stroke it is taken at (the simulator asks every few ms)."""
        boom, arm = self.boom_joint, self.arm_joint
        theta1, theta2 = boom.angle_rad(y_boom_m), arm.angle_rad(y_arm_m)
        b_lo, b_hi = _around(y_boom_m, boom.stroke_m)
        a_lo, a_hi = _around(y_arm_m, arm.stroke_m)
        v = self._potential
        return ((v(boom.angle_rad(b_hi), theta2, payload_kg) - v(boom.angle_rad(b_lo), theta2, payload_kg)) / (b_hi - b_lo),
                (v(theta1, arm.angle_rad(a_hi), payload_kg) - v(theta1, arm.angle_rad(a_lo), payload_kg)) / (a_hi - a_lo))


def _around(y_m: float, stroke_m: float, h_m: float = 1e-3) -> tuple[float, float]:
    """The strokes a central difference at ``y_m`` is taken between, within the stroke."""
    return max(0.0, y_m - h_m), min(stroke_m, y_m + h_m)


def gravity_basis(linkage: BoomArm, axis: int, y_boom_m: float, y_arm_m: float) -> tuple[float, float]:
    """Gravity on the ``axis`` cylinder (boom or arm) per unit mass moment, in N per kg·m: on the
    boom's elevation (q_boom = m_boom·c_boom + (m_arm + payload)·l_boom) and on the arm's direction
    (q_arm = m_arm·c_arm + payload·l_arm). V is linear in both, so gravity on a cylinder is
    q_boom·b₀ + q_arm·b₁, and q can be fitted from free motion with the geometry known."""
    if axis not in (BOOM, ARM):
        return 0.0, 0.0
    which = 0 if axis == BOOM else 1
    unit_boom, unit_arm = _unit_linkages(linkage)
    b0 = unit_boom.gravity_n(y_boom_m, y_arm_m)[which]
    return b0, unit_arm.gravity_n(y_boom_m, y_arm_m)[which] - linkage.boom_m * b0


@functools.lru_cache(maxsize=8)
def _unit_linkages(linkage: BoomArm) -> tuple[BoomArm, BoomArm]:
    """The geometry with a unit mass moment on the boom's elevation, and on the arm's direction
    (which also rides on the elbow): built once per geometry, not per state."""
    return (replace(linkage, boom_mass_kg=1.0, boom_com_m=1.0, arm_mass_kg=0.0),
            replace(linkage, boom_mass_kg=0.0, arm_mass_kg=1.0, arm_com_m=1.0))
