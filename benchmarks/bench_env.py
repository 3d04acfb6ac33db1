"""Throughput of PhantomTracking-v0 against Gymnasium reference envs, in one process.

Measures steps/s of ``gym.make("PhantomTracking-v0")`` with pre-sampled actions, of the native
vector env at N = 1, 64, 1024, 4096 (instance-steps/s), and of ``Reacher-v5`` (MuJoCo) and
``Pendulum-v1`` as references, then prints the ratios. Medians over repeats, since the machines
are noisy: only ratios measured in one run mean anything.

    python benchmarks/bench_env.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import phantom_mmac  # noqa: F401  (registers the ids)


def recorded_pd_torques(steps: int) -> np.ndarray:
    """Torques ``(steps, 3)`` of a PD loop on the nominal plant, to replay open loop.

    Replayed on the same deterministic plant they give the same bounded trajectory, so the
    benchmark measures stepping (random torques would send the arm into its limits and measure
    resets instead)."""
    env = gym.make("PhantomTracking-v0", duration=None)
    kp, kd = np.array([0.75, 1.2, 1.2]), np.array([0.5, 0.8, 0.8])
    obs, _ = env.reset(seed=0)
    q_prev = obs[:3].copy()
    torques = np.empty((steps, 3))
    for k in range(steps):
        q = obs[:3]
        torques[k] = -kp * (q - obs[3:6]) - kd * ((q - q_prev) / env.unwrapped.dt - obs[6:9])
        q_prev = q.copy()
        obs, *_ = env.step(torques[k])
    return torques


def single_env_rate(env_id: str, steps: int, repeats: int, actions: np.ndarray | None) -> float:
    """Median steps/s of one wrapped env (as gym.make returns it) under pre-sampled actions
    (random ones from the action space when ``actions`` is None)."""
    env = gym.make(env_id)
    if actions is None:
        rng = np.random.default_rng(0)
        low, high = env.action_space.low, env.action_space.high
        actions = rng.uniform(low, high, size=(steps,) + env.action_space.shape)
    actions = actions.astype(env.action_space.dtype)
    env.reset(seed=0)
    for a in actions[:200]:  # warm-up: JIT, caches
        env.step(a)
    rates = []
    for _ in range(repeats):
        env.reset(seed=0)
        start = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    env.close()
    return statistics.median(rates)


def vector_env_rate(n: int, steps: int, repeats: int, torques: np.ndarray) -> float:
    """Median instance-steps/s of the native vector env with N plants, replaying ``torques``."""
    env = gym.make_vec("PhantomTracking-v0", num_envs=n, vectorization_mode="vector_entry_point")
    actions = np.ascontiguousarray(np.broadcast_to(torques[:steps, None, :], (steps, n, 3)))
    env.reset(seed=0)
    for k in range(5):
        env.step(actions[k])
    rates = []
    for _ in range(repeats):
        env.reset(seed=0)
        start = time.perf_counter()
        for k in range(steps):
            env.step(actions[k])
        rates.append(n * steps / (time.perf_counter() - start))
    env.close()
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = parser.parse_args()
    steps, repeats = (2000, 3) if args.quick else (10000, 5)

    torques = recorded_pd_torques(steps)
    rows = []
    phantom = single_env_rate("PhantomTracking-v0", steps, repeats, torques)
    rows.append(("PhantomTracking-v0 (gym.make)", phantom, "steps/s"))
    references = {}
    for env_id in ("Reacher-v5", "Pendulum-v1"):
        try:
            references[env_id] = single_env_rate(env_id, steps, repeats, None)
            rows.append((env_id, references[env_id], "steps/s"))
        except (gym.error.Error, ImportError) as exc:
            rows.append((env_id, float("nan"), f"unavailable: {exc}"))
    vector = {}
    for n in (1, 64, 1024, 4096):
        vec_steps = max(20, min(2000, 400_000 // n) // (5 if args.quick else 1))
        vector[n] = vector_env_rate(n, vec_steps, repeats, torques)
        rows.append((f"vector env N={n}", vector[n], "instance-steps/s"))

    print(f"{'benchmark':36s} {'rate':>14s}  unit")
    for name, rate, unit in rows:
        print(f"{name:36s} {rate:14,.0f}  {unit}")
    print()
    for env_id, rate in references.items():
        print(f"ratio PhantomTracking-v0 / {env_id}: {phantom / rate:.2f}")
    print(f"ratio vector N=4096 / single env: {vector[4096] / phantom:.1f}")
    print(f"vector N=4096: {vector[4096] / 1e6:.2f} M instance-steps/s (target >= 1.00)")


if __name__ == "__main__":
    main()
