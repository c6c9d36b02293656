"""The virtual space in 3-D and practice mode, in a real browser (Debian's headless Chromium).

The scripted demo runs while the test reads back, from the three.js meshes themselves, where the
page posed the swing, boom, arm and forks, and compares them with the strokes' kinematics
computed here from the state the page drew; the grasped object's colour must follow the
classifier. Practice mode is driven by a scripted input source in the page: the glove closes on
the foam, T_r rises past T_s, the page asks for rumble and scores the grasp; then the input stops
and the slave must stop.
"""

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from common.kinematics import swing_joint
from conftest import (ENV, free_can_port, free_tcp_port, have_browser, open_page, plain_zenoh_config, start_browser,
                      wait_for)
from slave.sim.plant import default_plant

selenium = pytest.importorskip("selenium", reason="selenium is not installed")
pytestmark = [pytest.mark.long,
              pytest.mark.skipif(not have_browser(), reason="needs Debian's chromium and chromium-driver "
                                                            "(apt-get install chromium chromium-driver)")]
ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "out" / "test-artifacts"
PINK, RED = "#ff8fc7", "#d62828"
CLASS_COLOURS = {"soft": PINK, "hard": RED, "undetermined": "#bdbdbd"}


@pytest.fixture
def browser(tmp_path):
    driver = start_browser(tmp_path / "chromium")
    driver.set_window_size(1400, 1000)
    try:
        yield driver
    finally:
        driver.quit()


def expected_pose(y):
    """The angles and the glove's place from the strokes, through the simulator's own kinematics."""
    plant = default_plant()
    theta1, psi = plant.boom_arm.angles_rad(y[2], y[3])
    x, z = plant.boom_arm.tip_m(y[2], y[3])
    swing = swing_joint().angle_rad(y[1])
    axis = -0.35  # the swing axis behind the foot pin (teleforce.tools.scene)
    r = x - axis
    return {"swing_rad": swing, "boom_rad": theta1, "arm_rad": psi, "forks_rad": plant.linkage.opening_rad(y[0]),
            "glove_world_m": [axis + r * math.cos(swing), r * math.sin(swing), z]}


def close(measured, expected, rel=0.01, floor=1e-3):
    return abs(measured - expected) <= rel * abs(expected) + floor


@pytest.mark.parametrize("scenario", ["paper", "work"])
def test_the_3d_scene_follows_the_strokes_and_the_classifier_during_the_scripted_demo(browser, tmp_path, scenario):
    """paper: the grasps, the objects coloured by the classifier; work: every stick, swing and boom
    over much of their range (the wall, the ground, the lifted block)."""
    http, port, can_port = free_tcp_port(), free_tcp_port(), free_can_port()
    demo = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "demo", "--out", str(tmp_path / "demo"), "--quiet",
                             "--scenario", scenario, "--http-port", str(http), "--port", str(port),
                             "--can-port", str(can_port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, env=ENV)
    seen_colours: dict[tuple[str, str], int] = {}
    checked, worst, shot = 0, 0.0, False
    span = {key: [math.inf, -math.inf] for key in ("swing_rad", "boom_rad", "arm_rad", "forks_rad")}
    try:
        assert open_page(browser, f"http://127.0.0.1:{http}/", 30), "the demo's display never loaded"
        wait_for(lambda: browser.execute_script("return document.getElementById('view3d').dataset.ready") == "true",
                 20, "the 3-D view to start")
        while demo.poll() is None:
            scene = browser.execute_script("return window.scene3d.read()")
            if scene["y_s_m"] is not None:
                want = expected_pose(scene["y_s_m"])
                for key in span:
                    assert close(scene[key], want[key]), (key, scene[key], want[key], scene["y_s_m"])
                    worst = max(worst, abs(scene[key] - want[key]) / max(abs(want[key]), 1e-3))
                    span[key] = [min(span[key][0], want[key]), max(span[key][1], want[key])]
                for got, exp in zip(scene["glove_world_m"], want["glove_world_m"]):
                    assert abs(got - exp) <= 0.01 * 2.8, (scene["glove_world_m"], want["glove_world_m"])  # 1 % of reach
                checked += 1
            obj = scene["object"]
            if obj is not None:
                cls = obj["object_class"]
                if cls in CLASS_COLOURS:
                    assert obj["colour"] == CLASS_COLOURS[cls], obj
                seen_colours[(obj["name"], obj["colour"])] = seen_colours.get((obj["name"], obj["colour"]), 0) + 1
                felt = float(browser.execute_script("return document.getElementById('tr-val').textContent")) >= 0.17
                if obj["name"] == "foam" and obj["colour"] == PINK and felt and not shot:
                    ARTIFACTS.mkdir(parents=True, exist_ok=True)
                    browser.save_screenshot(str(ARTIFACTS / "display-3d.png"))  # the README's picture
                    shot = True
                    assert obj["drawn_width_m"] == pytest.approx(0.16 - obj["compression_m"], abs=1e-6)
            time.sleep(0.25)
    finally:
        if demo.poll() is None:
            demo.send_signal(signal.SIGINT)
        demo.wait(timeout=60)
    ranges = ", ".join(f"{k[:-4]} {math.degrees(lo):.1f}..{math.degrees(hi):.1f}°" for k, (lo, hi) in span.items())
    print(f"\n  3-D scene ({scenario}): {checked} poses read back, worst angle error {100 * worst:.2g} % of the "
          f"kinematics; {ranges}; colours seen {sorted(seen_colours)}")
    assert demo.returncode == 0
    assert checked >= 40
    if scenario == "paper":
        assert ("concrete", RED) in seen_colours, seen_colours  # hard
        assert ("tyre", PINK) in seen_colours and ("foam", PINK) in seen_colours, seen_colours  # soft
        assert shot, "the foam was never seen squeezed and pink"
    else:
        assert span["swing_rad"][1] - span["swing_rad"][0] > math.radians(10), span
        assert span["boom_rad"][1] - span["boom_rad"][0] > math.radians(5), span
    resources = browser.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert resources and all(r.startswith(f"http://127.0.0.1:{http}/") for r in resources), resources  # no network


