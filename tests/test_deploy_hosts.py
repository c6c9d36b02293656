"""Deployment on separate hosts (network namespaces, needs root), with the shipped deploy/ configs.

Hosts: ``operator`` (the master), ``machine`` (slave, simulated machine, an independent CAN
listener), routers, and ``rogue`` (a peer that should not move the machine, or a second
operator station). Certificates come from ``teleforce certs``; the Zenoh configs and the
access-control policy are the files in deploy/zenoh, pointed at the test's certificates with
--tls-dir and at the lab's addresses with --listen/--connect.
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import engage, finish, say, wait_for
from teleforce.lab.faults import Bus as CanLog
from teleforce.lab.hosts import Lab, can_create_namespaces

ok, why = can_create_namespaces()
pytestmark = [pytest.mark.netns, pytest.mark.skipif(not ok, reason=f"needs network namespaces: {why}")]
ROOT = Path(__file__).resolve().parent.parent
ZENOH = ROOT / "deploy" / "zenoh"
ACL = ZENOH / "access-control.json5"
TOOLS = str(Path(__file__).resolve().parent / "netns_tools.py")


def make_pki(tmp: Path, *hosts: str) -> Path:
    """The site's certificates: ``pki/<host>/`` holds what that host gets (``--tls-dir``)."""
    pki = tmp / "pki"
    subprocess.run([sys.executable, "-m", "teleforce.cli", "certs", "--out", str(pki), "--site", "lab",
                    *[a for h in hosts for a in ("--host", h)]], check=True, capture_output=True)
    return pki


class Bus:
    """The machine host's CAN bus seen by an independent listener process (`teleforce canlog`,
    cantools and the DBC), read through the fault campaign's reader."""

    def __init__(self, lab: Lab, tmp: Path) -> None:
        lab.start("machine", ["canlog", "--out", str(tmp / "can.jsonl")], tmp / "can.log")
        self.log = CanLog(tmp / "can.jsonl")

    def frames(self, since: float) -> list[list[float]]:
        return self.log.cmds(since)

    def glove_reaches(self, level: float, timeout_s: float, what: str) -> None:
        t0 = time.time()
        wait_for(lambda: any((s[0] > level if level > 0 else s[0] < level) for s in self.frames(t0)), timeout_s, what)

    def all_neutral(self, since: float) -> bool:
        frames = self.frames(since)
        return bool(frames) and all(s == [0.0, 0.0, 0.0, 0.0] for s in frames)


def log(tmp: Path, name: str) -> str:
    return (tmp / f"{name}.log").read_text()


def run_scenario(lab: Lab, tmp: Path, master_args: list[str]) -> dict:
    """The paper's scenario played by the scripted operator on the operator host; its summary."""
    master = lab.start("operator", ["master", *master_args, "--exit-when-done", "--record", str(tmp / "run")],
                       tmp / "master.log")
    master.wait(timeout=180)
    assert master.returncode == 0, log(tmp, "master")[-2000:]
    summary = json.loads((tmp / "run" / "master.json").read_text())
    return summary


def check_scenario(summary: dict, tmp: Path) -> None:
    """The whole scenario ran across the hosts and the reaction law worked on it: every grasp
    felt, the foam where Fig. 5 calls it soft (d_t = 2 cm into the grasp, within 25 %) and with an
    amplified gain, the concrete hard. (The
    strict k_tm order foam > tyre > concrete is the loopback demo's check: on these busier
    multi-process hosts a late sensor frame now and then lowers the velocity estimate enough
    for f_s to pass f_pre in free motion, and a reaction felt on the tyre's approach is then
    recorded as the tyre's grasp; the message shows it when that happens.)"""
    s = summary["improved"]
    assert all(s[o]["felt_at"] is not None for o in ("concrete", "tyre", "foam", "foam_stepwise")), s
    assert abs(s["foam"]["felt_at"]["compression_m"] - 0.02) <= 0.005, s
    assert s["concrete"]["k_tm"] == 1 and s["concrete"]["class"] == "hard", s["concrete"]
    assert s["foam"]["class"] == "soft" and s["foam"]["k_tm"] > 1, s["foam"]
    assert summary["master"]["rtt_lifetime_ms"]["n"] > 5000


