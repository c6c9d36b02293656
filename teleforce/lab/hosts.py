"""A lab of hosts on one machine: network namespaces joined by veth pairs (needs root).

Two hosts by default, ``operator`` (the master's host) and ``machine`` (the slave and the
simulated machine), on one private /24; with ``router=True`` a third host, ``router``, sits
between them on two segments (operator–router, router–machine), so operator and machine reach
each other only through a Zenoh router; ``segments`` names any other topology (a rogue host on
the site LAN, a router per site). Each host gets its own namespace and loopback; processes are
started inside with ``ip netns exec``. Everything is torn down on exit, also
after a failure. Addresses are the lab's own; nothing leaves the machine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from teleforce.launch import ENV, role_argv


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
    """Hosts on network segments. Each segment is a bridge (in a switch namespace of its own);
    segment k is 10.<subnet>.<k>.0/24 and its i-th host (from 1) is 10.<subnet>.<k>.<i>.

    Without ``segments``: ``operator`` 10.<n>.0.1 and ``machine`` 10.<n>.0.2 on one segment; with
    ``router=True``, ``router`` at 10.<n>.0.2 (operator side) and 10.<n>.1.1 (machine side, also
    ``address["router_machine_side"]``), and ``machine`` at 10.<n>.1.2. ``address[host]`` is a
    host's address on its first segment; ``on(host, segment)`` any other."""

    subnet: int = 77
    router: bool = False
    segments: dict[str, tuple[str, ...]] | None = None
    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:6])
    procs: list[subprocess.Popen] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.segments is None:
            self.segments = ({"operator_site": ("operator", "router"), "machine_site": ("router", "machine")}
                             if self.router else {"site": ("operator", "machine")})
        names = list(dict.fromkeys(h for hosts in self.segments.values() for h in hosts))
        self.hosts = {h: f"tf{k}{self.tag}" for k, h in enumerate(names)}
        self.switch = f"tfsw{self.tag}"
        self._on: dict[tuple[str, str], str] = {}
        self.address: dict[str, str] = {}
        for k, (segment, hosts) in enumerate(self.segments.items()):
            for i, host in enumerate(hosts, start=1):
                addr = f"10.{self.subnet}.{k}.{i}"
                self._on[(host, segment)] = addr
                self.address.setdefault(host, addr)
        if self.router and "router" in self.hosts:
            self.address["router_machine_side"] = self._on[("router", "machine_site")]

    def on(self, host: str, segment: str) -> str:
        return self._on[(host, segment)]

    def __enter__(self) -> "Lab":
        try:
            _ip("netns", "add", self.switch)
            for ns in self.hosts.values():
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            for k, (segment, hosts) in enumerate(self.segments.items()):
                bridge = f"br{k}"
                _ip("-n", self.switch, "link", "add", bridge, "type", "bridge")
                _ip("-n", self.switch, "link", "set", bridge, "up")
                for i, host in enumerate(hosts, start=1):
                    inner, outer = f"tv{k}h{i}{self.tag}", f"tv{k}s{i}{self.tag}"
                    _ip("link", "add", inner, "type", "veth", "peer", "name", outer)
                    _ip("link", "set", outer, "netns", self.switch)
                    _ip("-n", self.switch, "link", "set", outer, "master", bridge)
                    _ip("-n", self.switch, "link", "set", outer, "up")
                    ns = self.hosts[host]
                    _ip("link", "set", inner, "netns", ns)
                    _ip("-n", ns, "addr", "add", f"{self._on[(host, segment)]}/24", "dev", inner)
                    _ip("-n", ns, "link", "set", inner, "up")
        except Exception:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait()
        for ns in (*self.hosts.values(), self.switch):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)  # takes its veth ends along

    def link(self, host: str, segment: str, up: bool) -> None:
        """Plug ``host`` out of (or back into) ``segment``: its veth on the switch goes down (up)."""
        k = list(self.segments).index(segment)
        i = self.segments[segment].index(host) + 1
        _ip("-n", self.switch, "link", "set", f"tv{k}s{i}{self.tag}", "up" if up else "down")

    def start(self, host: str, args: list[str], log: Path, stdin=None) -> subprocess.Popen:
        """``teleforce ARGS`` inside ``host``'s namespace at the role's priority, output to ``log``."""
        return self.spawn(host, role_argv(*args), log, stdin)

    def start_router(self, host: str, args: list[str], log: Path, timeout_s: float = 15.0) -> subprocess.Popen:
        """``teleforce router ARGS`` in ``host``, returned once it listens: a client that finds no router
        listening gives up, so clients start after this."""
        proc = self.start(host, ["router", *args], log)
        deadline = time.monotonic() + timeout_s
        while "listening" not in log.read_text():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the router on {host} is not listening after {timeout_s:g} s (log: {log})")
            time.sleep(0.05)
        return proc

    def spawn(self, host: str, argv: list[str], log: Path, stdin=None) -> subprocess.Popen:
        """Any program inside ``host``'s namespace, output to ``log``; killed when the lab closes."""
        fh = open(log, "w")
        proc = subprocess.Popen(["ip", "netns", "exec", self.hosts[host], *argv], stdout=fh,
                                stderr=subprocess.STDOUT, stdin=stdin, env=ENV, text=True)
        self.procs.append(proc)
        return proc
