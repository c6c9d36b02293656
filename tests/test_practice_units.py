"""Practice mode's pure parts: the page's sticks as an operator device, each grasp's score, and
the 3-D scene's geometry from the simulator's own kinematics."""

import json
import math

import pytest

from common.kinematics import swing_joint
from master.joystick_web import BadInput, WebSticks, parse_input
from slave.sim.plant import default_plant
from teleforce.practice.score import GraspScorer
from teleforce.tools import scene


def msg(seq=1, y=(0.2, 0.0, 0.0, 0.0), enable=True, estop=False, source="gamepad", obj="foam", **extra):
    return json.dumps({"seq": seq, "y_m": list(y), "enable": enable, "estop": estop, "source": source,
                       "object": obj, **extra}).encode()


@pytest.mark.parametrize("body, reason", [
    (b"{", "not json"), (b"[1]", "not an object"), (msg(seq=-1), "bad seq"), (msg(seq=True), "bad seq"),
    (msg(y=(0.1, 0.0, 0.0)), "bad y_m"), (msg(y=(2.0, 0, 0, 0)), "bad y_m"),
    (b'{"seq": 1, "y_m": [NaN, 0, 0, 0], "enable": true, "estop": false}', "bad y_m"),
    (msg(enable=1), "bad enable"), (msg(source="mouse"), "bad source"), (msg(obj="brick"), "bad object"),
])
def test_bad_input_is_named(body, reason):
    with pytest.raises(BadInput) as err:
        parse_input(body)
    assert err.value.reason == reason


def test_fresh_input_drives_and_stale_input_drops_the_enable():
    sticks = WebSticks(stale_s=0.25)
    assert sticks.read(0.0, 0.7).enable is False  # nothing from the page yet
    assert sticks.on_input(1.0, msg(seq=1)) is None
    op = sticks.read(1.1, 0.7)
    assert op.enable and op.y_m == (0.2, 0.0, 0.0, 0.0)
    op = sticks.read(1.26, 0.7)  # 0.26 s without a message
    assert not op.enable and op.y_m == (0.0,) * 4 and sticks.drops == 1
    assert sticks.on_input(1.3, msg(seq=2)) is None and sticks.read(1.3, 0.7).enable


def test_bad_and_old_messages_are_counted_and_change_nothing():
    sticks = WebSticks()
    sticks.on_input(0.0, msg(seq=5, y=(0.3, 0, 0, 0)))
    assert sticks.on_input(0.01, b"junk") == "not json: Expecting value: line 1 column 1 (char 0)"
    assert sticks.on_input(0.02, msg(seq=4, y=(-1.0, 0, 0, 0))) == "stale seq"
    assert sticks.read(0.03, 0.7).y_m[0] == 0.3
    assert sticks.rejected == {"not json": 1, "stale seq": 1} and sticks.accepted == 1


def test_a_hidden_page_drops_the_enable_at_once_and_asks_for_objects():
    sticks = WebSticks()
    sticks.on_input(0.0, msg(seq=1, obj="tyre"))
    assert sticks.read(0.01, 0.7).enable and sticks.wanted_object == "tyre"
    sticks.on_input(0.02, msg(seq=2, enable=False, source="stopped", obj="tyre"))
    assert not sticks.read(0.03, 0.7).enable and sticks.drops == 1


def grasp_samples():
    """A foam grasp: the forks touch at d 0.16, squeeze 40 mm (felt at 20 mm), the stick comes
    back at 30 mm, the forks open clear."""
    t, rows = 0.0, []
    for i in range(41):  # closing, 1 mm per cycle
        c = i / 1000
        rows.append((t, "foam", c, 0.16 - c, 100.0 + 20000 * c, 0.2 if c < 0.030 else 0.0,
                     0.3 if c >= 0.020 else 0.0, 20, "soft" if c >= 0.020 else "undetermined"))
        t += 0.01
    for _ in range(40):  # opened clear
        rows.append((t, "foam", 0.0, 0.2, 0.0, -0.3, 0.0, 1, "none"))
        t += 0.01
    return rows


