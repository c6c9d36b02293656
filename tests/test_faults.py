"""The fault campaign in CI: ``teleforce faults --trials 2``, every kind present, every bound met;
and once more with the masters on control mediated, one trial per kind.

Real processes on namespace hosts (needs root); the figures are printed. The 20-trial run that
docs/faults.md quotes is the same command with --trials 20.
"""

import json
import subprocess
import sys

import pytest

from teleforce.lab.faults import FAULTS
from teleforce.lab.hosts import can_create_namespaces

ok, why = can_create_namespaces()
pytestmark = [pytest.mark.netns, pytest.mark.skipif(not ok, reason=f"needs network namespaces: {why}")]


@pytest.mark.long
# The mediated run is full_size: CI checks every kind's bound with the improved master above.
@pytest.mark.parametrize("control,trials", [("improved", 2), pytest.param("mediated", 1, marks=pytest.mark.full_size)])
def test_fault_campaign(tmp_path, capsys, control, trials):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "faults", "--trials", str(trials), "--control",
                           control, "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    with capsys.disabled():
        print("\n" + proc.stdout)
    body = json.loads((tmp_path / "faults.json").read_text())
    kinds = [f for f in FAULTS if not f.canopen_only]  # teleforce's own devices have no NMT, no EMCY
    assert set(body["faults"]) == {f.name for f in kinds}
    for name, r in body["faults"].items():
        assert r["crashes"] == 0, (name, r)
        assert r["passed"], (name, r)
        if r["bound_ms"] is not None:
            assert len(r["times_ms"]) == trials and r["max_ms"] <= r["bound_ms"] and r["latched_until_reenable"], (name, r)
        else:
            assert r["unaffected"] and r["trials"] == trials, (name, r)
    assert proc.returncode == 0 and body["all_passed"] and body["control"] == control
    assert (tmp_path / "faults.md").read_text().count("| pass |") == len(kinds)


DEVICE_KINDS = ("slave_kill", "sensor_silence", "valve_driver_loss")


@pytest.mark.long
@pytest.mark.parametrize("profile, extra", [("j1939", ()), ("canopen", ("device_preop", "device_emergency"))])
def test_the_device_loss_kinds_on_each_machine_profile(tmp_path, capsys, profile, extra):
    """The shipped profiles' devices fail as their kind of device does, within the same bounds,
    and the stop holds until the operator re-enables at centre (two trials a kind here, to keep
    CI under its time; docs/iron.md has three of every kind on every profile)."""
    kinds = (*DEVICE_KINDS, *extra)
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "faults", "--trials", "2", "--profile", profile,
                           "--only", ",".join(kinds), "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=900)
    with capsys.disabled():
        print("\n" + proc.stdout)
    body = json.loads((tmp_path / "faults.json").read_text())
    assert body["profile"] == profile and set(body["faults"]) == set(kinds)
    for name, r in body["faults"].items():
        assert r["passed"] and r["crashes"] == 0 and len(r["times_ms"]) == 2, (name, r)
        assert r["max_ms"] <= r["bound_ms"] and r["latched_until_reenable"], (name, r)
    assert proc.returncode == 0
