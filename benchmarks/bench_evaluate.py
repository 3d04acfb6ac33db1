"""Wall time of the evaluate command's work, against its targets and a reference run.

Targets: the default evaluate without ``randomized`` in under 60 s, ``randomized`` with 1,000
plants per policy in under 5 minutes, on this 2-core machine; and the Monte-Carlo throughput
(closed-loop env-steps/s of ``randomized``, all its policies) at least 60× the steps/s of one
MuJoCo ``Reacher-v5`` under random actions, measured in the same process before and after the
evaluation (the median of both, so that a change of the machine's load shows as their spread).
The reference run, in the same process, steps the same number of env-steps with zero torque
through the same vector env, so the printed overhead ratio says how much the controllers,
recording and metrics cost on top of the plant.

    python benchmarks/bench_evaluate.py [--quick] [--workers K]

Writes a record to benchmarks/results/ (records.py).
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from records import write_record

import phantom_mmac  # noqa: F401
from phantom_mmac.evaluate.orchestrate import run_all
from phantom_mmac.evaluate.scenarios import DEFAULT_SCENARIOS, SCENARIOS


def env_only_seconds(n_envs: int, n_steps: int, repeats: int) -> float:
    """Seconds to step ``repeats`` batches of ``n_envs`` plants for ``n_steps`` with τ = 0."""
    env = gym.make_vec(
        "PhantomTracking-v1",
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        duration=None,
    )
    zeros = np.zeros((n_envs, 3))
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(repeats):
        env.reset(seed=0)
        for _ in range(n_steps):
            env.step(zeros)
    return time.perf_counter() - start


MC_TARGET = 60.0  # randomized closed-loop env-steps/s / Reacher-v5's single-env steps/s


def reacher_rates(repeats: int, steps: int = 5000) -> list[float]:
    """Steps/s of one ``Reacher-v5`` (MuJoCo) under random actions, resetting ended episodes;
    empty if MuJoCo is not installed."""
    try:
        env = gym.make("Reacher-v5")
    except (gym.error.Error, ImportError):
        return []
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=(steps, 2)).astype(np.float32)
    env.reset(seed=0)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100 randomized plants, not 1000")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    randomized = SCENARIOS["randomized"]

    # what `phantom-mmac evaluate` runs by default (the opt-in conditions map is not in it)
    default = [SCENARIOS[name] for name in DEFAULT_SCENARIOS if name != "randomized"]
    start = time.perf_counter()
    results = run_all(default, None, args.workers, quiet=True)
    t_default = time.perf_counter() - start
    steps_default = sum(len(r.seeds) * 4800 for r in results)

    n_plants = 100 if args.quick else 1000
    reacher = reacher_rates(3)
    start = time.perf_counter()
    mc = run_all([randomized], n_plants, args.workers, quiet=True)
    t_random = time.perf_counter() - start
    reacher += reacher_rates(3)
    steps_random = sum(len(r.seeds) * 4800 for r in mc)
    target_random = 300.0 * n_plants / 1000

    ref = env_only_seconds(1, 4800, 3) / 3 * len(results)
    print(
        f"default evaluate (no randomized): {t_default:7.1f} s for {len(results)} runs, "
        f"{steps_default:,} env-steps; target 60 s -> ratio {t_default / 60:.2f}"
    )
    print(
        f"  reference: the same runs' env stepping alone (1 env, tau = 0): {ref:.1f} s "
        f"-> evaluate/env-only = {t_default / ref:.1f} (with {args.workers} workers)"
    )
    print(
        f"randomized, {n_plants} plants x {len(mc)} policies: "
        f"{t_random:7.1f} s, {steps_random:,} env-steps; target {target_random:.0f} s -> ratio "
        f"{t_random / target_random:.2f}"
    )
    figures: dict[str, object] = {
        "default evaluate without randomized": {
            "wall_s": t_default, "runs": len(results), "env_steps": steps_default,
            "target_s": 60.0, "env_only_reference_s": ref},
        f"randomized, {n_plants} plants": {
            "wall_s": t_random, "policies": len(mc), "env_steps": steps_random,
            "target_s": target_random},
        "workers": args.workers,
    }  # fmt: skip
    if reacher:
        ratio = steps_random / t_random / statistics.median(reacher)
        figures["Monte Carlo"] = {
            "env_steps_per_s": steps_random / t_random,
            "Reacher-v5_steps_per_s": statistics.median(reacher),
            "ratio": ratio, "target_ratio": MC_TARGET}  # fmt: skip
        print(
            f"  {steps_random / t_random:,.0f} closed-loop env-steps/s = {ratio:.1f}× one "
            f"Reacher-v5's {statistics.median(reacher):,.0f} steps/s (range "
            f"{min(reacher):,.0f}–{max(reacher):,.0f}); target >= {MC_TARGET:g}× "
            f"({args.workers} workers)"
        )
    print(f"record: {write_record('evaluate', figures)}")


if __name__ == "__main__":
    main()
