"""The host watch notes freezes: a sleeper held off the CPU (here by SIGSTOP) reports the gap."""

import signal
import time

from teleforce.lab.hostwatch import HostWatch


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
