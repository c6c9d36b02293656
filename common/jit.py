"""Compiled numerics: ``jit`` compiles a function of floats and tuples with numba where it is
installed (cached beside the source, so a process after the first loads it), and leaves it the
same Python function where it is not, or under ``NUMBA_DISABLE_JIT=1``. The one module that
imports numba."""

from __future__ import annotations

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; a bare environment still runs
    njit = None


def jit(fn):
    return fn if njit is None else njit(cache=True, nogil=True)(fn)


COMPILED = njit is not None
