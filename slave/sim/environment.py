"""The machine's surroundings: the ground under the glove, a wall in the swing's path, a lifted load.

- **Ground**: a horizontal plane ``ground_z_m`` below the boom's foot pin. When the glove's tip
  (``common.kinematics.BoomArm.tip_m``) goes below it, the ground pushes up with a spring and
  damper on the penetration, and resists dragging along it with Coulomb friction μ·N (smoothed
  near standstill). On the cylinders this is virtual work through the tip's Jacobian: a force
  (F_x, F_z) at the tip loads the boom and arm cylinders with −(F_x·∂x/∂y + F_z·∂z/∂y).
- **Wall**: met by the swing at stroke ``wall_swing_stroke_m`` (the swing's cylinder pushes the
  upper structure round; the wall is a spring in the swing's stroke from there on).
- **Load**: a mass held in the glove and off the ground, whose weight the linkage carries
  (``SimulatedMachine.payload_kg``, the concrete block's ``block_mass_kg`` once gripped).

All contacts are off by default positions that the paper's grasping scenario never reaches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.config import bounded, check_bounds
from common.kinematics import BoomArm


@dataclass(frozen=True, slots=True)
class Environment:
    ground_z_m: float = bounded(-1.6, -20.0, 20.0)  # the ground, from the boom's foot pin (z up)
    ground_n_per_m: float = bounded(4e5, 1e3, 1e9)  # soil stiffness under the glove
    ground_ns_per_m: float = bounded(2e4, 0.0, 1e8)
    ground_friction: float = bounded(0.5, 0.0, 2.0)  # μ, dragging the glove along the ground
    wall_swing_stroke_m: float = bounded(0.22, 0.0, 5.0)  # the swing's stroke where the wall is met
    wall_n_per_m: float = bounded(2e7, 1e3, 1e10)  # in the swing's stroke
    wall_ns_per_m: float = bounded(2e5, 0.0, 1e8)
    block_mass_kg: float = bounded(25.0, 0.0, 5000.0)  # the concrete block, when lifted

    def __post_init__(self) -> None:
        check_bounds(self)

    def ground_loads(self, linkage: BoomArm, y_boom_m: float, y_arm_m: float, v_boom_mps: float,
                     v_arm_mps: float) -> tuple[tuple[float, float], tuple[float, float], float]:
        """((boom, arm) loads, (boom, arm) stiffness, the normal force N) from the ground: loads
        resist extension (the cylinders' sign); each cylinder's stiffness is k·(∂z/∂y)²."""
        x, z = linkage.tip_m(y_boom_m, y_arm_m)
        depth = self.ground_z_m - z
        if depth <= 0.0:
            return (0.0, 0.0), (0.0, 0.0), 0.0
        h = 1e-4
        jx, jz = [], []
        for db, da in ((h, 0.0), (0.0, h)):
            x1, z1 = linkage.tip_m(y_boom_m + db, y_arm_m + da)
            x0, z0 = linkage.tip_m(y_boom_m - db, y_arm_m - da)
            jx.append((x1 - x0) / (2.0 * h))
            jz.append((z1 - z0) / (2.0 * h))
        vx = jx[0] * v_boom_mps + jx[1] * v_arm_mps
        vz = jz[0] * v_boom_mps + jz[1] * v_arm_mps
        normal = max(0.0, self.ground_n_per_m * depth - self.ground_ns_per_m * vz)
        drag = -self.ground_friction * normal * math.tanh(vx / 0.005)  # Coulomb, smooth through 0
        loads = (-(drag * jx[0] + normal * jz[0]), -(drag * jx[1] + normal * jz[1]))
        return loads, (self.ground_n_per_m * jz[0] ** 2, self.ground_n_per_m * jz[1] ** 2), normal

    def wall_load(self, y_swing_m: float, v_swing_mps: float) -> tuple[float, float, float]:
        """(load, stiffness, damping) of the wall on the swing cylinder."""
        into = y_swing_m - self.wall_swing_stroke_m
        if into <= 0.0:
            return 0.0, 0.0, 0.0
        return self.wall_n_per_m * into + self.wall_ns_per_m * max(0.0, v_swing_mps), self.wall_n_per_m, self.wall_ns_per_m
