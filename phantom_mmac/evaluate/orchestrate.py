"""Where an evaluation's episodes run: every run of the chosen scenarios cut into tasks (batches
of plants), played in this process, on a process pool or on a Dask distributed cluster, and
merged back into one :class:`~phantom_mmac.evaluate.runner.RunResult` per run.

A task is whole batches of the runner (``MAX_BATCH`` plants, the last one of a run the rest),
the batches the process pool plays. A task's size and the place it runs change the wall time
only, never a number (every episode and every metric is bit-identical whatever its batch,
tested); no task cuts a batch because a smaller batch costs more per plant (the shared
``STEP_SECONDS`` below).

Batches per task on a cluster (:func:`cluster_task_size`), from the measured cost of a task,
``task_seconds = batches · steps · STEP_SECONDS + plants · steps · ENV_STEP_SECONDS``: one,
and more only while the scheduler would spend more than ``SCHEDULER_SHARE`` of the time on
tasks (``W · TASK_OVERHEAD / task_seconds`` for ``W`` busy workers), as long as every worker
still gets ``TASKS_PER_WORKER`` tasks (all busy, a short tail, results that stream back).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from multiprocessing import get_context
from typing import Any

from phantom_mmac._runtime import Interrupted, ignore_stop_signals
from phantom_mmac.cluster import SchedulerLost, scheduler_lost
from phantom_mmac.evaluate.runner import MAX_BATCH, RunResult, run_scenario_run
from phantom_mmac.evaluate.scenarios import PolicyRun, Scenario

CONTROL_PERIOD = 0.005  # s: one env step
# The cost model of a task (benchmarks/bench_cluster.py measures it): core seconds of one
# control step of a batch, shared by its plants (policy and env calls, the runner's
# recording), and per plant in the batch; pd, the cheapest policy, so that the scheduler
# bound holds for the others; on the project's 2-core machine at a load average of 3.5.
STEP_SECONDS = 80e-6
ENV_STEP_SECONDS = 4.0e-6
# s: the scheduler's work per task, distributed's documented ≈ 1 ms (measured 14 ms on the
# shared 2-core machine at a load average of 6, where the scheduler got a fraction of a core)
TASK_OVERHEAD = 1.0e-3
TASKS_PER_WORKER = 4
SCHEDULER_SHARE = 0.01
# a task that raises on a worker runs again up to this many times (the tasks of a worker
# that dies the scheduler reassigns by itself, up to distributed.scheduler.allowed-failures)
RETRIES = 2


@dataclasses.dataclass(frozen=True)
class Task:
    """Some plants (``seeds``) of one run; ``first``: the run's first task, which keeps the
    scenario's traces."""

    scenario: Scenario
    run: PolicyRun
    seeds: list[int]
    first: bool


def make_tasks(
    scenarios: Sequence[Scenario], n_seeds: int | None, sizes: Mapping[str, int] | None = None
) -> list[Task]:
    """The tasks of every run of ``scenarios``, in scenario, run and seed order:
    ``sizes[scenario name]`` plants each (default ``MAX_BATCH``), the last one the rest.
    ValueError for a size that would cut a runner batch (not a multiple of ``MAX_BATCH``,
    and smaller than the run)."""
    tasks = []
    for sc in scenarios:
        seeds = sc.seeds(n_seeds)
        size = MAX_BATCH if sizes is None else sizes[sc.name]
        if size < len(seeds) and size % MAX_BATCH:
            raise ValueError(
                f"tasks of scenario {sc.name}: {size} plants would cut the runner's batches; "
                f"expected a multiple of {MAX_BATCH} or at least {len(seeds)}"
            )
        for run in sc.runs:
            for b in range(0, len(seeds), size):
                tasks.append(Task(sc, run, seeds[b : b + size], b == 0))
    return tasks


def task_seconds(plants: int, steps: int) -> float:
    """Estimated core seconds of a task of ``plants`` episodes of ``steps`` control steps
    (played in batches of at most ``MAX_BATCH``)."""
    batches = math.ceil(plants / MAX_BATCH)
    return steps * (batches * STEP_SECONDS + plants * ENV_STEP_SECONDS)


