"""evaluate on a Dask distributed cluster: the same rows as the process pool, task sizes by
the documented rule, an unreachable address, a dying worker and a scheduler that goes away.

Real engines throughout: a LocalCluster of worker processes, and ``dask scheduler`` /
``dask worker`` processes for the faults."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import phantom_mmac.cli as top_cli
from phantom_mmac.evaluate import orchestrate
from phantom_mmac.evaluate.orchestrate import (
    MAX_BATCH,
    SCHEDULER_SHARE,
    TASK_OVERHEAD,
    TASKS_PER_WORKER,
    cluster_task_size,
    task_seconds,
)
from phantom_mmac.evaluate.scenarios import SCENARIOS

distributed = pytest.importorskip("distributed")

REPO = Path(__file__).resolve().parents[1]
COMMAND = REPO / ".venv" / "bin" / "phantom-mmac"
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
TIMEOUT = 300  # s: a hung command fails the test instead of hanging the suite
LOST_WITHIN = 30  # s: from the scheduler's death to evaluate's exit (issue: "about 30 s")
EVALUATE = "phantom-mmac evaluate: "
# three runs of one 6 s episode: the faults strike while the second or third is out
THREE_RUNS = ["--scenario", "paper_state_feedback", "--policy", "pd", "--policy",
              "computed_torque", "--policy", "cac", "--seeds", "1", "--duration", "6"]  # fmt: skip


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _folder(parent: Path) -> Path:
    (folder,) = parent.iterdir()
    return folder


# ------------------------------------------------------------------- the rule of task sizes


def _share(size: int, steps: int, workers: int) -> float:
    """The scheduler's share of the time with tasks of ``size`` plants."""
    return workers * TASK_OVERHEAD / task_seconds(size, steps)


def test_a_thousand_plants_on_two_workers_are_the_runner_batches():
    # 11 runs x 2 batches leave 2 workers more than 4 tasks each, and one batch of 512 plants
    # (10 s by the cost model) makes the scheduler's share 0.02 %
    assert cluster_task_size(1000, 11, 4800, 2) == MAX_BATCH
    assert _share(MAX_BATCH, 4800, 2) < SCHEDULER_SHARE


# 6 s episodes: short enough that one batch of 512 plants leaves a hundred workers' scheduler
# above 1 % of the time (at 24 s it is just below)
STEPS = 1200


def test_a_hundred_workers_get_whole_batches_until_the_scheduler_is_below_one_percent():
    size = cluster_task_size(400_000, 8, STEPS, 100)
    assert size % MAX_BATCH == 0 and size > MAX_BATCH
    assert _share(size, STEPS, 100) <= SCHEDULER_SHARE < _share(size - MAX_BATCH, STEPS, 100)
    # and the workers stay busy: at least TASKS_PER_WORKER tasks each
    assert 8 * math.ceil(400_000 / size) >= TASKS_PER_WORKER * 100


def test_growing_tasks_never_leaves_workers_without_tasks():
    # 1000 plants x 8 runs are 16 batches for 100 workers: one batch per task although the
    # scheduler's share is then above 1 % (idle workers would cost more)
    assert _share(MAX_BATCH, STEPS, 100) > SCHEDULER_SHARE
    assert cluster_task_size(1000, 8, STEPS, 100) == MAX_BATCH
    # 8 runs x 100 batches on 100 workers: the scheduler would want 4 batches per task, but
    # 800 batches / 2 per task are the 400 tasks that give every worker 4
    assert _share(3 * MAX_BATCH, STEPS, 100) > SCHEDULER_SHARE >= _share(4 * MAX_BATCH, STEPS, 100)
    assert cluster_task_size(100 * MAX_BATCH, 8, STEPS, 100) == 2 * MAX_BATCH


def test_runs_of_one_batch_are_one_task():
    # a task never cuts the runner's batch (the pool's), whatever the workers
    assert cluster_task_size(40, 1, 4800, 2) == 40
    assert cluster_task_size(MAX_BATCH, 3, 200, 100) == MAX_BATCH


def test_a_size_that_would_cut_a_batch_is_refused():
    sc = SCENARIOS["randomized"]
    with pytest.raises(ValueError, match=f"expected a multiple of {MAX_BATCH} or at least 300"):
        orchestrate.make_tasks([sc], 300, {sc.name: 100})
    assert len(orchestrate.make_tasks([sc], 300, {sc.name: 300})) == len(sc.runs)


def test_task_seconds_counts_the_batches_a_task_plays():
    # 2 batches and 44 plants are 3 runner batches: 3 shared costs per step, a cost per plant
    plants = 2 * MAX_BATCH + 44
    expected = 4800 * (3 * orchestrate.STEP_SECONDS + plants * orchestrate.ENV_STEP_SECONDS)
    assert task_seconds(plants, 4800) == pytest.approx(expected, rel=1e-15)


