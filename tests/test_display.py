"""The display in a real browser (Debian's headless Chromium through Selenium), fed over Zenoh.

A slave and a simulated machine with the foam between the forks, a master driven by lines, the
display: the page must colour the object soft (pink) during the grasp, stop the machine with its
e-stop button (valves neutral on the CAN bus), and show the alarm when the slave is killed; with
control mediated it draws the fork where the master's local model has it beside the measured one.
"""

import contextlib
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import (ENV, CanRecorder, free_can_port, free_tcp_port, have_browser, open_page, start_browser,
                      wait_for)

selenium = pytest.importorskip("selenium", reason="selenium is not installed")
pytestmark = pytest.mark.skipif(not have_browser(),
                                reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)")
ARTIFACTS = Path(__file__).resolve().parent.parent / "out" / "test-artifacts"


@pytest.fixture
def browser(tmp_path):
    driver = start_browser(tmp_path / "chromium")
    try:
        yield driver
    finally:
        driver.quit()


@contextlib.contextmanager
def rig(processes, browser, tmp_path, *master_args):
    """Slave, simulated machine (foam between the forks), display and a line-driven master; the
    page loaded, the machine enabled at centre and the stick out at 0.3."""
    from selenium.webdriver.common.by import By

    port, can_port, http = free_tcp_port(), free_can_port(), free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    bus = CanRecorder(can_port)
    log = open(tmp_path / "master.log", "w")
    master = None
    try:
        processes.start("slave", "slave", "--listen", endpoint, "--can-port", str(can_port))
        processes.start("sim", "sim", "--connect", endpoint, "--can-port", str(can_port), "--object", "foam")
        processes.start("display", "display", "--connect", endpoint, "--http-port", str(http))
        master = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "master", "--operator", "lines", "--connect",
                                   endpoint, *master_args], stdin=subprocess.PIPE, stdout=log,
                                  stderr=subprocess.STDOUT, text=True, env=ENV)
        time.sleep(2.0)
        # The display listens only once its interpreter has started: a loaded host can take longer.
        assert open_page(browser, f"http://127.0.0.1:{http}/"), "the display's page never loaded"
        body = browser.find_element(By.TAG_NAME, "body")
        wait_for(lambda: body.get_attribute("data-safety") != "no-link", 15, "the page to get the state")
        for line in ("stick 0", "enable 0"):
            master.stdin.write(line + "\n")
        master.stdin.flush()
        time.sleep(0.5)
        master.stdin.write("enable 1\n")  # enable with the stick at centre, then move it
        master.stdin.flush()
        wait_for(lambda: body.get_attribute("data-safety") == "running", 10, "the machine running")
        master.stdin.write("stick 0.3\n")
        master.stdin.flush()
        yield body, bus
    finally:
        if master is not None:
            master.kill()
            master.wait()
        log.close()
        bus.close()


def test_display_shows_the_grasp_stops_the_machine_and_raises_the_alarm(processes, browser, tmp_path):
    from selenium.webdriver.common.by import By

    with rig(processes, browser, tmp_path) as (body, bus):
        obj = browser.find_element(By.ID, "object")
        wait_for(lambda: obj.get_attribute("data-object-class") == "soft", 30, "the foam to show soft")
        assert obj.get_attribute("fill") == "#ff8fc7"  # pink
        assert browser.find_element(By.ID, "model-fork").get_attribute("visibility") == "hidden"  # no local model
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "display-foam-soft.png"))
        assert body.get_attribute("data-safety") == "running"

        t0 = time.time()
        browser.find_element(By.ID, "estop").click()
        wait_for(lambda: bus.first("VALVE_CMD", t0, lambda v: all(
            v[f"{a}_spool"] == 0.0 for a in ("glove", "swing", "boom", "arm"))) is not None, 2, "neutral valves")
        wait_for(lambda: body.get_attribute("data-safety") == "stopped", 3, "the page to show the stop")
        assert "estop_remote" in browser.find_element(By.ID, "banner").get_attribute("textContent")
        browser.save_screenshot(str(ARTIFACTS / "display-estop.png"))

        processes.procs["slave"][0].kill()
        wait_for(lambda: body.get_attribute("data-safety") == "no-link", 5, "the alarm when the slave is gone")
        assert "LINK LOST" in browser.find_element(By.ID, "banner").get_attribute("textContent")
        browser.save_screenshot(str(ARTIFACTS / "display-link-lost.png"))


def test_display_shows_the_mediated_model_fork_beside_the_measured_one(processes, browser, tmp_path):
    from selenium.webdriver.common.by import By

    with rig(processes, browser, tmp_path, "--control", "mediated") as (body, _):
        ghost = browser.find_element(By.ID, "model-fork")
        wait_for(lambda: ghost.get_attribute("visibility") == "visible", 30, "the model's fork on the page")
        text = browser.find_element(By.ID, "model-d").get_attribute("textContent")
        measured, model = (int(v) for v in text.replace(" mm", "").split(" / "))
        assert 0 <= model <= 760 and 0 <= measured <= 760, text
        # the 3-D view draws the model's forks beside the measured ones too
        wait_for(lambda: browser.execute_script("return !!window.scene3d && window.scene3d.read().model_fork"), 10,
                 "the model's forks in the 3-D view")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "display-mediated.png"))
