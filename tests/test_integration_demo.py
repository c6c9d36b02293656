"""`teleforce demo`, as the README runs it: three real processes, the scenario live in real time.

Both controls run one after the other (each on its own Zenoh port and CAN bus, so that neither
loads the other's machine); the live result must agree with the offline experiment's: the foam
felt at far less closing with improved control, and k_tm foam > tyre > concrete = 1.
"""

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ENV, free_can_port, free_tcp_port, have_browser, open_page, start_browser
from master.scenario import TIMELINE_COLUMNS
from scene3d import PINK, RED, SCENE_JS, SceneCheck, foreign_resources

ARTIFACTS = Path(__file__).resolve().parent.parent / "out" / "test-artifacts"


def _watch_display(proc, http_port, profile, shots):
    """A browser on the demo's display while it runs: the classes the object showed, in order, the
    3-D view read back and checked all along (``scene3d.SceneCheck``), and any resource the page
    fetched from elsewhere than the display's server."""
    seen, scene = [], SceneCheck(shot="demo-display-3d.png")
    read = f"return [document.getElementById('object').getAttribute('data-object-class'), {SCENE_JS}]"
    driver = start_browser(profile)
    driver.set_window_size(1400, 1000)
    try:
        open_page(driver, f"http://127.0.0.1:{http_port}/")
        while proc.poll() is None:
            try:
                cls, drawn = driver.execute_script(read)
            except Exception:
                break  # the display has gone with the demo's end
            scene.observe(drawn, driver)
            if not seen or seen[-1] != cls:
                seen.append(cls)
                if cls == "soft" and not (shots / "demo-display-soft.png").exists():
                    shots.mkdir(parents=True, exist_ok=True)
                    driver.save_screenshot(str(shots / "demo-display-soft.png"))
            time.sleep(0.2)
        foreign = foreign_resources(driver, http_port)
    finally:
        driver.quit()
    return seen, scene, foreign


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    results = {}
    for control in ("improved", "conventional"):
        out = tmp_path_factory.mktemp(control)
        http_port = free_tcp_port()
        proc = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "demo", "--out", str(out), "--control",
                                 control, "--port", str(free_tcp_port()), "--can-port", str(free_can_port()),
                                 "--http-port", str(http_port)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
        seen = None
        # The browser watches the conventional run: the classifier colours the object in both
        # controls, and the improved run's timing-sensitive checks stay free of Chromium's load.
        if control == "conventional" and have_browser():
            seen = _watch_display(proc, http_port, out / "chromium", ARTIFACTS)
        stdout, _ = proc.communicate(timeout=240)
        assert proc.returncode == 0, stdout[-3000:]
        results[control] = (json.loads((out / "summary.json").read_text()), out, stdout, seen)
    return results


def test_summary_has_every_field(demos):
    for control, (summary, out, stdout, _) in demos.items():
        for obj in ("concrete", "tyre", "foam", "foam_stepwise"):
            entry = summary[control][obj]
            assert entry["felt_at"] is not None and {"k_tm", "class"} <= set(entry)
        rtt = summary["rtt_ms"]
        assert rtt["n"] > 1000 and 0 < rtt["p50"] <= rtt["p95"] <= rtt["p99"] <= rtt["max"]
        assert summary["commands_sent"] > 10000  # 250 Hz for the whole scenario
        assert 0 < summary["commands_applied"] <= summary["commands_sent"]
        assert summary["states_received"] > 4000  # 100 Hz
        # Trips depend on the machine's load (a stall of 100 ms trips the command watchdog), so the
        # count is checked against the event log, not required to be zero.
        events = (out / "events.log").read_text().splitlines()
        trips, last = _running_to_stopped(events)
        assert "enable_released" in last, events  # the operator let go at the end
        assert summary["failsafe_events"] == trips - 1, events
        assert summary["rejected"] == {"master": {}, "slave": {}}
        assert "RTT p50" in stdout  # the live status line


def _running_to_stopped(events):
    """(number of running → stopped transitions of the slave, the last one)."""
    running, trips, last = False, 0, ""
    for e in events:
        if e.startswith("slave/slave running"):
            running = True
        elif e.startswith("slave/slave stopped") and running:
            running, trips, last = False, trips + 1, e
    return trips, last


def test_timeline_has_the_offline_columns(demos):
    for control, (summary, out, _, _) in demos.items():
        with (out / "timeline.csv").open() as fh:
            reader = csv.DictReader(fh)
            assert tuple(reader.fieldnames) == TIMELINE_COLUMNS
            rows = list(reader)
        assert {r["phase"] for r in rows} == {"A", "B", "C1", "C2", "C3", "C4", "D"}
        assert {r["control"] for r in rows} == {control}


