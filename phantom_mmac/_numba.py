"""How the package compiles its kernels, in one place: the numba options, the batch size above
which a kernel runs on all cores, and serial/parallel copies of one source under two names."""

from __future__ import annotations

import types
from collections.abc import Callable

# cache: compiled once per machine; nogil: other threads run meanwhile; no fastmath, so the
# compiler keeps IEEE operation order and every result is the same to the bit everywhere.
JIT = {"cache": True, "nogil": True, "fastmath": False}

PARALLEL_MIN_BATCH = 256  # envs; below this, thread hand-off costs more than it saves


def variant(func: Callable, suffix: str) -> Callable:
    """A copy of ``func`` under another name: numba's on-disk cache is keyed by the function's
    qualified name, so the serial and the parallel compilation of one source need two names
    (otherwise one loads the other's machine code)."""
    clone = types.FunctionType(func.__code__, func.__globals__, func.__name__ + suffix)
    clone.__qualname__ = func.__qualname__ + suffix
    return clone