def cluster_task_size(n_plants: int, n_runs: int, steps: int, n_workers: int) -> int:
    """Plants per task for ``n_runs`` runs of ``n_plants`` episodes of ``steps`` control steps
    on ``n_workers`` workers (one thread each), by the rule of the module docstring."""
    per_run = math.ceil(n_plants / MAX_BATCH)
    if per_run == 1:
        return n_plants
    # batches per task that still leave every worker TASKS_PER_WORKER tasks
    most = min(per_run, max(1, n_runs * per_run // (TASKS_PER_WORKER * n_workers)))
    k = 1
    while k < most and n_workers * TASK_OVERHEAD > SCHEDULER_SHARE * task_seconds(
        k * MAX_BATCH, steps
    ):
        k += 1
    return k * MAX_BATCH


def cluster_task_sizes(
    scenarios: Sequence[Scenario], n_seeds: int | None, n_workers: int
) -> dict[str, int]:
    """:func:`cluster_task_size` of each scenario, by name."""
    return {
        sc.name: cluster_task_size(
            len(sc.seeds(n_seeds)),
            len(sc.runs),
            math.ceil(sc.duration / CONTROL_PERIOD),
            n_workers,
        )
        for sc in scenarios
    }


def run_task(task: Task) -> RunResult:
    """Play one task (in a worker process or on a cluster's worker)."""
    keep = None if task.first else 0  # None: the scenario's own number of traces
    return run_scenario_run(task.scenario, task.run, task.seeds, keep_traces=keep)


def run_task_on_one_thread(task: Task) -> RunResult:
    """:func:`run_task` in a worker that shares the machine's cores with other workers (a pool's,
    a cluster's): its kernels on one numba thread, and a learned agent's network on one torch
    thread. A batch of 256 envs or more takes the parallel kernels, and two workers each running
    them on both cores made the Monte Carlo 2.5× slower; two workers each running torch on both
    cores of the loaded 2-core machine took 5 to 50 ms for a prediction of 50 envs that one
    thread makes in 1 ms, with the same bits (numba's ``set_num_threads`` applies to the calling
    thread, the one that plays the task; torch's to the process). torch is imported for the
    tasks of learned agents, which load it anyway, and set whenever a plug-in loaded it."""
    import numba

    numba.set_num_threads(1)
    if task.run.model_path is not None or "torch" in sys.modules:
        import torch

        torch.set_num_threads(1)
    return run_task(task)


def merge(parts: list[RunResult]) -> RunResult:
    """One run's parts (in seed order) as one result; wall time the sum of the tasks'."""
    import numpy as np

    first = parts[0]
    return dataclasses.replace(
        first,
        seeds=[s for p in parts for s in p.seeds],
        metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics},
        termination_reasons=[r for p in parts for r in p.termination_reasons],
        wall_time=sum(p.wall_time for p in parts),
        traces=next((p.traces for p in parts if p.traces), {}),
    )


class _Collected:
    """The parts of the runs as they come back, in any order."""

    def __init__(self, tasks: Sequence[Task]) -> None:
        self.expected = Counter((t.scenario.name, t.run.label) for t in tasks)
        self.order = {(t.scenario.name, t.run.label): i for i, t in enumerate(tasks)}
        self.parts: dict[tuple[str, str], list[RunResult]] = {}

    def add(self, part: RunResult) -> None:
        self.parts.setdefault((part.scenario, part.label), []).append(part)

    def finished(self) -> list[RunResult]:
        """The runs whose every part came back, merged, in scenario and run order."""
        merged = [
            merge(sorted(p, key=lambda r: r.seeds[0]))
            for key, p in self.parts.items()
            if len(p) == self.expected[key]
        ]
        return sorted(merged, key=lambda r: self.order[(r.scenario, r.label)])


@contextlib.contextmanager
def _on_pool(tasks: list[Task], workers: int) -> Iterator[Iterable[RunResult]]:
    """The tasks' results as they finish: in this process for one worker, else on a pool."""
    if workers == 1:
        yield map(run_task, tasks)
        return
    # multiprocessing's Pool (not concurrent.futures): it can end its workers at once
    pool = get_context("spawn").Pool(min(workers, len(tasks)), initializer=ignore_stop_signals)
    try:
        yield pool.imap_unordered(run_task_on_one_thread, tasks)
    finally:
        pool.terminate()
        pool.join()


def _as_finished(futures: list[Any]) -> Iterator[RunResult]:
    from distributed import as_completed

    for future in as_completed(futures):
        try:
            result = future.result()
        except Exception as exc:
            if scheduler_lost(exc):
                raise SchedulerLost() from None
            raise
        future.release()  # the worker may forget it: it is ours now
        yield result


@contextlib.contextmanager
def _on_cluster(tasks: list[Task], client: Any) -> Iterator[Iterable[RunResult]]:
    """The tasks' results as they finish on the cluster of ``client``; on the way out (an
    interruption, a task's error) the tasks still out are cancelled."""
    futures = client.map(run_task_on_one_thread, tasks, retries=RETRIES, pure=False)
    try:
        yield _as_finished(futures)
    except SchedulerLost:
        raise  # nobody left to cancel them with
    except BaseException:
        client.cancel(futures)
        raise


def n_cluster_workers(client: Any) -> int:
    """Tasks the cluster of ``client`` runs at once (its workers' threads), at least 1."""
    return max(1, sum(client.nthreads().values()))


def run_all(
    scenarios: Sequence[Scenario],
    n_seeds: int | None,
    workers: int,
    quiet: bool,
    client: Any = None,
    sizes: Mapping[str, int] | None = None,
) -> list[RunResult]:
    """Play every run of every scenario; results in scenario and run order.

    Without ``client`` on ``workers`` processes, ``MAX_BATCH`` plants per task; with a
    ``distributed.Client`` on its cluster, sized by :func:`cluster_task_sizes` unless
    ``sizes`` (plants per task by scenario name) is given. The progress bar counts tasks as
    they finish. An :class:`~phantom_mmac._runtime.Interrupted` raised meanwhile, or a
    :class:`~phantom_mmac.cluster.SchedulerLost`, carries the runs whose every task finished
    as its ``finished`` attribute (same order); the tasks still out are ended."""
    from tqdm import tqdm

    if sizes is None and client is not None:
        sizes = cluster_task_sizes(scenarios, n_seeds, n_cluster_workers(client))
    tasks = make_tasks(scenarios, n_seeds, sizes)
    collected = _Collected(tasks)
    bar = tqdm(total=len(tasks), desc="evaluate", unit="run", disable=quiet, file=sys.stderr)
    try:
        on = _on_pool(tasks, workers) if client is None else _on_cluster(tasks, client)
        with on as results:
            for res in results:
                collected.add(res)
                bar.update()
    except (Interrupted, SchedulerLost) as stop:
        stop.finished = collected.finished()
        raise
    finally:
        bar.close()
    return collected.finished()
