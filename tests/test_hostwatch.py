"""The host watch notes freezes: a sleeper held off the CPU (here by SIGSTOP) reports the gap."""

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from conftest import HostFroze
from teleforce.lab.hostwatch import HostWatch
from teleforce.launch import at_priority, may_realtime


def test_a_held_sleeper_reports_the_freeze():
    watch = HostWatch(freeze_ms=25.0)
    try:
        time.sleep(1.0)  # started and sleeping
        t0 = time.monotonic()
        watch._proc.send_signal(signal.SIGSTOP)
        time.sleep(0.2)
        watch._proc.send_signal(signal.SIGCONT)
        deadline = time.monotonic() + 5
        while watch.worst_since(t0) is None and time.monotonic() < deadline:
            time.sleep(0.05)
        freeze = watch.worst_since(t0)
        assert freeze is not None and 180 <= freeze.gap_ms <= 1000, freeze
        assert watch.worst_since(time.monotonic() + 1) is None
    finally:
        watch.close()


def _steal_ticks() -> int:
    """The time the hypervisor ran something else on this VM's vCPUs (/proc/stat, in ticks)."""
    with open("/proc/stat") as fh:
        fields = fh.readline().split()
    return int(fields[8]) if len(fields) > 8 else 0


HOG = "import time\nend = time.monotonic() + 0.3\nwhile time.monotonic() < end: pass\n"


@pytest.mark.skipif(not (shutil.which("chrt") and may_realtime(30)), reason="needs SCHED_FIFO (root or RLIMIT_RTPRIO)")
def test_loops_busy_on_every_core_are_no_freeze_of_the_host():
    """The sleeper sits above every loop: our own loops, however busy, never pass for a frozen host."""
    watch = HostWatch(freeze_ms=25.0)
    try:
        time.sleep(1.0)
        t0, stolen = time.monotonic(), _steal_ticks()
        hogs = [subprocess.Popen(at_priority([sys.executable, "-c", HOG], "slave")) for _ in range(os.cpu_count() or 1)]
        for h in hogs:
            h.wait()
        time.sleep(0.2)
        freeze = watch.worst_since(t0)
        if freeze is not None and _steal_ticks() > stolen:
            # The hypervisor ran something else on a vCPU meanwhile (its steal time rose): a freeze
            # of the host, which may hold one vCPU and not the other, so the session's watch can
            # miss it. Rerun, as any test failing while the host froze.
            raise HostFroze(f"{freeze}, and the vCPUs' steal time rose meanwhile")
        assert freeze is None, freeze
    finally:
        watch.close()
