"""Figures rendered side by side: the report's PNGs are independent of each other, and drawn
one after another they were the longest serial part of a default ``evaluate`` (matplotlib's
layout and text, about 1 s a figure).

A figure is a :data:`FigureJob`: its file name, a module-level function returning PNG bytes
and the function's arguments (traces and metrics: small, pickled to a worker). With more than
one worker, the jobs start on a pool of spawned processes when :func:`rendering` is entered,
so the workers' start and the first figures overlap what the caller writes meanwhile."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from multiprocessing import get_context
from typing import Any

from phantom_mmac._runtime import ignore_stop_signals

FigureJob = tuple[str, Callable[..., bytes], tuple[Any, ...]]


def _draw(job: FigureJob) -> bytes:
    _, draw, args = job
    return draw(*args)


@contextlib.contextmanager
def rendering(jobs: Sequence[FigureJob], workers: int) -> Iterator[Callable[[], dict[str, bytes]]]:
    """Render ``jobs`` on ``workers`` processes, at most one per core of this machine (the
    evaluation's workers may be a cluster's), in this process for one worker or one job.
    Yields a function that waits for them and returns the PNG bytes by file name, in the
    jobs' order. On the way out the pool's workers are ended, finished or not."""
    names = [name for name, _, _ in jobs]
    workers = min(workers, len(jobs), os.cpu_count() or 1)
    if workers <= 1:
        yield lambda: {name: _draw(job) for name, job in zip(names, jobs, strict=True)}
        return
    pool = get_context("spawn").Pool(workers, initializer=ignore_stop_signals)
    try:
        pending = pool.map_async(_draw, jobs, chunksize=1)
        yield lambda: dict(zip(names, pending.get(), strict=True))
    finally:
        pool.terminate()
        pool.join()
