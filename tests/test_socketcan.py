"""The real bus: python-can's socketcan interface on a vcan interface, every shipped DBC profile's
frames sent and decoded back (extended J1939 ids included). Needs root and a kernel with vcan;
it skips, with the reason, where either is missing (this project's CI host has no vcan)."""

import shutil
import subprocess
import time

import pytest

from slave.can_bus import CanConfig, CanPort
from slave.devices import devices_for

CHANNEL = "vcan0"


def _vcan() -> str | None:
    """None when ``vcan0`` is up, else why not."""
    if shutil.which("ip") is None:
        return "no `ip` command"
    if subprocess.run(["ip", "link", "show", CHANNEL], capture_output=True).returncode == 0:
        return None
    made = subprocess.run(["ip", "link", "add", "dev", CHANNEL, "type", "vcan"], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot create {CHANNEL}: {made.stderr.strip() or made.stdout.strip()} (a kernel without vcan?)"
    subprocess.run(["ip", "link", "set", CHANNEL, "up"], check=True)
    return None


why = _vcan()
pytestmark = pytest.mark.skipif(why is not None, reason=f"SocketCAN not available here: {why}")


@pytest.mark.parametrize("profile", ["teleforce", "j1939"])
def test_a_profiles_frames_cross_a_socketcan_bus(profile):
    dev = devices_for(profile)
    cfg = CanConfig(interface="socketcan", channel=CHANNEL)
    with CanPort(cfg) as a, CanPort(cfg) as b:
        frames = dev.sensor_frames([0.1] * 4, [1e6] * 4, [2e6] * 4) + dev.command_frames((0.2, 0.0, 0.0, -0.2))
        for f in frames:
            assert a.send(*f)
        time.sleep(0.1)
        got = {fid: data for fid, data, _ in b.drain()}
        assert {f.frame_id for f in frames} <= set(got) and a.error_frames == b.error_frames == 0
        readings = [r for f in frames for r in dev.decode(f.frame_id, got[f.frame_id])]
        strokes = [r.value for r in readings if r.kind == "stroke"]
        assert len(strokes) == 4 and all(v == pytest.approx(0.1, abs=1e-5) for v in strokes)
