"""What a soak samples of each process, from /proc: resident memory, open files, CPU time.

Linux only (the soak's processes run here). ``sample`` never raises for a process that has gone:
it returns None, and the soak reports the process as dead.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
PAGE_BYTES = os.sysconf("SC_PAGE_SIZE")


@dataclass(frozen=True, slots=True)
class Sample:
    t_s: float  # the soak's clock
    rss_bytes: int
    open_fds: int
    cpu_s: float  # user + system time since the process started


def sample(pid: int, t_s: float) -> Sample | None:
    try:
        with open(f"/proc/{pid}/statm") as fh:
            rss_pages = int(fh.read().split()[1])
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (FileNotFoundError, ProcessLookupError, PermissionError, IndexError, ValueError):
        return None
    utime, stime = int(fields[11]), int(fields[12])  # fields 14 and 15 of stat, counted after the name
    return Sample(t_s, rss_pages * PAGE_BYTES, fds, (utime + stime) / CLOCK_TICKS)


def growth_per_hour(samples: list[Sample], warmup_s: float, key: str = "rss_bytes") -> float:
    """The least-squares slope of ``key`` after ``warmup_s``, per hour (0 with too few samples)."""
    import numpy as np

    after = [s for s in samples if s.t_s >= warmup_s]
    if len(after) < 3:
        return 0.0
    t = np.array([s.t_s for s in after])
    v = np.array([getattr(s, key) for s in after], dtype=float)
    if np.ptp(t) <= 0.0:
        return 0.0
    return float(np.polyfit(t, v, 1)[0] * 3600.0)


def cpu_percent(samples: list[Sample]) -> float:
    """Mean share of one core over the samples."""
    if len(samples) < 2 or samples[-1].t_s <= samples[0].t_s:
        return 0.0
    return 100.0 * (samples[-1].cpu_s - samples[0].cpu_s) / (samples[-1].t_s - samples[0].t_s)