class SlaveWatch:
    """The slave's state as any Zenoh client sees it: when it last said running, when it stopped."""

    def __init__(self, endpoint):
        self.session = zenoh.open(plain_zenoh_config(endpoint))
        self.lock = threading.Lock()
        self.safety, self.faults, self.changed_at = None, [], 0.0
        self.session.declare_subscriber("teleforce/ex5/state", self._on)

    def _on(self, sample):
        state = msgpack.unpackb(sample.payload.to_bytes())
        with self.lock:
            if state["safety"] != self.safety:
                self.changed_at = time.time()  # the host's clock, as the page's Date.now()
            self.safety, self.faults = state["safety"], state["faults"]

    def now(self):
        with self.lock:
            return self.safety, list(self.faults), self.changed_at

    def close(self):
        self.session.close()


CLOSE_ON_THE_FOAM = """
// A synthetic gamepad behind the Gamepad API (standard mapping: axes[2] the right stick's x, the
// glove; buttons[4] LB, the enabling device), held by a trained hand: release, enable at centre,
// then the glove stick; after a dropped enable (the page's input stale on a busy host) release and
// press again at centre. Its vibrationActuator logs the rumble the page asks for.
window.gloveStick = 0.12;
window.rumbleLog = [];
const t0 = performance.now();
function hand(t) {
  if (t < 1.0) return [0, false];
  if (t < 2.0) return [0, true];
  const input = window.lastPractice && window.lastPractice.input;
  if (input && input.need_reenable && window.reenableAt === undefined) window.reenableAt = t;
  if (window.reenableAt !== undefined) {
    if (t - window.reenableAt < 0.3) return [0, false];
    if (t - window.reenableAt < 1.0) return [0, true];
    window.reenableAt = undefined;
  }
  if (input && input.awaits_centre) return [0, true];  // the slave waits for the sticks at centre
  return [window.gloveStick, true];
}
const pad = {
  connected: true, id: "synthetic pad (standard mapping)",
  get axes() { return [0, 0, hand((performance.now() - t0) / 1000)[0], 0]; },
  get buttons() {
    const enable = hand((performance.now() - t0) / 1000)[1];
    return Array.from({length: 17}, (_, i) => ({pressed: i === 4 && enable, value: i === 4 && enable ? 1 : 0}));
  },
  vibrationActuator: {playEffect(type, params) {
    window.rumbleLog.push([type, params.strongMagnitude, params.weakMagnitude]);
    return Promise.resolve("complete");
  }},
};
navigator.getGamepads = () => [pad];
"""


