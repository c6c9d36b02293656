"""Machine profiles: validated before anything runs, the shipped ones round-tripping through their
DBC, and a live run on the J1939 machine decoded by a listener that knows only the DBC."""

import json
import subprocess
import sys
import time
from pathlib import Path

import cantools
import pytest

from common.config import ConfigError
from conftest import ENV, free_can_port, free_tcp_port
from slave.core import SlaveConfig
from slave.devices import devices_for
from slave.profile import DEFAULT_PROFILE, PROFILES_DIR, profile_names
from slave.sim.devices import DbcMachine

LISTENER = Path(__file__).with_name("listeners") / "listener.py"
STROKE = [0.1, 0.2, 0.3, 0.45]
P_CAP = [1.0e6, 2.5e6, 3.0e6, 20e6]
P_ROD = [0.5e6, 0.0, 7.5e6, 1.0e6]


def test_the_shipped_profiles_are_teleforce_j1939_and_canopen():
    assert {"teleforce", "j1939", "canopen"} <= set(profile_names())
    assert devices_for(None).profile.name == "teleforce"
    assert [devices_for(n).profile.name for n in ("j1939", "canopen")] == ["j1939", "canopen"]


@pytest.mark.parametrize("name", ["teleforce", "j1939"])
def test_sensor_status_and_command_frames_round_trip(name):
    dev = devices_for(name)
    got = {}
    for f in dev.sensor_frames(STROKE, P_CAP, P_ROD) + dev.status_frames(
            ["active", "neutral_timeout", "active", "neutral_crc"], (0.0,) * 4, 0):
        for kind, axis, value in dev.decode(f.frame_id, f.data):
            got[(kind, axis)] = value
    for axis in range(4):
        assert got[("stroke", axis)] == pytest.approx(STROKE[axis], abs=1e-5)
        assert got[("p_cap", axis)] == pytest.approx(P_CAP[axis], abs=1e3)
        assert got[("p_rod", axis)] == pytest.approx(P_ROD[axis], abs=1e3)
    assert [got[("status", a)] for a in range(4)] == ["active", "neutral_timeout", "active", "neutral_crc"] \
        if name == "j1939" else ["neutral_crc"] * 4  # teleforce's drivers share one frame: one state
    spools = (0.5, -0.3, 0.0, 1.0)
    back = {}
    for f in dev.command_frames(spools):
        for axis, u in zip(dev.command_axes(f.frame_id), dev.decode_command(f.frame_id, f.data).spools):
            back[axis] = u
    assert [back[a] for a in range(4)] == pytest.approx(spools, abs=0.004)  # J1939's AVC: 0.4 % steps


def test_j1939_frames_are_what_the_dbc_says_to_cantools_alone():
    """The bytes teleforce sends decode, with cantools and the shipped DBC only, to the physical
    values in the DBC's units (mm, kPa, % flow with a direction)."""
    dev = devices_for("j1939")
    db = cantools.database.load_file(str(PROFILES_DIR / "j1939.dbc"))
    frames = {db.get_message_by_frame_id(f.frame_id).name: (f, db.decode_message(f.frame_id, f.data))
              for f in dev.sensor_frames(STROKE, P_CAP, P_ROD) + dev.command_frames((0.5, -0.3, 0.0, 1.0))}
    assert all(f.extended for f, _ in frames.values())
    assert frames["STROKE_BOOM"][1]["position"] == pytest.approx(300.0, abs=0.001)  # mm
    assert frames["PRESSURE_ARM"][1]["p_cap"] == pytest.approx(20000.0, abs=0.5)  # kPa
    assert frames["AVC_SWING"][1] == {"port_flow_cmd": pytest.approx(30.0, abs=0.4), "valve_state_cmd": "retract"}
    assert frames["AVC_BOOM"][1]["valve_state_cmd"] == "neutral"
    # J1939 identifiers: priority 3, the AVC's PGN 65072 + valve number, the controller's address 0x80
    assert frames["AVC_GLOVE"][0].frame_id == (3 << 26) | (65072 << 8) | 0x80


def test_each_j1939_valve_keeps_its_own_command_timeout():
    dev = devices_for("j1939")
    drivers = DbcMachine(dev)
    for f in dev.command_frames((0.5, 0.5, 0.5, 0.5)):
        drivers.on_frame(0.0, f.frame_id, f.data)
    swing = next(f for f in dev.command_frames((0.5, 0.5, 0.5, 0.5)) if dev.command_axes(f.frame_id) == (1,))
    drivers.on_frame(0.03, swing.frame_id, swing.data)  # only the swing's valve hears again
    assert drivers.spools(0.06) == [0.0, pytest.approx(0.5, abs=0.004), 0.0, 0.0]
    assert drivers.states == ["neutral_timeout", "active", "neutral_timeout", "neutral_timeout"]


def _profile(tmp_path, edit) -> Path:
    text = (PROFILES_DIR / "j1939.toml").read_text().replace('file = "j1939.dbc"',
                                                           f'file = "{PROFILES_DIR / "j1939.dbc"}"')
    path = tmp_path / "machine.toml"
    path.write_text(edit(text))
    return path


