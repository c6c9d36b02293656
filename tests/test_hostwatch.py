"""The host watch notes freezes: a sleeper held off its CPU (here by SIGSTOP) reports the gap."""

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from teleforce.lab.hostwatch import Freeze, HostWatch, merge
from teleforce.launch import at_priority, may_realtime


def _cpus_allowed(pid: int) -> str:
    with open(f"/proc/{pid}/status") as fh:
        return next(line.split()[1] for line in fh if line.startswith("Cpus_allowed_list:"))


def test_a_held_sleeper_reports_the_freeze_of_its_cpu():
    watch = HostWatch(freeze_ms=25.0)
    try:
        time.sleep(1.0)  # started and sleeping
        cpus = sorted(os.sched_getaffinity(0))
        assert [_cpus_allowed(p.pid) for p in watch._procs] == [str(c) for c in cpus]  # one sleeper pinned to each
        held = watch._procs[-1]
        t0 = time.monotonic()
        held.send_signal(signal.SIGSTOP)
        time.sleep(0.2)
        held.send_signal(signal.SIGCONT)
        deadline = time.monotonic() + 5
        while watch.worst_since(t0) is None and time.monotonic() < deadline:
            time.sleep(0.05)
        freeze = watch.worst_since(t0)
        assert freeze is not None and 180 <= freeze.gap_ms <= 1000 and freeze.cpu == cpus[-1], freeze
        assert watch.worst_since(time.monotonic() + 1) is None
    finally:
        watch.close()


def test_a_freeze_seen_on_both_cpus_counts_once_as_its_longest():
    both = [Freeze(10.100, 80.0, 0), Freeze(10.103, 70.0, 1)]  # the whole host held, 10.020 to 10.103
    one = [Freeze(12.000, 40.0, 1)]  # one vCPU held
    assert merge([*one, *both]) == [Freeze(10.100, 80.0, 0), Freeze(12.000, 40.0, 1)]
    assert merge([Freeze(1.0, 30.0, 0), Freeze(1.5, 30.0, 1)]) == [Freeze(1.0, 30.0, 0), Freeze(1.5, 30.0, 1)]


HOG = "import time\nend = time.monotonic() + 0.3\nwhile time.monotonic() < end: pass\n"


@pytest.mark.skipif(not (shutil.which("chrt") and may_realtime(30)), reason="needs SCHED_FIFO (root or RLIMIT_RTPRIO)")
def test_loops_busy_on_every_core_are_no_freeze_of_the_host():
    """The sleeper sits above every loop: our own loops, however busy, never pass for a frozen host."""
    watch = HostWatch(freeze_ms=25.0)
    try:
        time.sleep(1.0)
        t0 = time.monotonic()
        hogs = [subprocess.Popen(at_priority([sys.executable, "-c", HOG], "slave")) for _ in range(os.cpu_count() or 1)]
        for h in hogs:
            h.wait()
        time.sleep(0.2)
        # A freeze of the host itself meanwhile, on either vCPU, the session's watch sees too:
        # the test is rerun (conftest's HostFroze).
        assert watch.worst_since(t0) is None, watch.worst_since(t0)
    finally:
        watch.close()