def test_live_result_agrees_with_the_offline_experiment(demos):
    improved, events = demos["improved"][0]["improved"], demos["improved"][0]["failsafe_events"]
    conventional = demos["conventional"][0]["conventional"]
    # Felt where the paper's operator felt it (d* − d = d_t = 20 mm, reading classified), the
    # conventional run only with the foam almost crushed.
    assert abs(improved["foam"]["felt_at"]["compression_m"] - 0.02) <= 0.25 * 0.02
    assert improved["foam"]["felt_at"]["compression_m"] < 0.3 * conventional["foam"]["felt_at"]["compression_m"]
    assert improved["foam"]["felt_at"]["t_s"] < conventional["foam"]["felt_at"]["t_s"]
    assert improved["concrete"]["k_tm"] == 1 and improved["concrete"]["class"] == "hard"
    assert min(improved["foam"]["k_tm"], improved["tyre"]["k_tm"]) > improved["concrete"]["k_tm"], \
        f"k_tm {[improved[o]['k_tm'] for o in ('foam', 'tyre', 'concrete')]}, fail-safe events: {events}"


def test_live_gain_larger_for_foam_than_tyre(demos):
    improved = demos["improved"][0]["improved"]
    assert improved["foam"]["k_tm"] > improved["tyre"]["k_tm"], [improved[o]["k_tm"] for o in ("foam", "tyre")]


def test_torque_responds_to_the_grasp(demos):
    summary, out, _, _ = demos["improved"]
    with (out / "timeline.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    free = [float(r["T_r"]) for r in rows if r["phase"] == "A"]
    # The motor's limit is reached in the stepwise squeeze: in C1–C3 the operator lets go as soon as
    # Fig. 5 decides (the concrete at about 0.35).
    grasping = [float(r["T_r"]) for r in rows if r["phase"] in ("C1", "C2", "C3", "C4") and r["object_class"] != "none"]
    # Free motion never grasps: exact in simulated time (test_plant), here live on a shared machine
    # where scheduling jitter reaches the velocity estimate, so counted rather than required zero.
    spurious = [r for r in rows if r["phase"] == "A" and float(r["T_r"]) != 0.0]
    assert len(spurious) <= 0.01 * len(free), spurious[:10]
    assert max(grasping) > 0.9
    # Felt from the cycle Fig. 5 classifies each grasp on (the default reading of Eq. 5), while the
    # operator closes or holds. Once they pull the stick open the velocity term K_p·(Y_m − Ẏ_s) is
    # negative and may take T_r under T_s.
    closing = [float(r["T_r"]) for r in rows if r["phase"] in ("C1", "C2", "C3")
               and r["object_class"] in ("soft", "hard") and float(r["Y_m"]) >= 0.0]
    assert min(t for t in closing if t > 0) >= 0.17 - 1e-6


def test_the_run_is_recorded_to_mcap_and_replays(demos):
    import json as _json

    from mcap.reader import make_reader

    summary, out, _, _ = demos["improved"]
    topics = {}
    with open(out / "run.mcap", "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            topics.setdefault(channel.topic, []).append(_json.loads(message.data))
    root = "teleforce/ex5"
    assert {f"{root}/cmd", f"{root}/state", f"{root}/reaction", f"{root}/event", f"{root}/latency/master",
            f"{root}/latency/slave", f"{root}/sim/object"} <= set(topics)
    assert not [t for t in topics if t.endswith("#raw")]  # every channel decoded
    assert len(topics[f"{root}/state"]) > 5000 and topics[f"{root}/cmd"][0]["y_m"] is not None
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "replay", str(out / "run.mcap")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = _json.loads(proc.stdout[:proc.stdout.rindex("}") + 1])
    assert result["compared"] > 5000 and result["max_abs_torque_difference"] == 0.0


def test_replay_detects_a_different_control_law(demos, tmp_path):
    summary, out, _, _ = demos["improved"]
    cfg = tmp_path / "law.toml"
    cfg.write_text("[law]\nt_s = 0.3\n")
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "replay", str(out / "run.mcap"), "--config", str(cfg)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "DIFFERS" in proc.stdout



@pytest.mark.skipif(not have_browser(), reason="needs selenium and Debian's chromium and chromium-driver")
def test_the_display_turns_the_foam_pink_during_the_demo(demos):
    seen = demos["conventional"][3][0]
    # the concrete shows hard; after it the tyre and the foam each show soft (the stepwise foam may
    # settle either way under conventional control)
    assert seen and "hard" in seen, seen
    assert seen[seen.index("hard"):].count("soft") >= 2, seen
    assert (ARTIFACTS / "demo-display-soft.png").exists()


@pytest.mark.skipif(not have_browser(), reason="needs selenium and Debian's chromium and chromium-driver")
def test_the_3d_view_follows_the_strokes_and_the_classifier(demos):
    """Read back from the three.js meshes all through the conventional run (each pose within 1 %
    of the kinematics, each colour the classifier's: checked as read): the grasps posed, the
    concrete red, the tyre and the foam pink, the foam drawn squeezed; nothing from the network."""
    _, scene, foreign = demos["conventional"][3]
    print("\n" + scene.line("paper"))
    assert not scene.errors, scene.errors
    assert scene.checked >= 40, scene.line("paper")
    assert ("concrete", RED) in scene.colours, scene.colours  # hard
    assert ("tyre", PINK) in scene.colours and ("foam", PINK) in scene.colours, scene.colours  # soft
    assert scene.shot, "the foam was never seen squeezed and pink"
    assert scene.span_deg("forks_rad") > 5, scene.line("paper")
    assert not foreign, foreign
