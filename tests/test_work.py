"""`teleforce experiment work`: the whole machine felt, with the shipped per-axis laws.

Free motion on every axis (and a lift without a load) gives no reaction; pressing the glove into
the ground is felt on the boom and grows with the ground's push; the wall is felt on the swing;
a gripped block is felt on the boom as its load.
"""

import json
import subprocess
import sys

import pytest

from common.config import from_mapping, load_toml
from common.law_config import ControlLawConfig
from teleforce.experiments.work import AXES_CONFIG, run_work


@pytest.fixture(scope="module")
def work():
    law = from_mapping(ControlLawConfig, load_toml(AXES_CONFIG)["law"], "law")
    assert law.swing.enabled and law.boom.enabled and law.arm.enabled
    return run_work(law)


def test_free_motion_and_a_free_lift_give_no_reaction_on_any_axis(work):
    rows, summary = work
    assert summary["free_motion_max_T"] == {"glove": 0.0, "swing": 0.0, "boom": 0.0, "arm": 0.0}
    assert any(r["label"] == "lifting, no load" for r in rows)


def test_the_ground_and_the_wall_are_felt_on_their_axes(work):
    _, summary = work
    contacts = {c["name"]: c for c in summary["contacts"]}
    assert set(contacts) == {"ground", "wall", "block"}
    assert (contacts["ground"]["axis"], contacts["wall"]["axis"], contacts["block"]["axis"]) == ("boom", "swing", "boom")
    assert contacts["ground"]["felt"] and contacts["wall"]["felt"], contacts


def test_a_lifted_block_is_felt_as_its_load(work):
    """Lifted without a load the boom's T stays 0; with the block gripped and off the ground its
    weight takes f_s past the threshold, and the noticeable torque (the shipped reading) makes it felt."""
    rows, summary = work
    assert {c["name"]: c for c in summary["contacts"]}["block"]["felt"]
    free = [r for r in rows if r["label"] == "lifting, no load"]
    lifted = [r for r in rows if r["label"] == "lifting the block" and r["payload_kg"] > 0.0]
    assert free and all(r["boom_T"] == 0.0 for r in free)
    assert len(lifted) > 50 and max(abs(r["boom_T_r"]) for r in lifted) >= summary["perception_threshold"]


def test_without_the_noticeable_torque_the_block_is_not_felt():
    """The other reading (the law's default): Eq. 2 alone scales the block's 1.6 kN by the
    cylinder's 26 kN range, far below what an operator feels; the ground and the wall saturate."""
    table = load_toml(AXES_CONFIG)["law"]
    for axis in ("swing", "boom", "arm"):
        table[axis]["noticeable_torque"] = False
    _, summary = run_work(from_mapping(ControlLawConfig, table, "law"))
    contacts = {c["name"]: c for c in summary["contacts"]}
    assert not contacts["block"]["felt"] and contacts["block"]["t_r_peak"] < 0.05, contacts
    assert contacts["ground"]["felt"] and contacts["wall"]["felt"]
    assert summary["free_motion_max_T"] == {"glove": 0.0, "swing": 0.0, "boom": 0.0, "arm": 0.0}


def test_pressing_into_the_ground_the_boom_torque_comes_with_the_ground_force(work):
    """While the glove is lowered through the air the boom's T_r is 0; once the ground pushes back
    it is felt at every cycle (the velocity servo presses at the cylinder's stall force within a
    cycle or two, so T_r goes to the motor's limit)."""
    rows, summary = work
    ground = [r for r in rows if r["phase"] == "ground"]
    air = [r for r in ground if r["ground_n"] == 0.0]
    pressed = [r for r in ground if r["ground_n"] > 1000.0]
    assert len(air) > 20 and len(pressed) > 20
    assert all(r["boom_T_r"] == 0.0 for r in air)
    assert all(abs(r["boom_T_r"]) >= summary["perception_threshold"] for r in pressed)


def test_cli_writes_the_summary(tmp_path):
    out = tmp_path / "work"
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "work", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["free_motion_max_T"]) == {"glove", "swing", "boom", "arm"}
    assert {c["name"] for c in summary["contacts"]} == {"ground", "wall", "block"}
    assert (out / "timeline.csv").exists() and (out / "work.png").exists()
    assert "ground" in proc.stdout and "wall" in proc.stdout