@pytest.mark.parametrize("edit, named", [
    (lambda t: t.replace("stroke_m_per_unit = 0.001", "stroke_mm_per_unit = 1", 1), "stroke_mm_per_unit"),
    (lambda t: t.replace('status = "AVEF_GLOVE.fail_safe"', 'status = "AVEF_GLOVE.failsafe"'), "failsafe"),
    (lambda t: t.replace('stroke = "STROKE_ARM.position"', 'stroke = "STROKE_ARM4.position"'), "STROKE_ARM4"),
    (lambda t: t.replace('file = "', 'file = "missing-'), "no such file"),
    (lambda t: t.replace("[boom]", "[bom]"), "bom"),
    (lambda t: t.replace('command = "AVC_ARM.port_flow_cmd"', 'command = "AVC_ARM"'), "MESSAGE.signal"),
])
def test_a_bad_profile_is_refused_naming_what_is_wrong(tmp_path, edit, named):
    path = _profile(tmp_path, edit)
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        devices_for(path)
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "slave", "--profile", str(path)],
                          capture_output=True, text=True, timeout=60, env=ENV)
    assert proc.returncode == 2 and named in proc.stderr and "config error" in proc.stderr, proc.stderr


def test_an_unknown_profile_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="teleforce"):
        devices_for("j1940")
    assert devices_for(str(DEFAULT_PROFILE)).profile.name == "teleforce"


def live_run(tmp_path, profile: str, listener_args: list[str]):
    """Simulated machine, slave and a scripted master on ``profile``, over udp_multicast, while a
    listener process importing only python-can and cantools or canopen decodes the bus for 6 s:
    (what it decoded, the slave's statistics)."""
    can_port, endpoint = free_can_port(), f"tcp/127.0.0.1:{free_tcp_port()}"
    flags = ["--profile", profile, "--can-port", str(can_port), "--machine", "prof"]
    procs = [subprocess.Popen([sys.executable, "-m", "teleforce.cli", "slave", "--listen", endpoint, *flags,
                               "--stats", str(tmp_path / "slave.json")], stderr=subprocess.DEVNULL, env=ENV),
             subprocess.Popen([sys.executable, "-m", "teleforce.cli", "sim", "--connect", endpoint, *flags],
                              stderr=subprocess.DEVNULL, env=ENV)]
    try:
        time.sleep(2.0)
        master = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "master", "--connect", endpoint,
                                   "--machine", "prof", "--duration-s", "9"], stderr=subprocess.DEVNULL, env=ENV)
        args = [a.replace("PORT", str(can_port)) for a in listener_args]
        listener = subprocess.run([sys.executable, str(LISTENER), *args], capture_output=True, text=True,
                                  timeout=60, env={k: v for k, v in ENV.items() if k != "PYTHONPATH"})
        master.wait(timeout=30)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=15)
    assert listener.returncode == 0, listener.stderr
    return json.loads(listener.stdout), json.loads((tmp_path / "slave.json").read_text())


def test_a_live_j1939_run_is_decoded_by_a_listener_that_knows_only_the_dbc(tmp_path):
    seen, stats = live_run(tmp_path, "j1939", ["dbc", str(PROFILES_DIR / "j1939.dbc"), "PORT", "6"])
    names = {m.name for m in cantools.database.load_file(str(PROFILES_DIR / "j1939.dbc")).messages}
    assert set(seen["messages"]) == names and seen["unknown"] == 0, seen
    msgs = seen["messages"]
    assert all(m["count"] >= 6 / 0.010 * 0.6 for m in msgs.values()), {k: m["count"] for k, m in msgs.items()}
    assert {msgs[f"AVEF_{a}"]["last"]["fail_safe"] for a in ("GLOVE", "SWING", "BOOM", "ARM")} == {"active"}
    assert 0.0 < msgs["STROKE_GLOVE"]["last"]["position"] < 1000.0  # mm, within the glove's stroke
    assert msgs["PRESSURE_BOOM"]["last"]["p_cap"] > 100.0  # kPa: the boom holds itself up
    assert stats["frame_errors"] == {} and stats["safety"] == "stopped"  # the master went: latched


def test_a_live_canopen_run_is_decoded_by_a_listener_that_knows_only_the_eds_files(tmp_path):
    from slave.profile import load_profile

    profile = load_profile(PROFILES_DIR / "canopen.toml")
    nodes = [f"{n.id}={profile.file(n.eds)}" for n in profile.canopen.nodes]
    seen, stats = live_run(tmp_path, "canopen", ["eds", "PORT", "6", *nodes])
    assert seen["unknown"] == 0 and len(seen["nodes"]) == 12, seen
    for node_id, node in seen["nodes"].items():
        assert node["state"] == "OPERATIONAL" and node["pdos"] >= 6 * SlaveConfig().rate_hz * 0.6, (node_id, node)
    glove = seen["nodes"]["48"]["last"]["0x6004:0"]  # µm
    assert 0 < glove < 1_000_000
    assert seen["nodes"]["34"]["last"]["0x9130:1"] > 100  # kPa: the boom holds itself up
    assert {seen["nodes"][str(n)]["last"]["0x6041:0"] for n in (16, 17, 18, 19)} == {0}  # following
    assert stats["frame_errors"] == {} and stats["device_faults"] == {} and stats["safety"] == "stopped"


def test_the_listener_imports_nothing_of_teleforce():
    import ast

    tree = ast.parse(LISTENER.read_text())
    roots = {(a.name if isinstance(n, ast.Import) else n.module).split(".")[0]
             for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)) for a in getattr(n, "names", [])}
    # msgpack: python-can's own framing of udp_multicast (a datagram of several frames is an array of its maps)
    assert roots <= {"json", "socket", "sys", "time", "cantools", "canopen", "can", "msgpack"}, roots
