"""Cold start: what numba compiles before the first step or prediction, against the targets.

Each probe runs in a fresh process with an empty ``NUMBA_CACHE_DIR`` (cold), then again in a
fresh process with the cache the first left (warm, the reference run); the probe times only
its first call (wall and CPU seconds), so interpreter start and imports are not counted.

- first ``step`` of one ``PhantomTracking-v1`` env (target ≤ 5 s);
- first ``step`` of the native vector env, n = 64 (target ≤ 20 s);
- first ``predict`` of ``mm_instant`` and of ``mm_robust`` (target ≤ 10 s each);
- with ``--evaluate``: the CPU seconds the default ``evaluate`` spends compiling — the CPU of a
  cold run minus that of a warm run of the same command (target ≤ 60 s CPU).

    python benchmarks/bench_cold_start.py [--evaluate]

Writes a record to benchmarks/results/ (records.py).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from records import write_record

_PROBE = """
import json, time, numpy as np, gymnasium as gym
import phantom_mmac
from phantom_mmac.policies import make_policy
what = {what!r}
if what == "vector":
    env = gym.make_vec("PhantomTracking-v1", num_envs=64, vectorization_mode="vector_entry_point")
else:
    env = gym.make("PhantomTracking-v1")
obs, _ = env.reset(seed=0)
wall, cpu = time.perf_counter(), time.process_time()
if what in ("single", "vector"):
    env.step(np.zeros(env.action_space.shape))
else:
    make_policy(what).predict(obs)
print(json.dumps({{"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu}}))
"""
PROBES = {  # name → (probe, target [s])
    "first step, one env": ("single", 5.0),
    "first step, vector env n = 64": ("vector", 20.0),
    "first predict, mm_instant": ("mm_instant", 10.0),
    "first predict, mm_robust": ("mm_robust", 10.0),
}
EVALUATE_TARGET = 60.0  # CPU seconds of compiling in the default evaluate


def _probe(what: str, cache: Path) -> dict[str, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE.format(what=what)], env=env, capture_output=True,
        text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def _evaluate_cpu(cache: Path, out: Path) -> float:
    """CPU seconds (this child and its workers) of the default evaluate with ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(
        [sys.executable, "-m", "phantom_mmac.evaluate", "--quiet", "--out", str(out)],
        env=env, check=True, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluate", action="store_true",
                        help="also the default evaluate, cold and warm (minutes)")  # fmt: skip
    args = parser.parse_args()
    figures: dict[str, object] = {}
    print(f"{'probe':34s} {'cold wall':>10s} {'cold CPU':>9s} {'warm wall':>10s} "
          f"{'cold/warm':>10s}  target")  # fmt: skip
    for name, (what, target) in PROBES.items():
        with tempfile.TemporaryDirectory() as cache:
            cold = _probe(what, Path(cache))
            warm = _probe(what, Path(cache))
        ratio = cold["wall"] / warm["wall"]
        verdict = "met" if cold["wall"] <= target else "missed"
        print(f"{name:34s} {cold['wall']:9.2f}s {cold['cpu']:8.2f}s {warm['wall']:9.4f}s "
              f"{ratio:9.0f}×  <= {target:.0f} s: {verdict}")  # fmt: skip
        figures[name] = {"cold_wall_s": cold["wall"], "cold_cpu_s": cold["cpu"],
                         "warm_wall_s": warm["wall"], "target_s": target}  # fmt: skip
    if args.evaluate:
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            cold = _evaluate_cpu(Path(cache), Path(out))
            cold_wall = time.perf_counter() - start
            start = time.perf_counter()
            warm = _evaluate_cpu(Path(cache), Path(out))
            warm_wall = time.perf_counter() - start
        compiling = cold - warm
        verdict = "met" if compiling <= EVALUATE_TARGET else "missed"
        print(f"default evaluate: cold {cold_wall:.0f} s wall / {cold:.0f} s CPU, warm "
              f"{warm_wall:.0f} s wall / {warm:.0f} s CPU -> compiling {compiling:.0f} s CPU "
              f"(target <= {EVALUATE_TARGET:.0f} s: {verdict})")  # fmt: skip
        figures["default evaluate"] = {
            "cold_wall_s": cold_wall, "cold_cpu_s": cold, "warm_wall_s": warm_wall,
            "warm_cpu_s": warm, "compiling_cpu_s": compiling, "target_cpu_s": EVALUATE_TARGET,
        }  # fmt: skip
    print(f"record: {write_record('cold_start', figures)}")


if __name__ == "__main__":
    main()
