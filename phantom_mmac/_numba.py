"""How the package compiles its kernels, in one place: the numba options, the batch size above
which a kernel runs on all cores, and serial/parallel copies of one source under two names."""

from __future__ import annotations

import types
from collections.abc import Callable

import numba as nb

# cache: compiled once per machine; nogil: other threads run meanwhile; no fastmath, so the
# compiler keeps IEEE operation order and contracts no multiply-add into an FMA: every result is
# the same to the bit on every IEEE-754 machine, with or without FMA or wide vectors.
JIT = {"cache": True, "nogil": True, "fastmath": False}

# A small function called in a loop: compiled once and inlined by LLVM into every caller, so a
# loop over lanes that calls it still becomes packed code. numba's own inline="always" instead
# copies the callee's IR into each call site and types it again there, the slowest part of a
# cold compile (a second per inlined sincos). The numpy error model: no zero-division branch
# (these functions' divisors are nonzero by construction), named here because a function
# compiled for a caller would otherwise inherit the caller's.
INLINE_JIT = {**JIT, "forceinline": True, "error_model": "numpy"}

PARALLEL_MIN_BATCH = 256  # envs; below this, thread hand-off costs more than it saves
# The serial and the parallel compilation of a kernel are two functions (:func:`variant`), the
# caller picks one by the batch size: one function calling both behind a run-time flag would
# embed the parallel code in every call; loaded from numba's cache it then needs the thread
# pool even for one env (a segmentation fault when the pool was not started), and a forked
# child of such a process cannot run it (GNU OpenMP refuses). A parallel kernel makes no
# records (NamedTuples of arrays): made inside it, numba's parallel pass can drop stores into
# their arrays; the serial function it calls per chunk makes them.


def variant(func: Callable, suffix: str, **names: Callable) -> Callable:
    """A copy of ``func`` under another name, its global ``names`` rebound: numba's on-disk
    cache is keyed by the function's qualified name, so two compilations of one source (serial
    and parallel, or over other functions ``names``) need two names (otherwise one loads the
    other's machine code)."""
    env = {**func.__globals__, **names} if names else func.__globals__
    clone = types.FunctionType(func.__code__, env, func.__name__ + suffix)
    clone.__qualname__ = func.__qualname__ + suffix
    return clone


def start_threads() -> None:
    """Start numba's thread pool (once; later calls are no-ops), before a parallel kernel: one
    loaded from the cache does not always start it itself."""
    nb.get_num_threads()
