"""The command line that starts a role as its own process, at the role's priority.

The machine's loops (the slave, and the simulated machine that plays its CAN devices) run at
nice −10, as the systemd units start the slave (``Nice=-10``): on a busy host a loop held off the
CPU for more than the valve drivers' 50 ms is a stop, rightly, so the loops must not queue
behind tools. Observers (recorder, display) run at +10: they only watch. Raising a priority
needs root or an RLIMIT_NICE that allows it; without either a role runs at the normal priority.
"""

from __future__ import annotations

import os
import resource
import shutil
import sys

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
CLI = [sys.executable, "-m", "teleforce.cli"]
NICE = {"slave": -10, "sim": -10, "record": 10, "display": 10}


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


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def sigterm_interrupts() -> None:
    """SIGTERM (``kill``, systemd, a CI timeout) raised as KeyboardInterrupt, as Ctrl-C is: a
    command that starts the roles as processes then stops them in its ``finally``, none left over."""
    import signal

    signal.signal(signal.SIGTERM, _interrupt)


def role_argv(role: str, *args: str) -> list[str]:
    """``teleforce ROLE ARGS`` as a command line, niced as the role asks where permitted."""
    return niced([*CLI, role, *args], NICE.get(role, 0))