def test_practice_mode_feels_and_scores_the_foam_and_stops_when_the_input_stops_or_hides(browser, tmp_path):
    http, port, can_port = free_tcp_port(), free_tcp_port(), free_can_port()
    out = tmp_path / "practice"
    practice = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "practice", "--out", str(out), "--http-port",
                                 str(http), "--port", str(port), "--can-port", str(can_port)],
                                stdout=(tmp_path / "practice.log").open("w"), stderr=subprocess.STDOUT, env=ENV)
    watch = None
    try:
        assert open_page(browser, f"http://127.0.0.1:{http}/", 30), "the practice page never loaded"
        watch = SlaveWatch(f"tcp/127.0.0.1:{port}")
        wait_for(lambda: browser.execute_script("return !!window.teleforceInput"), 20, "the practice input layer")
        browser.execute_script(CLOSE_ON_THE_FOAM)
        wait_for(lambda: watch.now()[0] == "running", 20, "the slave running on the page's enable")

        def felt():
            return browser.execute_script("return [window.teleforceInput.read(), window.scene3d.read().object, "
                                          "window.rumbleLog.slice(-1)[0] || null]")

        sample = []
        wait_for(lambda: (sample.append(felt()) or sample[-1][0]["rumble"] > 0), 40, "T_r past T_s on the foam")
        page, obj, rumble = sample[-1]  # the page's T_r and the rumble it asked for, read together
        t_r, t_s = page["t_r"], 0.17
        assert page["source"] == "gamepad"
        assert t_r >= t_s and page["rumble"] == pytest.approx(min(1, 0.25 + 0.75 * (t_r - t_s) / (1 - t_s)))
        assert rumble == ["dual-rumble", page["rumble"], page["rumble"]]  # asked of the pad's actuator
        assert page["cues"] >= 1 and obj["name"] == "foam"
        browser.execute_script("window.gloveStick = 0.0")  # the learner stops closing ...
        time.sleep(1.0)
        browser.execute_script("window.gloveStick = -0.5")  # ... and opens the glove off the foam
        wait_for(lambda: int(browser.execute_script("return document.body.dataset.scores || 0")) >= 1, 30,
                 "the grasp's score on the page")
        score = json.loads(browser.execute_script(
            "return JSON.stringify((window.lastPractice || {}).scores || [])"))[0]
        assert score["object"] == "foam" and score["felt"] and score["object_class"] == "soft", score
        assert 0 < score["felt_closing_mm"] < score["stopped_compression_mm"] + 10, score
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "practice.png"))
        browser.execute_script("window.gloveStick = 0.0")
        stops = {}
        for how in ("input stops", "tab hidden"):
            wait_for(lambda: watch.now()[0] == "running", 20, "the slave running (re-enabled at centre)")
            time.sleep(0.5)
            if how == "input stops":
                browser.execute_script("window.teleforceInput.stop()")  # as a closed socket: silence
            else:
                browser.switch_to.new_window("tab")  # the practice tab goes to the background
            wait_for(lambda: watch.now()[0] == "stopped", 3, f"the slave to stop ({how})")
            safety, faults, at = watch.now()
            if how == "tab hidden":
                browser.close()
                browser.switch_to.window(browser.window_handles[0])
            stops[how] = at - browser.execute_script("return window.teleforceInput.read().stoppedAt") / 1000
            assert "enable_released" in faults, (how, faults)
            browser.execute_script("window.teleforceInput.resume()")  # the hand re-enables at centre
        print(f"\n  practice: T_r {t_r:.2f} → rumble {page['rumble']:.2f}; score {score}; the slave stopped "
              + ", ".join(f"{1000 * s:.0f} ms after the {how}" for how, s in stops.items()))
        # the master drops the enable once the input is 0.25 s old (at once when the page says it
        # is hidden), and the slave stops on it; were the master silent too, the slave's command
        # timeout (at most 0.5 s) would stop it
        assert all(s <= 0.25 + 0.5 for s in stops.values()), stops
    finally:
        if watch is not None:
            watch.close()
        practice.send_signal(signal.SIGINT)
        practice.wait(timeout=30)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scores"] and summary["scores"][0]["object"] == "foam"
    assert summary["input"]["drops"] >= 1