def test_task_sizes_per_scenario_use_its_duration_and_runs():
    sc = dataclasses.replace(SCENARIOS["randomized"], duration=24.0)
    sizes = orchestrate.cluster_task_sizes([sc], 1000, 100)
    assert sizes == {"randomized": cluster_task_size(1000, len(sc.runs), 4800, 100)}
    sizes = {"randomized": 2 * MAX_BATCH}
    n = 6 * MAX_BATCH + 232  # three tasks of two batches and the rest
    tasks = orchestrate.make_tasks([sc], n, sizes)
    # every run's plants exactly once, in order, the first task of each run keeping traces
    for run in sc.runs:
        mine = [t for t in tasks if t.run == run]
        assert [s for t in mine for s in t.seeds] == sc.seeds(n)
        assert [t.first for t in mine] == [True, False, False, False]
        assert [len(t.seeds) for t in mine] == [2 * MAX_BATCH] * 3 + [232]


# ------------------------------------------------------------------- same rows on a cluster


@pytest.fixture(scope="module")
def client() -> Iterator:
    from phantom_mmac.cluster import open_client

    with open_client("local", n_workers=2) as c:
        yield c


def test_two_batches_per_task_on_a_cluster_equal_the_pool_bit_for_bit(client):
    sc = dataclasses.replace(SCENARIOS["randomized"], duration=0.05, keep_traces=2)
    sc = sc.with_runs(tuple(r for r in sc.runs if r.policy in ("pd", "cac", "mm_instant")))
    assert len(sc.runs) >= 3
    n = MAX_BATCH + 3
    local = orchestrate.run_all([sc], n, 1, True)  # 2 tasks per run: MAX_BATCH and 3 plants
    # one task per run (its two batches in one worker), results merged from other processes
    remote = orchestrate.run_all([sc], n, 2, True, client, {sc.name: 2 * MAX_BATCH})
    assert [(r.scenario, r.label, r.seeds) for r in remote] == [
        (r.scenario, r.label, r.seeds) for r in local
    ]
    assert len(local) == len(sc.runs)
    for a, b in zip(local, remote, strict=True):
        assert a.termination_reasons == b.termination_reasons
        assert a.metrics.keys() == b.metrics.keys()
        for k in a.metrics:
            np.testing.assert_array_equal(a.metrics[k], b.metrics[k], strict=True)
        assert a.traces.keys() == b.traces.keys() and a.traces
        for k in a.traces:
            np.testing.assert_array_equal(a.traces[k], b.traces[k], strict=True)


def test_evaluate_on_a_local_cluster_writes_the_rows_of_a_local_run(tmp_path):
    argv = ["--scenario", "randomized", "--policy", "pd", "--policy", "cac", "--policy",
            "mm_instant", "--seeds", "4", "--duration", "0.5", "--quiet"]  # fmt: skip
    assert top_cli.main(["evaluate", *argv, "--workers", "1", "--out", str(tmp_path / "pool")]) == 0
    on_dask = ["--workers", "2", "--scheduler", "local", "--out", str(tmp_path / "dask")]
    assert top_cli.main(["evaluate", *argv, *on_dask]) == 0
    pool, dask = _folder(tmp_path / "pool"), _folder(tmp_path / "dask")
    rows = (pool / "summary.csv").read_bytes()
    n_runs = len(json.loads((pool / "summary.json").read_text())["scenarios"]["randomized"]["runs"])
    assert n_runs >= 3 and rows.count(b"\n") == 1 + n_runs * 4  # header + a row per episode
    assert (dask / "summary.csv").read_bytes() == rows
    config = json.loads((dask / "summary.json").read_text())["config"]
    assert config["complete"] is True and config["scheduler"] == "local" and config["workers"] == 2
    assert "scheduler" not in json.loads((pool / "summary.json").read_text())["config"]


# ------------------------------------------------------------------- faults


