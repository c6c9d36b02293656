"""A lab of hosts on one machine: network namespaces joined by veth pairs (needs root).

Two hosts by default, ``operator`` (the master's host) and ``machine`` (the slave and the
simulated machine), on one private /24; with ``router=True`` a third host, ``router``, sits
between them on two links (operator–router, router–machine), so operator and machine reach
each other only through a Zenoh router. Each host gets its own namespace and loopback;
processes are started inside with ``ip netns exec``. Everything is torn down on exit, also
after a failure. Addresses are the lab's own; nothing leaves the machine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path


def can_create_namespaces() -> tuple[bool, str]:
    """(possible, why not) for this machine and user."""
    if shutil.which("ip") is None:
        return False, "iproute2's `ip` command is not installed"
    if os.geteuid() != 0:
        return False, "network namespaces need root"
    name = f"tfprobe{uuid.uuid4().hex[:6]}"
    probe = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if probe.returncode != 0:
        return False, f"`ip netns add` failed: {probe.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return True, ""


def _ip(*args: str) -> None:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {proc.stderr.strip()}")


@dataclass
class Lab:
    """``operator`` at 10.<n>.0.1 and ``machine`` at 10.<n>.0.2; with a router, ``router`` at
    10.<n>.0.2 (operator side) and 10.<n>.1.1 (machine side), and ``machine`` at 10.<n>.1.2."""

    subnet: int = 77
    router: bool = False
    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:6])
    procs: list[subprocess.Popen] = field(default_factory=list)

    def __post_init__(self) -> None:
        names = ("operator", "router", "machine") if self.router else ("operator", "machine")
        self.hosts = {h: f"tf{h[0]}{self.tag}" for h in names}
        n = self.subnet
        if self.router:
            self.links = [("operator", f"10.{n}.0.1", "router", f"10.{n}.0.2"),
                          ("router", f"10.{n}.1.1", "machine", f"10.{n}.1.2")]
            self.address = {"operator": f"10.{n}.0.1", "router": f"10.{n}.0.2", "router_machine_side": f"10.{n}.1.1",
                            "machine": f"10.{n}.1.2"}
        else:
            self.links = [("operator", f"10.{n}.0.1", "machine", f"10.{n}.0.2")]
            self.address = {"operator": f"10.{n}.0.1", "machine": f"10.{n}.0.2"}

    def __enter__(self) -> "Lab":
        try:
            for ns in self.hosts.values():
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            for k, (host_a, addr_a, host_b, addr_b) in enumerate(self.links):
                a, b = f"tv{k}a{self.tag}", f"tv{k}b{self.tag}"
                _ip("link", "add", a, "type", "veth", "peer", "name", b)
                for veth, host, addr in ((a, host_a, addr_a), (b, host_b, addr_b)):
                    _ip("link", "set", veth, "netns", self.hosts[host])
                    _ip("-n", self.hosts[host], "addr", "add", f"{addr}/24", "dev", veth)
                    _ip("-n", self.hosts[host], "link", "set", veth, "up")
        except Exception:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait()
        for ns in self.hosts.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)  # takes its veth end along

    def start(self, host: str, args: list[str], log: Path, stdin=None) -> subprocess.Popen:
        """``teleforce ARGS`` inside ``host``'s namespace, output to ``log``."""
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        fh = open(log, "w")
        proc = subprocess.Popen(["ip", "netns", "exec", self.hosts[host], sys.executable, "-m", "teleforce.cli",
                                 *args], stdout=fh, stderr=subprocess.STDOUT, stdin=stdin, env=env, text=True)
        self.procs.append(proc)
        return proc