def test_a_grasp_is_scored_as_the_paper_judges_one():
    scorer = GraspScorer(t_s=0.17, clear_s=0.3)
    scores = [s for row in grasp_samples() if (s := scorer.update(*row, control="improved")) is not None]
    assert len(scores) == 1
    s = scores[0]
    # contact at c = 0.001 (d 0.159): felt at c = 0.020, 19 mm on and 19 × 20 N of force later
    assert s.felt and s.felt_closing_mm == pytest.approx(19.0) and s.felt_force_kn == pytest.approx(0.38)
    assert s.felt_compression_mm == 20.0 and s.stopped_compression_mm == 30.0 and s.max_compression_mm == 40.0
    assert (s.k_tm, s.object_class, s.peak_t_r, s.object) == (20, "soft", 0.3, "foam")


def test_another_object_ends_the_grasp():
    scorer = GraspScorer(t_s=0.17)
    scorer.update(0.0, "tyre", 0.01, 0.3, 500.0, 0.2, 0.0, 1, "undetermined", "conventional")
    s = scorer.update(0.01, "foam", 0.0, 0.7, 0.0, 0.0, 0.0, 1, "none", "conventional")
    assert s is not None and s.object == "tyre" and not s.felt and s.object_class == "undetermined"


def test_the_scene_poses_through_the_simulators_kinematics():
    plant = default_plant()
    y = (0.05, 0.2, 0.3, 0.1)
    p = scene.pose(plant, y, model_d_m=0.3)
    assert (p["boom_rad"], p["arm_rad"]) == plant.boom_arm.angles_rad(0.3, 0.1)
    assert p["swing_rad"] == swing_joint().angle_rad(0.2) and p["d_m"] == plant.linkage.finger_distance_m(0.05)
    # the forks' angle gives d back as the chord of the forks
    assert 2 * plant.linkage.fork_length_m * math.sin(p["forks_rad"] / 2) == pytest.approx(p["d_m"], abs=1e-12)
    assert 2 * plant.linkage.fork_length_m * math.sin(p["model_forks_rad"] / 2) == pytest.approx(0.3, abs=1e-12)
    geo = scene.describe(plant)
    assert set(geo["objects"]) == {"concrete", "tyre", "foam"}
    assert geo["objects"]["foam"]["width_m"] == plant.foam.width_m
    assert geo["wall_rad"] == swing_joint().angle_rad(plant.environment.wall_swing_stroke_m)


def test_the_swing_turns_the_body_either_way_over_its_stroke():
    j = swing_joint()
    assert math.degrees(j.angle_rad(0.0)) == pytest.approx(-37.0, abs=0.1)
    assert abs(j.angle_rad(0.125)) < 1e-3 and math.degrees(j.angle_rad(0.25)) > 45


def test_the_page_needs_nothing_from_the_network_and_serves_nothing_outside_web():
    import re

    from teleforce.tools.display import PAGE, WEB, web_file

    for path in (PAGE, WEB / "space.js", WEB / "practice.js"):
        assert not re.search(r"(?<![\w/])(https?:)?//[a-z0-9.-]+\.[a-z]{2,}", path.read_text()), path  # no URL off this server
    assert web_file("three/three.module.min.js") is not None and web_file("three/OrbitControls.js") is not None
    assert web_file("../display.py") is None and web_file("/etc/passwd") is None and web_file("nope.js") is None


def test_practice_refuses_a_page_open_to_the_network_unless_asked(capsys):
    from teleforce.cli import main

    assert main(["practice", "--http-host", "0.0.0.0"]) == 2
    err = capsys.readouterr().err
    assert "anyone who reaches this address" in err and "--allow-remote" in err
    assert main(["practice", "--stale-s", "0"]) == 2
    assert "--stale-s must be > 0" in capsys.readouterr().err