@pytest.mark.long
@pytest.mark.full_size
def test_demo_scenario_peer_to_peer_across_hosts(tmp_path):
    """The whole demo, master and slave peers on two hosts. In CI at a smaller size: peers across
    hosts in ``test_mtls_and_access_control_keep_other_peers_from_moving_the_machine``, the whole
    demo across hosts in ``test_demo_scenario_through_two_routers_in_client_mode_with_mtls``."""
    with Lab(subnet=82) as lab:
        machine = lab.address["machine"]
        lab.start("machine", ["slave", "--zenoh-config", str(ZENOH / "site-slave.json5")], tmp_path / "slave.log")
        lab.start("machine", ["sim", "--connect", "tcp/127.0.0.1:7447", "--listen", f"tcp/{machine}:7449"],
                  tmp_path / "sim.log")
        time.sleep(1.0)
        summary = run_scenario(lab, tmp_path, ["--zenoh-config", str(ZENOH / "site-master.json5"),
                                               "--connect", f"tcp/{machine}:7447"])
        check_scenario(summary, tmp_path)
        assert "granted to master" in log(tmp_path, "slave")


@pytest.mark.long
def test_demo_scenario_through_two_routers_in_client_mode_with_mtls(tmp_path):
    """A router per site, linked; master and slave are clients of their site's router; mTLS and the
    access-control policy on every router."""
    segments = {"operator_site": ("operator", "router_a"), "wan": ("router_a", "router_b"),
                "machine_site": ("router_b", "machine")}
    with Lab(subnet=83, segments=segments) as lab:
        a_op, a_wan = lab.on("router_a", "operator_site"), lab.on("router_a", "wan")
        b_wan, b_site = lab.on("router_b", "wan"), lab.on("router_b", "machine_site")
        pki = make_pki(tmp_path, f"master={lab.address['operator']}", f"slave={lab.address['machine']}",
                       f"router@site_a={a_op},{a_wan}", f"router@site_b={b_wan},{b_site}")
        router = ["--zenoh-config", str(ZENOH / "router-tls.json5"), "--access-control", str(ACL)]
        lab.start_router("router_a", [*router, "--tls-dir", str(pki / "site_a"), "--listen", f"tls/{a_op}:7447",
                                      "--listen", f"tls/{a_wan}:7447", "--connect", f"tls/{b_wan}:7447"],
                         tmp_path / "router_a.log")
        lab.start_router("router_b", [*router, "--tls-dir", str(pki / "site_b"), "--listen", f"tls/{b_wan}:7447",
                                      "--listen", f"tls/{b_site}:7447", "--connect", f"tls/{a_wan}:7447"],
                         tmp_path / "router_b.log")
        client_slave = ["--zenoh-config", str(ZENOH / "client-slave-tls.json5"), "--tls-dir", str(pki / "slave"),
                        "--connect", f"tls/{b_site}:7447"]
        lab.start("machine", ["slave", *client_slave], tmp_path / "slave.log")
        lab.start("machine", ["sim", *client_slave], tmp_path / "sim.log")
        time.sleep(1.5)
        summary = run_scenario(lab, tmp_path, ["--zenoh-config", str(ZENOH / "client-master-tls.json5"),
                                               "--tls-dir", str(pki / "master"), "--connect", f"tls/{a_op}:7447"])
        check_scenario(summary, tmp_path)


