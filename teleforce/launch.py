"""The command line that starts a role as its own process, at the role's priority.

The loops (the slave, the simulated machine that plays its CAN devices, and the master) run
under SCHED_FIFO (``chrt``), as the systemd units start them (``CPUSchedulingPolicy=fifo``): on a
busy host a loop held off the CPU for more than the valve drivers' 50 ms is a stop, rightly, so
the loops must not queue behind tools, and the round trip must not grow with what else runs (a
150 s soak beside a busy process: RTT p99 1.04–1.07 ms per window under SCHED_FIFO, 2.1–3.2 ms at
nice −10). The slave and the machine outrank the master: on one host the machine's side comes
first. Where SCHED_FIFO is not permitted (no root, no RLIMIT_RTPRIO) or ``TELEFORCE_REALTIME=0``
is set, the loops run at nice −10 where permitted (root or RLIMIT_NICE), else at the normal
priority. Observers (recorder, display) run at nice +10: they only watch.
"""

from __future__ import annotations

import os
import resource
import shutil
import sys

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
CLI = [sys.executable, "-m", "teleforce.cli"]
NICE = {"slave": -10, "sim": -10, "master": -10, "record": 10, "display": 10, "hostwatch": -10}
# SCHED_FIFO priorities (1–99). The host watch's sleeper sits above every loop: what holds it off
# is the host, never a loop of ours (teleforce.lab.hostwatch).
REALTIME = {"slave": 20, "sim": 20, "master": 10, "hostwatch": 30}


def may_raise_priority(nice: int) -> bool:
    """Whether this process may start a child at ``nice`` below its own (root, or RLIMIT_NICE)."""
    if os.geteuid() == 0:
        return True
    soft, _ = resource.getrlimit(resource.RLIMIT_NICE)  # the ceiling is 20 − soft
    return soft == resource.RLIM_INFINITY or 20 - soft <= os.nice(0) + nice


def niced(argv: list[str], nice: int) -> list[str]:
    """``argv`` run at ``nice`` (relative to this process) where permitted, else as it is."""
    if nice == 0 or (nice < 0 and not may_raise_priority(nice)) or not shutil.which("nice"):
        return argv
    return ["nice", "-n", str(nice), *argv]


def stop_processes(procs, timeout_s: float = 15.0) -> None:
    """SIGINT to each process still running, in the order given, then wait for each; one that
    does not stop within ``timeout_s`` is killed."""
    import signal
    import subprocess

    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def sigterm_interrupts() -> None:
    """SIGTERM (``kill``, systemd, a CI timeout) raised as KeyboardInterrupt, as Ctrl-C is: a
    command that starts the roles as processes then stops them in its ``finally``, none left over."""
    import signal

    signal.signal(signal.SIGTERM, _interrupt)


def realtime(argv: list[str], priority: int) -> list[str]:
    """``argv`` under SCHED_FIFO at ``priority`` where permitted (``chrt``), else as it is."""
    if not priority or not shutil.which("chrt") or not may_realtime(priority):
        return argv
    return ["chrt", "--fifo", str(priority), *argv]


def may_realtime(priority: int) -> bool:
    """Whether this process may start a child under SCHED_FIFO at ``priority`` (root, or RLIMIT_RTPRIO)."""
    if os.environ.get("TELEFORCE_REALTIME", "1") == "0":
        return False
    if os.geteuid() == 0:
        return True
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return soft == resource.RLIM_INFINITY or priority <= soft


def at_priority(argv: list[str], role: str) -> list[str]:
    """``argv`` at ``role``'s priority: SCHED_FIFO where permitted, else its nice level where permitted."""
    fifo = realtime(argv, REALTIME.get(role, 0))
    return fifo if fifo is not argv else niced(argv, NICE.get(role, 0))


def role_argv(role: str, *args: str) -> list[str]:
    """``teleforce ROLE ARGS`` as a command line at the role's priority."""
    return at_priority([*CLI, role, *args], role)
