"""The native vector env at N = 4096 with ``plant_math="simd"`` against the default ``"libm"``.

Both replay the same recorded PD torques (a bounded trajectory: stepping, not resetting), timed
back to back in one process (libm, then simd, then libm …); printed: each one's median
instance-steps/s, the median of the per-pair ratios simd/libm, and the target of 2.5 M
instance-steps/s. Also the plant kernel alone (``PlantBatch.step``), to show what bounds the
env step beyond the plant.

    python benchmarks/bench_plant_simd.py [--quick]
    NUMBA_NUM_THREADS=1 python benchmarks/bench_plant_simd.py   # one core
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from bench_env import VECTOR_TARGET, recorded_pd_torques

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.envs.plant import PLANT_MATHS

N = 4096


def vector_env_timer(plant_math: str, steps: int, torques: np.ndarray):
    """A timer: instance-steps/s of the vector env (N plants) over ``steps`` replayed steps."""
    env = gym.make_vec("PhantomTracking-v0", num_envs=N, vectorization_mode="vector_entry_point",
                       plant_math=plant_math)  # fmt: skip
    actions = np.ascontiguousarray(np.broadcast_to(torques[:steps, None, :], (steps, N, 3)))
    env.reset(seed=0)
    for k in range(5):  # compiled and warm
        env.step(actions[k])

    def run() -> float:
        env.reset(seed=0)
        start = time.perf_counter()
        for k in range(steps):
            env.step(actions[k])
        return N * steps / (time.perf_counter() - start)

    return run, env


def plant_timer(env, steps: int, torques: np.ndarray):
    """A timer: instance-steps/s of the env's ``PlantBatch.step`` alone (same torques)."""
    plant = env.unwrapped.core.plant
    actions = np.ascontiguousarray(np.broadcast_to(torques[:steps, None, :], (steps, N, 3)))
    q0, dq0, steps0, t0 = plant.q.copy(), plant.dq.copy(), plant.steps.copy(), plant.t.copy()

    def run() -> float:
        plant.q[:], plant.dq[:], plant.steps[:], plant.t[:] = q0, dq0, steps0, t0
        start = time.perf_counter()
        for k in range(steps):
            plant.step(actions[k])
        return N * steps / (time.perf_counter() - start)

    return run


def interleaved(timers: dict[str, Callable[[], float]], pairs: int) -> dict[str, list[float]]:
    rates: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(pairs):
        for name, timer in timers.items():
            rates[name].append(timer())
    return rates


def report(title: str, rates: dict[str, list[float]], target: float | None) -> None:
    ratios = [s / b for s, b in zip(rates["simd"], rates["libm"], strict=True)]
    print(title)
    for name in PLANT_MATHS:
        print(f"  plant_math={name!r:7s} {statistics.median(rates[name]) / 1e6:6.2f} M "
              "instance-steps/s")  # fmt: skip
    line = f"  simd / libm: {statistics.median(ratios):.2f}× (median of {len(ratios)} pairs)"
    if target is not None:
        line += (f"; simd {statistics.median(rates['simd']) / 1e6:.2f} M vs target >= "
                 f"{target / 1e6:.1f} M")  # fmt: skip
    print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and pairs")
    args = parser.parse_args()
    steps, pairs = (40, 5) if args.quick else (100, 11)
    torques = recorded_pd_torques(steps + 5)
    env_timers, envs = {}, {}
    for name in PLANT_MATHS:
        env_timers[name], envs[name] = vector_env_timer(name, steps, torques)
    report(f"native vector env, N = {N}", interleaved(env_timers, pairs), VECTOR_TARGET)
    plant_timers = {name: plant_timer(envs[name], steps, torques) for name in PLANT_MATHS}
    report(f"PlantBatch.step alone, N = {N}", interleaved(plant_timers, pairs), None)
    for env in envs.values():
        env.close()


if __name__ == "__main__":
    main()