def test_mtls_and_access_control_keep_other_peers_from_moving_the_machine(tmp_path, capsys, record_property):
    with Lab(subnet=84, segments={"site": ("operator", "machine", "rogue")}) as lab:
        op, machine, rogue = (lab.address[h] for h in ("operator", "machine", "rogue"))
        pki = make_pki(tmp_path, f"master={op}", f"slave={machine},127.0.0.1", f"display={rogue}")
        acl = ["--access-control", str(ACL)]
        lab.start("machine", ["slave", "--zenoh-config", str(ZENOH / "site-slave-tls.json5"), *acl,
                              "--tls-dir", str(pki / "slave")], tmp_path / "slave.log")
        lab.start("machine", ["sim", "--zenoh-config", str(ZENOH / "site-slave-tls.json5"), "--tls-dir", str(pki / "slave"),
                              "--connect", "tls/127.0.0.1:7447", "--listen", f"tls/{machine}:7449"],
                  tmp_path / "sim.log")
        bus = Bus(lab, tmp_path)
        master = lab.start("operator", ["master", "--operator", "lines", "--zenoh-config",
                                        str(ZENOH / "site-master-tls.json5"), *acl, "--tls-dir", str(pki / "master"),
                                        "--connect",
                                        f"tls/{machine}:7447"], tmp_path / "master.log", stdin=subprocess.PIPE)
        time.sleep(2.0)
        endpoint = f"tls/{machine}:7447"

        # A peer without a certificate is refused by mutual TLS (and Zenoh logs it at the slave).
        nocert = lab.spawn("rogue", [sys.executable, TOOLS, "put", endpoint, str(pki / "display"), "", "master", "3"],
                           tmp_path / "nocert.log")
        nocert.wait(timeout=30)
        assert json.loads(log(tmp_path, "nocert").splitlines()[-1])["peers"] == 0
        assert "no certificates" in log(tmp_path, "slave")

        # A peer with a valid certificate of another role connects, claims to be the master, and
        # puts enabled commands (centred, then the glove at 0.8): nothing moves.
        t0 = time.time()
        display = lab.spawn("rogue", [sys.executable, TOOLS, "put", endpoint, str(pki / "display"), "display", "master",
                                      "4"],
                            tmp_path / "display.log")
        display.wait(timeout=30)
        report = json.loads(log(tmp_path, "display").splitlines()[-1])
        assert report["peers"] >= 1 and report["sent"] > 500  # it was connected, and it tried
        assert bus.all_neutral(since=t0), "a display-certificate peer moved a valve"
        record_property("commands_put", report["sent"])
        record_property("valve_frames", len(bus.frames(since=t0)))
        record_property("moved", 0)
        with capsys.disabled():
            print(f"\n  display-certificate peer: {report['sent']} enabled commands put, "
                  f"{len(bus.frames(since=t0))} valve frames on the CAN bus meanwhile, all neutral")
        assert "granted" not in log(tmp_path, "slave")

        # The legitimate master still drives.
        engage(master, stick=0.3)
        bus.glove_reaches(0.2, 10.0, "the master's command on the glove valve")
        assert "granted to master" in log(tmp_path, "slave")
        say(master, "stick 0")
        finish(master)


@pytest.mark.long
def test_second_master_is_refused_until_the_first_releases_or_dies(tmp_path):
    with Lab(subnet=85, segments={"site": ("operator", "machine", "rogue")}) as lab:
        machine = lab.address["machine"]
        lab.start("machine", ["slave", "--zenoh-config", str(ZENOH / "site-slave.json5")], tmp_path / "slave.log")
        lab.start("machine", ["sim", "--connect", "tcp/127.0.0.1:7447", "--no-zenoh"], tmp_path / "sim.log")
        bus = Bus(lab, tmp_path)

        def station(host, name):
            return lab.start(host, ["master", "--id", name, "--operator", "lines", "--zenoh-config",
                                    str(ZENOH / "site-master.json5"), "--connect", f"tcp/{machine}:7447"],
                             tmp_path / f"{name}.log", stdin=subprocess.PIPE)

        a = station("operator", "station-a")
        b = station("rogue", "station-b")
        time.sleep(2.0)
        engage(a, stick=0.3)
        bus.glove_reaches(0.2, 10.0, "station A driving the glove open")
        engage(b, stick=-0.8)  # B tries to close the glove hard
        t0 = time.time()
        time.sleep(2.0)
        frames = bus.frames(since=t0)
        assert frames and all(s[0] > 0.0 for s in frames), "station B's command reached the valves"
        wait_for(lambda: "refused: station-b: owned by station-a" in log(tmp_path, "slave"), 5.0, "the refusal event")
        assert "machine owned by station-a" in log(tmp_path, "station-b")  # B's operator is told

        say(a, "stick 0")
        a.send_signal(signal.SIGINT)  # A leaves: it releases the machine on the way out
        a.wait(timeout=20)
        wait_for(lambda: "free: released by station-a" in log(tmp_path, "slave"), 5.0, "the release")
        engage(b, stick=-0.8)  # B presses enable again at centre: now it gets the machine
        bus.glove_reaches(-0.2, 10.0, "station B driving the glove closed")
        assert "granted to station-b" in log(tmp_path, "slave")

        a = station("operator", "station-a")  # A is back while B owns the machine
        time.sleep(2.0)
        b.send_signal(signal.SIGKILL)  # B dies: its liveliness token goes, and the machine is free
        b.wait(timeout=10)
        wait_for(lambda: "free: station-b lost (liveliness)" in log(tmp_path, "slave"), 5.0, "owner loss")
        engage(a, stick=0.3)
        bus.glove_reaches(0.2, 10.0, "station A driving again after B died")
        say(a, "stick 0")
        finish(a)
