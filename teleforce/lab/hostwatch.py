"""Freezes of the host itself: tiny processes that only sleep, and note when they woke late.

A control loop held off the CPU longer than the valve drivers' timeout stops the machine, and
rightly so; but on a shared virtual machine the whole host sometimes freezes for tens of
milliseconds (seen here: 35 to 166 ms, every half minute or so, idle). A trip then says nothing
about teleforce. ``HostWatch`` runs ``python -m teleforce.lab.hostwatch`` above every loop's priority
(SCHED_FIFO 30 where permitted: a loop of ours busy on every core cannot hold it off) and keeps the
freezes it saw, stamped on the system-wide monotonic clock, so a run (or a test) can
tell a frozen host from a fault of its own.

One sleeper is pinned to each CPU: the hypervisor may hold one vCPU and not the other (seen here:
100 ms), and a single sleeper, waking wherever it last slept, saw only the freezes of that one.
"""

from __future__ import annotations

import os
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
    cpu: int = -1  # the CPU whose sleeper woke late


def merge(freezes: list[Freeze]) -> list[Freeze]:
    """``freezes`` in order of waking, those that overlap in time (on several CPUs: the whole host
    held) counted once, as the longest of them."""
    merged: list[Freeze] = []
    for f in sorted(freezes, key=lambda f: f.end_s):
        if merged and f.end_s - f.gap_ms * 1e-3 < merged[-1].end_s:
            merged[-1] = max(merged[-1], f, key=lambda g: g.gap_ms)
        else:
            merged.append(f)
    return merged


class HostWatch:
    """Starts a sleeper on each CPU; ``worst_since(t)`` is the longest freeze that ended after ``t``."""

    def __init__(self, freeze_ms: float = FREEZE_MS) -> None:
        self._procs = [subprocess.Popen(at_priority([sys.executable, "-m", "teleforce.lab.hostwatch", str(freeze_ms),
                                                     str(cpu)], "hostwatch"), stdout=subprocess.PIPE, text=True)
                       for cpu in sorted(os.sched_getaffinity(0))]
        self.freezes: list[Freeze] = []
        self._lock = threading.Lock()
        for proc in self._procs:
            threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            end_s, gap_ms, cpu = line.split()
            with self._lock:
                self.freezes.append(Freeze(float(end_s), float(gap_ms), int(cpu)))

    def worst_since(self, t_s: float) -> Freeze | None:
        with self._lock:
            seen = [f for f in self.freezes if f.end_s >= t_s]
        return max(seen, key=lambda f: f.gap_ms, default=None)

    def stalls(self) -> list[Freeze]:
        """The freezes seen, each held span of the host once (``merge``)."""
        with self._lock:
            return merge(self.freezes)

    def close(self) -> None:
        for proc in self._procs:
            proc.terminate()
        for proc in self._procs:
            proc.wait()


def main(freeze_ms: float = FREEZE_MS, cpu: int = -1) -> None:
    """Sleep, and print ``stamp gap_ms cpu`` for each late waking (on ``cpu`` alone, if given)."""
    if cpu >= 0:
        os.sched_setaffinity(0, {cpu})
    previous = time.monotonic()
    while True:
        time.sleep(PERIOD_S)
        now = time.monotonic()
        gap_ms = (now - previous) * 1e3
        if gap_ms > freeze_ms:
            print(f"{now:.6f} {gap_ms:.1f} {cpu}", flush=True)
        previous = now


if __name__ == "__main__":
    try:
        main(*(f(a) for f, a in zip((float, int), sys.argv[1:])))
    except (KeyboardInterrupt, BrokenPipeError):
        pass
