"""The virtual space's geometry, from the simulator's own definitions, for the display's 3-D page.

The page re-types no kinematics: ``describe`` gives it the machine's fixed dimensions once
(``/scene``), and ``pose`` turns each state's strokes into the angles the meshes take, through the
functions the simulator moves by (``common.kinematics``, ``slave.geometry``). Frames: the boom's
foot pin at the origin, x forward, z up (the linkage's side view), turned about the swing axis
behind the pin.
"""

from __future__ import annotations

from common.axes import ARM, BOOM, GLOVE, SWING
from common.kinematics import swing_joint
from slave.sim.plant import MachineConfig

SWING_AXIS_BEHIND_PIN_M = 0.35  # the upper structure turns about a vertical axis this far behind the foot pin
TRACK_LENGTH_M, TRACK_WIDTH_M, TRACK_HEIGHT_M = 1.6, 1.0, 0.35  # the undercarriage, on the ground
BODY_SIZE_M = (1.3, 1.0, 0.9)  # the upper structure (length, width, height), its front at the pin
WALL_RADIUS_M = 2.6  # how far from the swing axis the wall stands, where the swing meets it


def describe(plant: MachineConfig) -> dict:
    """The machine's fixed dimensions and its surroundings, in metres and radians."""
    env = plant.environment
    objects = {}
    for name, obj in plant.objects().items():
        size = getattr(obj, "size_m", None)
        objects[name] = {"width_m": obj.width_m,
                         # the other two dimensions (a tyre: its tread's width, round about its axle)
                         "size_m": list(size) if size is not None else [obj.width_m, 0.2, obj.width_m],
                         "across": getattr(obj, "across", 0), "round": size is None}
    return {"boom_m": plant.boom_arm.boom_m, "arm_m": plant.boom_arm.arm_m,
            "fork_length_m": plant.linkage.fork_length_m, "ground_z_m": env.ground_z_m,
            "swing_axis_behind_pin_m": SWING_AXIS_BEHIND_PIN_M,
            "track_m": [TRACK_LENGTH_M, TRACK_WIDTH_M, TRACK_HEIGHT_M], "body_m": list(BODY_SIZE_M),
            "wall_rad": swing_joint().angle_rad(env.wall_swing_stroke_m), "wall_radius_m": WALL_RADIUS_M,
            "objects": objects}


def pose(plant: MachineConfig, y_s_m: list[float] | tuple[float, ...], model_d_m: float | None = None) -> dict:
    """The angles the meshes take at strokes ``y_s_m`` (glove, swing, boom, arm): the swing's turn,
    the boom's elevation θ₁ and the arm's direction ψ (both from horizontal), the angle Δθ between
    the forks, the finger distance d and the glove pivot (x, z) from the foot pin; with
    ``model_d_m`` (control mediated) the forks' angle where the master's model has them."""
    theta1, psi = plant.boom_arm.angles_rad(y_s_m[BOOM], y_s_m[ARM])
    tip_x, tip_z = plant.boom_arm.tip_m(y_s_m[BOOM], y_s_m[ARM])
    return {"y_s_m": list(y_s_m), "swing_rad": swing_joint().angle_rad(y_s_m[SWING]), "boom_rad": theta1,
            "arm_rad": psi, "forks_rad": plant.linkage.opening_rad(y_s_m[GLOVE]),
            "d_m": plant.linkage.finger_distance_m(y_s_m[GLOVE]), "tip_m": [tip_x, tip_z],
            "model_forks_rad": plant.linkage.opening_at_rad(model_d_m) if model_d_m is not None else None}

