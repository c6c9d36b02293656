"""The fault campaign in CI: ``teleforce faults --trials 3``, every kind present, every bound met;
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
@pytest.mark.parametrize("control,trials", [("improved", 3), ("mediated", 1)])
def test_fault_campaign(tmp_path, capsys, control, trials):
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "faults", "--trials", str(trials), "--control",
                           control, "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    with capsys.disabled():
        print("\n" + proc.stdout)
    body = json.loads((tmp_path / "faults.json").read_text())
    assert set(body["faults"]) == {f.name for f in FAULTS}
    for name, r in body["faults"].items():
        assert r["crashes"] == 0, (name, r)
        assert r["passed"], (name, r)
        if r["bound_ms"] is not None:
            assert len(r["times_ms"]) == trials and r["max_ms"] <= r["bound_ms"] and r["latched_until_reenable"], (name, r)
        else:
            assert r["unaffected"] and r["trials"] == trials, (name, r)
    assert proc.returncode == 0 and body["all_passed"] and body["control"] == control
    assert (tmp_path / "faults.md").read_text().count("| pass |") == len(FAULTS)
