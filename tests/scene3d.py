"""The display's 3-D view read back from its three.js meshes (``window.scene3d.read()``) while a
demo runs, and checked against the simulator's own kinematics computed here from the strokes the
page drew; the grasped object's colour must follow the classifier. The demos' browser watchers
(test_integration_demo, test_integration_work) feed every reading to one ``SceneCheck``."""

import math
from pathlib import Path

from common.kinematics import swing_joint
from slave.sim.plant import default_plant
from teleforce.tools.scene import SWING_AXIS_BEHIND_PIN_M

ARTIFACTS = Path(__file__).resolve().parent.parent / "out" / "test-artifacts"
PINK, RED = "#ff8fc7", "#d62828"
CLASS_COLOURS = {"soft": PINK, "hard": RED, "undetermined": "#bdbdbd"}
SCENE_JS = "(window.scene3d ? window.scene3d.read() : null)"  # an expression, read beside what a watcher reads
PLANT = default_plant()


def expected_pose(y):
    """The angles and the glove's place from the strokes, through the simulator's own kinematics."""
    theta1, psi = PLANT.boom_arm.angles_rad(y[2], y[3])
    x, z = PLANT.boom_arm.tip_m(y[2], y[3])
    swing = swing_joint().angle_rad(y[1])
    axis = -SWING_AXIS_BEHIND_PIN_M  # the swing axis, behind the boom's foot pin
    r = x - axis
    return {"swing_rad": swing, "boom_rad": theta1, "arm_rad": psi, "forks_rad": PLANT.linkage.opening_rad(y[0]),
            "glove_world_m": [axis + r * math.cos(swing), r * math.sin(swing), z]}


def close(measured, expected, rel=0.01, floor=1e-3):
    return abs(measured - expected) <= rel * abs(expected) + floor


class SceneCheck:
    """Every reading checked as it comes, its misses kept (``errors``, each naming the pose or the
    object) rather than raised, so a watcher inside a fixture keeps watching; what was seen is kept
    for the test's own assertions once the demo is over."""

    def __init__(self, shot: str | None = None) -> None:
        self.shot_path = ARTIFACTS / shot if shot else None
        self.checked, self.worst, self.shot = 0, 0.0, False
        self.colours: dict[tuple[str, str], int] = {}
        self.span = {key: [math.inf, -math.inf] for key in ("swing_rad", "boom_rad", "arm_rad", "forks_rad")}
        self.errors: list[str] = []

    def observe(self, scene, driver) -> None:
        try:
            self._observe(scene, driver)
        except AssertionError as exc:
            if len(self.errors) < 5:
                self.errors.append(repr(exc.args))

    def _observe(self, scene, driver) -> None:
        if scene is None:
            return
        if scene["y_s_m"] is not None:
            want = expected_pose(scene["y_s_m"])
            for key, span in self.span.items():
                assert close(scene[key], want[key]), (key, scene[key], want[key], scene["y_s_m"])
                self.worst = max(self.worst, abs(scene[key] - want[key]) / max(abs(want[key]), 1e-3))
                span[:] = [min(span[0], want[key]), max(span[1], want[key])]
            for got, exp in zip(scene["glove_world_m"], want["glove_world_m"]):
                assert abs(got - exp) <= 0.01 * 2.8, (scene["glove_world_m"], want["glove_world_m"])  # 1 % of reach
            self.checked += 1
        obj = scene["object"]
        if obj is None:
            return
        if obj["object_class"] in CLASS_COLOURS:
            assert obj["colour"] == CLASS_COLOURS[obj["object_class"]], obj
        key = (obj["name"], obj["colour"])
        self.colours[key] = self.colours.get(key, 0) + 1
        if obj["name"] == "foam" and obj["colour"] == PINK and obj["compression_m"] > 0.005:
            assert abs(obj["drawn_width_m"] - (0.16 - obj["compression_m"])) <= 1e-6, obj  # squeezed as simulated
            if self.shot_path is not None and not self.shot:
                self.shot_path.parent.mkdir(parents=True, exist_ok=True)
                driver.save_screenshot(str(self.shot_path))  # the foam squeezed and pink, for the eye
                self.shot = True

    def span_deg(self, key: str) -> float:
        lo, hi = self.span[key]
        return math.degrees(hi - lo) if hi >= lo else 0.0

    def line(self, what: str) -> str:
        ranges = ", ".join(f"{k[:-4]} {math.degrees(lo):.1f}..{math.degrees(hi):.1f}°"
                           for k, (lo, hi) in self.span.items())
        return (f"  3-D scene ({what}): {self.checked} poses read back, worst angle error {100 * self.worst:.2g} % "
                f"of the kinematics; {ranges}; colours seen {sorted(self.colours)}")


def foreign_resources(driver, http_port: int) -> list[str]:
    """The page's resources that did not come from the display's own server (none may)."""
    resources = driver.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    return [r for r in resources if not r.startswith(f"http://127.0.0.1:{http_port}/")]