def test_an_unreachable_scheduler_is_exit_2_in_one_line_before_anything(tmp_path):
    address = f"tcp://127.0.0.1:{free_port()}"
    start = time.monotonic()
    proc = subprocess.run(
        [str(COMMAND), "evaluate", *THREE_RUNS, "--scheduler", address, "--out",
         str(tmp_path / "o")],
        capture_output=True, text=True, env=ENV, timeout=TIMEOUT, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert (
        proc.stderr
        == f"{EVALUATE}error: --scheduler {address}: cannot connect (Connection refused)\n"
    )
    assert not (tmp_path / "o").exists()  # no run folder, no episode
    assert time.monotonic() - start < 60  # the command's imports, not a 30 s timeout


@contextlib.contextmanager
def dask_cluster(
    n_workers: int, nanny: bool = True
) -> Iterator[tuple[str, subprocess.Popen, list]]:
    """A ``dask scheduler`` on 127.0.0.1 and ``n_workers`` one-thread ``dask worker``
    processes (without a nanny: the process killed is the worker itself); ended afterwards."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": ENV}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", str(port), "--no-dashboard"], **quiet,
    )  # fmt: skip
    workers = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                address,
                "--nthreads",
                "1",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
                *([] if nanny else ["--no-nanny"]),
            ],
            **quiet,
        )  # fmt: skip
        for _ in range(n_workers)
    ]
    try:
        with distributed.Client(address, timeout=60) as c:
            c.wait_for_workers(n_workers, timeout=120)
        yield address, scheduler, workers
    finally:
        for p in [*workers, scheduler]:
            p.kill()
            p.wait()


def _evaluate_until(
    address: str, out: Path, done: bytes, *extra: str, **popen: object
) -> tuple[subprocess.Popen, bytes]:
    """evaluate on ``address`` in the background, returned once its progress bar shows
    ``done``, with the stderr seen so far."""
    argv = [str(COMMAND), "evaluate", *THREE_RUNS, "--scheduler", address, *extra]
    argv += ["--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV, **popen)
    seen = b""
    deadline = time.monotonic() + TIMEOUT
    while done not in seen:
        chunk = os.read(proc.stderr.fileno(), 4096)
        assert chunk and time.monotonic() < deadline, seen.decode(errors="replace")
        seen += chunk
    return proc, seen


def _kept_runs(folder: Path) -> set[str]:
    """The runs in the summary of an incomplete run folder (its csv holds the same)."""
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["config"]["complete"] is False
    runs = set(summary["scenarios"]["paper_state_feedback"]["runs"])
    csv_rows = (folder / "summary.csv").read_text().splitlines()[1:]
    assert sorted(r.split(",")[1] for r in csv_rows) == sorted(runs)
    # one worker plays the runs in order: at 1/3 the second has just started
    assert "pd" in runs and "cac" not in runs and runs <= {"pd", "computed_torque"}
    return runs


def test_ctrl_c_on_a_local_cluster_keeps_the_finished_runs_in_one_line(tmp_path):
    # Ctrl-C reaches the whole process group: the command and the cluster's worker processes
    proc, seen = _evaluate_until("local", tmp_path, b"1/3", "--workers", "1",
                                 start_new_session=True)  # fmt: skip
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 130
    stderr = (seen + stderr).decode()
    assert "Traceback" not in stderr and "WARNING" not in stderr, stderr
    folder = _folder(tmp_path)
    runs = _kept_runs(folder)
    assert stderr.splitlines()[-1] == (
        f"{EVALUATE}interrupted by SIGINT; wrote the {len(runs)} finished of 3 runs to {folder} "
        "(summary marked incomplete)"
    )
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["config"]["interrupted_by"] == "SIGINT"


def test_a_lost_scheduler_keeps_the_finished_runs_and_exits_1_naming_it(tmp_path):
    with dask_cluster(1) as (address, scheduler, _):
        proc, seen = _evaluate_until(address, tmp_path, b"1/3")
        scheduler.kill()
        killed = time.monotonic()
        _, stderr = proc.communicate(timeout=TIMEOUT)
        took = time.monotonic() - killed
    assert proc.returncode == 1
    assert took < LOST_WITHIN
    stderr = (seen + stderr).decode()
    assert "Traceback" not in stderr, stderr
    folder = _folder(tmp_path)
    runs = _kept_runs(folder)
    assert stderr.splitlines()[-1] == (
        f"{EVALUATE}--scheduler {address}: lost the scheduler; wrote the {len(runs)} finished "
        f"of 3 runs to {folder} (summary marked incomplete)"
    )
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["config"]["interrupted_by"] == f"lost scheduler {address}"
    assert summary["config"]["scheduler"] == address and summary["config"]["workers"] == 1
    assert "**Incomplete**: --scheduler" in (folder / "report.md").read_text()
    # no claim is judged on the unfinished scenario
    assert {c["verdict"] for c in summary["claims"]} == {"not evaluated"}


def test_a_dying_worker_is_replaced_and_the_rows_stay_the_same(tmp_path):
    with dask_cluster(2, nanny=False) as (address, _, workers):
        # at 1/3 both workers hold a task (the second and the third run): one of them dies
        proc, _ = _evaluate_until(address, tmp_path / "dask", b"1/3")
        workers[0].send_signal(signal.SIGKILL)
        proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0
    local = tmp_path / "local"
    assert top_cli.main(
        ["evaluate", *THREE_RUNS, "--workers", "1", "--quiet", "--out", str(local)]
    ) == 0
    dask = _folder(tmp_path / "dask")
    assert (dask / "summary.csv").read_bytes() == (_folder(local) / "summary.csv").read_bytes()
    assert json.loads((dask / "summary.json").read_text())["config"]["complete"] is True


def _threads_after_a_task(task) -> int:
    import numba

    orchestrate.run_task_on_one_thread(task)
    return numba.get_num_threads()


def test_a_workers_task_runs_its_kernels_on_one_thread(client):
    """A cluster's (and the pool's) worker plays a task on one numba thread: the workers share
    the cores, and a batch of 256 envs or more takes the parallel kernels."""
    import numba

    sc = dataclasses.replace(SCENARIOS["randomized"], duration=0.05)
    sc = sc.with_runs(tuple(r for r in sc.runs if r.policy == "pd"))
    (task,) = orchestrate.make_tasks([sc], 2, {sc.name: 2})
    if numba.config.NUMBA_DEFAULT_NUM_THREADS < 2:
        pytest.skip("one core: a worker's kernels run on one thread anyway")
    # the workers start with numba's default, a thread per core; nothing else sets it
    assert client.submit(_threads_after_a_task, task, pure=False).result() == 1
