"""``phantom-mmac sweep`` in this process against ``--scheduler local`` (a LocalCluster of 2
worker processes, one trial each at a time), on the same tiny trials, in one run.

Each sweep runs ``--trials`` trials of SAC on PhantomResidual-v1 (2 envs, 0.25 s episodes,
``--timesteps`` steps, 2 held-out plants) into a fresh folder. The in-process sweep runs after
a warm-up sweep (torch and SB3 already imported, as in a long sweep); the cluster sweep's wall
time includes starting the cluster and each worker's first import of torch and SB3, which is
what a user waits for. Printed: wall time, seconds per trial, the ratio cluster / in-process
and the target. Target: 2 workers take at most 0.6x the in-process time per trial (2x minus
15 % for overheads) once trials are long enough for the start-up to be amortised; with tiny
trials the start-up dominates and the cluster is slower (reported, not hidden). Only ratios
measured in one run mean anything (the machine is shared).

    python benchmarks/bench_sweep.py [--trials 6] [--timesteps 2000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import yaml

from phantom_mmac.cli import main

SWEEP = {
    "task": "residual",
    "algo": "sac",
    "study_name": "bench",
    "config": {
        "n_envs": 2,
        "env": {"duration": 0.25},
        "eval": {"freq": 0, "n_episodes": 1, "n_envs": 1},
        "final_eval": {"n_episodes": 2},
        "checkpoint": {"freq": 1000000, "keep": 1},
        "algo": {
            "learning_starts": 100,
            "batch_size": 32,
            "train_freq": 4,
            "gradient_steps": 2,
            "buffer_size": 5000,
            "policy_kwargs": {"net_arch": [16]},
        },
    },
    "search": {
        "algo.learning_rate": {"type": "float", "low": 1.0e-4, "high": 1.0e-2, "log": True},
        "algo.gamma": {"type": "float", "low": 0.9, "high": 0.999},
    },
}
TARGET = 0.6


def sweep(folder: Path, trials: int, timesteps: int, *extra: str) -> float:
    """Wall time [s] of one sweep of ``trials`` trials into ``folder``."""
    config = folder / "bench.yaml"
    config.write_text(yaml.safe_dump(SWEEP))
    argv = ["sweep", "--config", str(config), "--trials", str(trials)]
    argv += ["--timesteps", str(timesteps)]
    start = time.perf_counter()
    status = main([*argv, "--out", str(folder / "out"), "--quiet", *extra])
    wall = time.perf_counter() - start
    if status != 0:
        raise SystemExit(f"sweep exited with {status}")
    return wall


def main_bench() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--timesteps", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for name in ("warm-up", "here", "cluster"):
            (root / name).mkdir()
        sweep(root / "warm-up", 1, 200)
        here = sweep(root / "here", args.trials, args.timesteps)
        cluster = sweep(root / "cluster", args.trials, args.timesteps, "--scheduler", "local")
    n = args.trials
    print(f"{n} trials of {args.timesteps} SAC steps each")
    print(f"in this process:         {here:7.1f} s  ({here / n:5.2f} s per trial)")
    print(f"--scheduler local (2 w): {cluster:7.1f} s  ({cluster / n:5.2f} s per trial)")
    ratio = cluster / here
    verdict = "met" if ratio <= TARGET else "not met"
    print(f"ratio cluster / in-process: {ratio:.2f} (target <= {TARGET}: {verdict})")


if __name__ == "__main__":
    main_bench()
