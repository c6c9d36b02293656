"""`teleforce demo --scenario work`: the whole machine felt live.

The simulated machine, the slave and the master as their own processes (with the recorder and
the display), the simulated operator on every stick: the ground is felt on the boom, the wall on
the swing, the lifted block on the boom; each axis's T_r is in the reaction messages, the
timeline and the display.
"""

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.axes import AXES
from conftest import ENV, free_can_port, free_tcp_port, have_browser, open_page, start_browser
from scene3d import SCENE_JS, SceneCheck, foreign_resources

ARTIFACTS = Path(__file__).resolve().parent.parent / "out" / "test-artifacts"
FELT = 0.17
WORK_AXES = ("swing", "boom", "arm")


def _watch_work(proc, http_port, profile):
    """A browser on the display while the demo runs: the largest |T_r| each work gauge showed, the
    3-D view read back and checked every fifth reading (``scene3d.SceneCheck``), and any resource
    the page fetched from elsewhere than the display's server."""
    peaks, scene = dict.fromkeys(WORK_AXES, 0.0), SceneCheck()
    driver = start_browser(profile)
    driver.set_window_size(1400, 1000)
    try:
        open_page(driver, f"http://127.0.0.1:{http_port}/")
        gauges = ", ".join(f"document.getElementById('tr-{a}-val').textContent" for a in WORK_AXES)
        read, with_scene = f"return [{gauges}]", f"return [{gauges}, {SCENE_JS}]"
        polls = 0
        while proc.poll() is None:
            polls += 1
            try:  # one call for the three gauges: a brief contact is not missed between them
                got = driver.execute_script(with_scene if polls % 5 == 0 else read)
            except Exception:  # a page busy past the driver's patience, or the display gone at the end
                time.sleep(0.2)
                continue
            if len(got) > len(WORK_AXES):
                scene.observe(got[-1], driver)
            values = {a: abs(float(v)) for a, v in zip(WORK_AXES, got)}
            for a, v in values.items():
                peaks[a] = max(peaks[a], v)
            if values["boom"] >= FELT and not (ARTIFACTS / "work-display-boom.png").exists():
                ARTIFACTS.mkdir(parents=True, exist_ok=True)
                driver.save_screenshot(str(ARTIFACTS / "work-display-boom.png"))
            time.sleep(0.05)
        foreign = foreign_resources(driver, http_port)
    finally:
        driver.quit()
    return peaks, scene, foreign


@pytest.fixture(scope="module")
def work_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("work")
    http_port = free_tcp_port()
    proc = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "demo", "--scenario", "work", "--out", str(out),
                             "--port", str(free_tcp_port()), "--can-port", str(free_can_port()),
                             "--http-port", str(http_port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
    peaks = _watch_work(proc, http_port, out / "chromium") if have_browser() else None
    stdout, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, stdout[-3000:]
    return json.loads((out / "summary.json").read_text()), out, stdout, peaks


def test_every_contact_is_felt_live(work_demo):
    """The live run's contacts, as the offline run's. Free motion is reported, not bounded here:
    live, the velocity estimate carries the host's scheduling jitter (stroke frames stamped on
    arrival), which the offline calibration does not see (docs/machine.md)."""
    summary, out, stdout, _ = work_demo
    work = summary["work"]
    assert work["axes_enabled"] == list(AXES)
    assert set(work["free_motion_max_T"]) == set(AXES)
    print(f"\n  live free motion, largest T per axis: {work['free_motion_max_T']}")
    contacts = {c["name"]: c for c in work["contacts"]}
    assert {n: (c["axis"], c["felt"]) for n, c in contacts.items()} == {
        "ground": ("boom", True), "wall": ("swing", True), "block": ("boom", True)}, contacts
    assert "T_r g" in stdout and "felt" in stdout  # the per-axis status line, the printed contacts


def test_the_timeline_has_every_axis_and_the_ground_pushes_the_boom(work_demo):
    _, out, _, _ = work_demo
    with open(out / "timeline.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {f"{a}_T_r" for a in AXES} <= set(rows[0])
    ground = [float(r["boom_T_r"]) for r in rows if r["phase"] == "ground"]
    assert ground and max(abs(t) for t in ground) >= FELT
    assert len([r for r in rows if r["phase"] == "free"]) > 1000


def test_the_reaction_messages_carry_every_axis(work_demo):
    from mcap.reader import make_reader

    _, out, _, _ = work_demo
    t_r = []
    with open(out / "run.mcap", "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages(topics=["teleforce/ex5/reaction"]):
            t_r.append(json.loads(message.data)["t_r"])
    assert len(t_r) > 3000 and all(len(t) == len(AXES) for t in t_r)  # a reaction per state, 100 Hz over 42 s
    for axis in (AXES.index("swing"), AXES.index("boom")):
        assert max(abs(t[axis]) for t in t_r) >= FELT


def test_the_fail_safe_counts_every_stop_and_nothing_is_rejected(work_demo):
    """As in the paper's demo: a trip depends on the host's load (a stall of 100 ms trips the
    command watchdog), so the count is checked against the event log; the operator's letting go
    at the end is the last stop and not a fail-safe event."""
    from test_integration_demo import _running_to_stopped

    summary, out, _, _ = work_demo
    events = (out / "events.log").read_text().splitlines()
    trips, last = _running_to_stopped(events)
    assert "enable_released" in last and summary["failsafe_events"] == trips - 1, events
    assert summary["rejected"] == {"master": {}, "slave": {}}


@pytest.mark.skipif(not have_browser(), reason="needs selenium and Debian's chromium and chromium-driver")
def test_the_display_shows_each_axis_reaction(work_demo):
    peaks = work_demo[3][0]
    assert peaks["boom"] >= FELT and peaks["swing"] >= FELT, peaks
    assert (ARTIFACTS / "work-display-boom.png").exists()


@pytest.mark.skipif(not have_browser(), reason="needs selenium and Debian's chromium and chromium-driver")
def test_the_3d_view_follows_every_stick(work_demo):
    """Read back from the three.js meshes through the work scenario (each pose within 1 % of the
    kinematics, checked as read): swing and boom over much of their range; nothing from the network."""
    _, scene, foreign = work_demo[3]
    print("\n" + scene.line("work"))
    assert not scene.errors, scene.errors
    assert scene.checked >= 40, scene.line("work")
    assert scene.span_deg("swing_rad") > 10 and scene.span_deg("boom_rad") > 5, scene.line("work")
    assert not foreign, foreign
