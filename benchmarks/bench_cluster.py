"""evaluate on a Dask cluster: scaling, Dask against the process pool, and the numbers the task
size rule and the projection to 100 workers are made of.

Targets (issue "Past one machine"): the ``randomized`` Monte Carlo on a LocalCluster with 2
workers at least 0.85 as efficient as with 1 (``T1 / (2 T2)``), and no more than 1.15x the wall
time of the process pool with 2 workers. Each repeat times, interleaved in this process: the
pool (2 processes, as ``evaluate --workers 2``), a LocalCluster of 2 and of 1 worker (from
starting the cluster to the last result, as ``evaluate --scheduler local``); medians over
repeats. Also measured, for ``phantom_mmac/evaluate/orchestrate.py`` and
docs/architecture.md: the cost model of a task (core seconds per control step, shared by a
batch and per plant) and Dask's overhead per task (no-op tasks through a LocalCluster).

    python benchmarks/bench_cluster.py [--plants N | --full] [--repeats R]

``--full`` plays the 1000 plants of the issue. Time: 3 repeats of pool + 2 LocalClusters, ≈ 5
minutes for the default 200 plants on 2 free cores (≈ 25 with ``--full``); 35 minutes for the
default at a load average of 8.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from phantom_mmac.cluster import open_client  # noqa: E402
from phantom_mmac.evaluate import orchestrate  # noqa: E402
from phantom_mmac.evaluate.runner import MAX_BATCH, run_scenario_run  # noqa: E402
from phantom_mmac.evaluate.scenarios import SCENARIOS, default_run  # noqa: E402

EFFICIENCY_TARGET = 0.85
DASK_OVER_POOL_TARGET = 1.15
PROJECTED = {"plants": 100_000, "policies": 8, "workers": 100}


def cost_model(repeats: int) -> tuple[float, float]:
    """(STEP_SECONDS, ENV_STEP_SECONDS): medians of pd tasks of 1 and MAX_BATCH plants of 2 s
    episodes, ``t(b) = steps (a + b c)`` solved for a and c."""
    sc = dataclasses.replace(SCENARIOS["randomized"], duration=2.0)
    run, steps = default_run("pd"), 400
    run_scenario_run(sc, run, [0])  # compiled kernels loaded
    times = {1: [], MAX_BATCH: []}
    for _ in range(repeats):
        for b in times:
            start = time.perf_counter()
            run_scenario_run(sc, run, list(range(b)), keep_traces=0)
            times[b].append(time.perf_counter() - start)
    t1, tb = (statistics.median(times[b]) / steps for b in (1, MAX_BATCH))
    c = (tb - t1) / (MAX_BATCH - 1)
    return t1 - c, c


def _noop(i: int) -> int:
    return i


def task_overhead(n_tasks: int = 2000) -> float:
    """Seconds of Dask's own work per task: no-op tasks streamed through a LocalCluster of 2
    workers, as evaluate streams its tasks (client.map, as_completed)."""
    from distributed import as_completed

    with open_client("local", n_workers=2) as client:
        client.map(_noop, range(100), pure=False)  # connections made
        start = time.perf_counter()
        for f in as_completed(client.map(_noop, range(n_tasks), pure=False)):
            f.result()
        return (time.perf_counter() - start) / n_tasks


def on_cluster(scenarios: list, plants: int, workers: int) -> tuple[float, float, list]:
    """(wall seconds from starting the cluster to the last result, of which startup, results)."""
    start = time.perf_counter()
    with open_client("local", n_workers=workers) as client:
        up = time.perf_counter() - start
        results = orchestrate.run_all(scenarios, plants, workers, True, client)
        wall = time.perf_counter() - start
    return wall, up, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=200, help="randomized plants per policy")
    parser.add_argument("--full", action="store_true", help="the issue's 1000 plants")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    plants = 1000 if args.full else args.plants
    mc = [SCENARIOS["randomized"]]
    n_runs = len(mc[0].runs)
    steps = round(mc[0].duration / orchestrate.CONTROL_PERIOD)

    a, c = cost_model(5)
    print(
        f"task cost model (pd, medians of 5): {a * 1e6:.1f} us per control step of a batch + "
        f"{c * 1e6:.2f} us per plant; a task of {MAX_BATCH} plants x {steps} steps: "
        f"{steps * (a + MAX_BATCH * c):.2f} s  (orchestrate.py uses "
        f"{orchestrate.STEP_SECONDS * 1e6:g} + {orchestrate.ENV_STEP_SECONDS * 1e6:g} us)"
    )
    overhead = task_overhead()
    print(
        f"Dask overhead per task (2000 no-op tasks, LocalCluster of 2): {overhead * 1e3:.2f} ms "
        f"(orchestrate.py uses {orchestrate.TASK_OVERHEAD * 1e3:g} ms)"
    )

    walls: dict[str, list[float]] = {"pool2": [], "dask2": [], "dask1": []}
    ups: dict[str, list[float]] = {"dask2": [], "dask1": []}
    for _ in range(args.repeats):
        start = time.perf_counter()
        pooled = orchestrate.run_all(mc, plants, 2, True)
        walls["pool2"].append(time.perf_counter() - start)
        for w in (2, 1):
            wall, up, results = on_cluster(mc, plants, w)
            walls[f"dask{w}"].append(wall)
            ups[f"dask{w}"].append(up)
            # the cluster's numbers are the pool's (the test suite checks every byte)
            assert [r.metrics["rms_error"].tolist() for r in results] == [
                r.metrics["rms_error"].tolist() for r in pooled
            ]
        print("  repeat: " + ", ".join(f"{k} {v[-1]:.1f} s" for k, v in walls.items()), flush=True)
    t = {k: statistics.median(v) for k, v in walls.items()}
    up = {k: statistics.median(v) for k, v in ups.items()}
    efficiency = t["dask1"] / (2 * t["dask2"])
    ratio = t["dask2"] / t["pool2"]
    episodes = n_runs * plants
    sizes = orchestrate.cluster_task_sizes(mc, plants, 2)["randomized"]
    print(
        f"randomized, {plants} plants x {n_runs} policies ({episodes} episodes of {steps} steps), "
        f"medians of {args.repeats}: pool 2 workers {t['pool2']:.1f} s; LocalCluster 2 workers "
        f"{t['dask2']:.1f} s (startup {up['dask2']:.1f} s), 1 worker {t['dask1']:.1f} s "
        f"(startup {up['dask1']:.1f} s); {sizes} plants per task"
    )
    print(
        f"  scaling efficiency at 2 workers T1/(2 T2) = {efficiency:.2f} (target >= "
        f"{EFFICIENCY_TARGET}); range {min(walls['dask1']) / (2 * max(walls['dask2'])):.2f}-"
        f"{max(walls['dask1']) / (2 * min(walls['dask2'])):.2f}"
    )
    print(f"  Dask / pool at 2 workers = {ratio:.2f} (target <= {DASK_OVER_POOL_TARGET})")

    # projection: the measured core seconds per episode (1 worker, startup excluded)
    per_episode = (t["dask1"] - up["dask1"]) / episodes
    w, n = PROJECTED["workers"], PROJECTED["plants"] * PROJECTED["policies"]
    size = orchestrate.cluster_task_size(PROJECTED["plants"], PROJECTED["policies"], steps, w)
    n_tasks = PROJECTED["policies"] * -(-PROJECTED["plants"] // size)
    task = per_episode * size
    share = w * overhead / task
    projected = n * per_episode / w / (1 - min(share, 0.5)) + task  # + the last task's tail
    smallest = next(
        b
        for b in range(1, 100_000)
        if w * overhead <= orchestrate.SCHEDULER_SHARE * b * per_episode
    )
    print(
        f"projection, {PROJECTED['plants']:,} plants x {PROJECTED['policies']} policies on {w} "
        f"workers: {per_episode * 1e3:.0f} ms per episode of a core -> {n * per_episode / 3600:.1f}"
        f" core-hours; the rule's {size} plants per task ({n_tasks} tasks of {task:.0f} s, "
        f"scheduler {share:.2%}) -> {projected / 60:.1f} min; the scheduler stays below 1 % from "
        f"{smallest} plants per task ({smallest * per_episode:.1f} s)"
    )


if __name__ == "__main__":
    main()
