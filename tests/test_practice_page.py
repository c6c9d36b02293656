"""Practice mode in a real browser (Debian's headless Chromium), driven by a synthetic gamepad in
the page: the glove closes on the foam, T_r rises past T_s, the page asks for rumble and scores
the grasp; then the input stops, or the tab is hidden, and the slave must stop. (The 3-D view is
read back and checked during the demos' own browser tests: tests/scene3d.py.)
"""

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from conftest import (ENV, free_can_port, free_tcp_port, have_browser, open_page, plain_zenoh_config, start_browser,
                      wait_for)

selenium = pytest.importorskip("selenium", reason="selenium is not installed")
pytestmark = [pytest.mark.long,
              pytest.mark.skipif(not have_browser(), reason="needs Debian's chromium and chromium-driver "
                                                            "(apt-get install chromium chromium-driver)")]
ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "out" / "test-artifacts"


@pytest.fixture
def browser(tmp_path):
    driver = start_browser(tmp_path / "chromium")
    driver.set_window_size(1400, 1000)
    try:
        yield driver
    finally:
        driver.quit()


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
