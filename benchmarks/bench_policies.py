"""Per-step cost of every fixed policy, single env and batched, in one process.

Observation sequences are recorded once from ``PhantomTracking-v1``'s vector env (nominal plant,
a little initial-state noise so the envs differ) under CAC. Each policy is then replayed on
them: a warm-up part (long enough for Alg. 2's excitation gate to open, so its search runs in
the timed part) and a timed part, replayed ``--repeats`` times from a copy of the warmed-up
policy; the table shows medians. The mm_instant / cac ratio (the controllers issue's target:
at most 2× on the paper's 11⁸ grid) and the mm_robust / cac ratio (target: at most 2.5×) are
medians over pairs of timings taken back to back, which the load of other processes disturbs
least. Printed, never asserted.

    python benchmarks/bench_policies.py            # n = 1 and n = 1024
    python benchmarks/bench_policies.py --quick    # n = 1 and n = 256, shorter timed part

Writes a record to benchmarks/results/ (records.py).
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
from records import write_record

from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.envs.vector import PhantomTrackingVectorEnv
from phantom_mmac.policies import POLICY_NAMES, make_policy, presets
from phantom_mmac.policies.candidates import CandidateList

WARMUP_STEPS = 1000  # 5 s: the gate of mm_instant opens at ≈ 4.3 s on the nominal plant
RATIO_TARGETS = {"mm_instant": 2.0, "mm_robust": 2.5}  # cost per step / cac's, at most


def record(n: int, steps: int, seed: int = 0) -> np.ndarray:
    """Observations ``(steps, n, 12)`` of n envs under CAC."""
    env = PhantomTrackingVectorEnv(n, duration=steps * 0.005 + 1.0, initial_state_noise=0.01)
    obs, _ = env.reset(seed=seed)
    policy = make_policy("cac")
    out = np.empty((steps, n, obs.shape[1]))
    for k in range(steps):
        out[k] = obs
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    env.close()
    return out


def build(name: str):
    overrides = {"theta": NOMINAL_THETA} if name == "computed_torque" else {}
    return make_policy(name, **overrides)


def warm_up(policy, obs: np.ndarray):
    for k in range(WARMUP_STEPS):
        policy.predict(obs[k])
    return policy


def time_steps(warm, obs: np.ndarray, steps: int, repeats: int) -> float:
    """Median over repeats of the mean cost [µs] of one predict on ``obs[WARMUP:WARMUP+steps]``."""
    samples = []
    for _ in range(repeats):
        policy = copy.deepcopy(warm)
        start = time.perf_counter()
        for k in range(WARMUP_STEPS, WARMUP_STEPS + steps):
            policy.predict(obs[k])
        samples.append((time.perf_counter() - start) / steps * 1e6)
    return float(np.median(samples))


def paired_ratios(warm_a, warm_b, obs: np.ndarray, steps: int, pairs: int) -> list[float]:
    """Cost ratios a / b, each from one timing of a right after one of b (same obs): on a
    shared machine the load changes between measurements far more than within a pair."""
    ratios = []
    for _ in range(pairs):
        b = time_steps(warm_b, obs, steps, 1)
        a = time_steps(warm_a, obs, steps, 1)
        ratios.append(a / b)
    return ratios


def brute_force_list() -> CandidateList:
    """All 5⁸ = 390 625 points of the paper's grid with 5 values per parameter, as a list."""
    grid = presets.paper_grid(5)
    return CandidateList(grid.theta_of(np.arange(grid.n_candidates)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="n = 1 and 256, short timed part")
    parser.add_argument("--batch", type=int, default=None, help="batched n (default 1024)")
    parser.add_argument("--repeats", type=int, default=None)
    args = parser.parse_args()
    batch = args.batch or (256 if args.quick else 1024)
    steps = 50 if args.quick else 200
    repeats = args.repeats or (3 if args.quick else 5)

    start = time.perf_counter()
    obs_batch = record(batch, WARMUP_STEPS + steps)
    sizes = {1: obs_batch[:, :1], batch: obs_batch}
    elapsed = time.perf_counter() - start
    print(f"recorded {WARMUP_STEPS + steps} steps × {batch} envs in {elapsed:.1f} s")
    print(f"warm-up {WARMUP_STEPS} steps, timed {steps} steps, median of {repeats} repeats\n")

    cost: dict[tuple[str, int], float] = {}
    warm_mm: dict[tuple[str, int], object] = {}
    head = f"{'policy':18s}"
    head += "".join(f"{f'n={n} µs/step':>16s}{'µs/env-step':>13s}" for n in sizes)
    print(head)
    print("-" * len(head))
    for name in POLICY_NAMES:
        row = f"{name:18s}"
        for n, obs in sizes.items():
            warm = warm_up(build(name), obs)
            if name in RATIO_TARGETS:
                warm_mm[name, n] = warm
            cost[name, n] = time_steps(warm, obs, steps, repeats)
            row += f"{cost[name, n]:16.1f}{cost[name, n] / n:13.3f}"
        print(row, flush=True)
    figures: dict[str, object] = {
        f"{name}, n = {n}": {"us_per_step": us, "us_per_env_step": us / n}
        for (name, n), us in cost.items()
    }

    print()
    warm_cac = {n: warm_up(build("cac"), obs) for n, obs in sizes.items()}
    for (name, n), warm in warm_mm.items():
        gate = np.isfinite(warm.diagnostics()["theta_ls"][:, 0]).mean()
        ratios = paired_ratios(warm, warm_cac[n], sizes[n], steps, max(repeats, 5))
        print(
            f"n={n}: {name} / cac on the 11⁸ grid = {np.median(ratios):.2f}× "
            f"(target ≤ {RATIO_TARGETS[name]:g}×; median of {len(ratios)} interleaved pairs, "
            f"range {min(ratios):.2f}–{max(ratios):.2f}); "
            f"θ_LS available in {100 * gate:.0f} % of the envs after the warm-up"
        )
        figures[f"{name} / cac, n = {n}"] = {"ratio": float(np.median(ratios)),
                                             "target_ratio": RATIO_TARGETS[name]}  # fmt: skip

    # Same regression state, only the search differs: a brute-force scan of a 5⁸ list.
    candidates = brute_force_list()
    bf_steps = {1: 20, batch: 2}
    for n, obs in sizes.items():
        if args.quick and n != 1:
            continue
        policy = copy.deepcopy(warm_mm["mm_instant", n])
        policy.supervisor.candidates = candidates
        us = time_steps(policy, obs, bf_steps[n], 1 if n != 1 else min(repeats, 3))
        print(
            f"n={n}: mm_instant with a brute-force 5⁸ list ({candidates.n_candidates} points): "
            f"{us:.0f} µs/step = {us / cost['cac', n]:.0f}× cac"
        )
    print(f"record: {write_record('policies', figures)}")


if __name__ == "__main__":
    main()
