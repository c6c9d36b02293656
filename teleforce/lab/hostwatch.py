"""Freezes of the host itself: a tiny process that only sleeps, and notes when it woke late.

A control loop held off the CPU longer than the valve drivers' timeout stops the machine, and
rightly so; but on a shared virtual machine the whole host sometimes freezes for tens of
milliseconds (seen here: 35 to 166 ms, every half minute or so, idle). A trip then says nothing
about teleforce. ``HostWatch`` runs ``python -m teleforce.lab.hostwatch`` above every loop's priority
(SCHED_FIFO 30 where permitted: a loop of ours busy on every core cannot hold it off) and keeps the
freezes it saw, stamped on the system-wide monotonic clock, so a run (or a test) can
tell a frozen host from a fault of its own.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from dataclasses import dataclass

from teleforce.launch import at_priority

PERIOD_S = 0.002
FREEZE_MS = 25.0  # a sleeper above the loops' priority that wakes this late was not scheduled: the host froze


@dataclass(frozen=True, slots=True)
class Freeze:
    end_s: float  # time.monotonic() at waking
    gap_ms: float


class HostWatch:
    """Starts the sleeper; ``worst_since(t)`` is the longest freeze that ended after ``t``."""

    def __init__(self, freeze_ms: float = FREEZE_MS) -> None:
        argv = at_priority([sys.executable, "-m", "teleforce.lab.hostwatch", str(freeze_ms)], "hostwatch")
        self._proc = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
        self.freezes: list[Freeze] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self._proc.stdout:
            end_s, gap_ms = map(float, line.split())
            with self._lock:
                self.freezes.append(Freeze(end_s, gap_ms))

    def worst_since(self, t_s: float) -> Freeze | None:
        with self._lock:
            seen = [f for f in self.freezes if f.end_s >= t_s]
        return max(seen, key=lambda f: f.gap_ms, default=None)

    def close(self) -> None:
        self._proc.terminate()
        self._proc.wait()


def main(freeze_ms: float = FREEZE_MS) -> None:
    previous = time.monotonic()
    while True:
        time.sleep(PERIOD_S)
        now = time.monotonic()
        gap_ms = (now - previous) * 1e3
        if gap_ms > freeze_ms:
            print(f"{now:.6f} {gap_ms:.1f}", flush=True)
        previous = now


if __name__ == "__main__":
    try:
        main(float(sys.argv[1]) if len(sys.argv) > 1 else FREEZE_MS)
    except (KeyboardInterrupt, BrokenPipeError):
        pass
