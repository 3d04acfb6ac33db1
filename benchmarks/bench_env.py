"""Throughput of PhantomTracking-v1 against Gymnasium reference envs, in one process.

Rows, each printed with its ratio to MuJoCo's ``Reacher-v5`` and its target:

- ``reset()`` of ``gym.make("PhantomTracking-v1")`` [µs] (target: at most 3× Reacher-v5's);
- steps/s under uniformly random torques of ±0.02 N·m, resetting when an episode ends (the arm
  falls within ≈ 56 steps, as under an untrained agent; target ≥ 1.0× Reacher-v5 under its own
  random actions, 50-step episodes);
- steps/s replaying recorded PD torques (a bounded trajectory: stepping only; keep ≥ 1.19×);
- the native vector env at N = 1, 64, 1024, 4096 [instance-steps/s] replaying the recorded PD
  torques (target ≥ 4 M at 4096), and at N = 4096 under zero torques: the arm falls, episodes
  end at the joint limits and autoreset, as under an untrained agent (target ≥ 3 M).

The machines are shared and noisy: every ratio is the median of ratios of timings taken back to
back (A, then B, then A …), never of absolute timings measured apart.

    python benchmarks/bench_env.py [--quick]
    NUMBA_NUM_THREADS=2 python benchmarks/bench_env.py   # the vector env's parallel path

Writes a record to benchmarks/results/ (records.py).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from records import write_record

import phantom_mmac  # noqa: F401  (registers the ids)

REFERENCE = "Reacher-v5"
RESET_TARGET = 3.0  # reset time / Reacher-v5's, at most
RANDOM_TARGET = 1.0  # steps/s under random torques with resets / Reacher-v5's, at least
PD_TARGET = 1.19  # steps/s replaying PD torques / Reacher-v5's, at least (kept from before)
VECTOR_TARGET = 4.0e6  # instance-steps/s at N = 4096 replaying PD torques, at least
FALLING_TARGET = 3.0e6  # instance-steps/s at N = 4096 under zero torques, at least
RANDOM_TORQUE = 0.02  # N·m: uniform random torques of an untrained agent


def recorded_pd_torques(steps: int) -> np.ndarray:
    """Torques ``(steps, 3)`` of a PD loop on the nominal plant, to replay open loop.

    Replayed on the same deterministic plant they give the same bounded trajectory, so the
    benchmark measures stepping (random torques would send the arm into its limits and measure
    resets instead)."""
    env = gym.make("PhantomTracking-v1", duration=None)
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


def stepping(env_id: str, actions: np.ndarray | None, steps: int) -> Callable[[], float]:
    """A timer: steps/s of one wrapped env (as gym.make returns it) under pre-sampled actions
    (random ones from the action space when ``actions`` is None), resetting ended episodes."""
    env = gym.make(env_id)
    if actions is None:
        rng = np.random.default_rng(0)
        low, high = env.action_space.low, env.action_space.high
        actions = rng.uniform(low, high, size=(steps,) + env.action_space.shape)
    actions = actions.astype(env.action_space.dtype)
    env.reset(seed=0)
    for a in actions[:200]:  # warm-up: JIT, caches
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()

    def run() -> float:
        env.reset(seed=0)
        start = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return steps / (time.perf_counter() - start)

    return run


def resetting(env_id: str, resets: int) -> Callable[[], float]:
    """A timer: mean time [µs] of ``env.reset()`` (no seed, no options) of a wrapped env."""
    env = gym.make(env_id)
    env.reset(seed=0)
    for _ in range(20):  # warm-up
        env.reset()

    def run() -> float:
        start = time.perf_counter()
        for _ in range(resets):
            env.reset()
        return (time.perf_counter() - start) / resets * 1e6

    return run


def interleaved(a: Callable[[], float], b: Callable[[], float], pairs: int):
    """Timings of ``a`` and ``b`` taken back to back ``pairs`` times: (median of a, median of
    b, median of the ratios a/b of each pair)."""
    ta, tb, ratios = [], [], []
    for _ in range(pairs):
        x, y = a(), b()
        ta.append(x)
        tb.append(y)
        ratios.append(x / y)
    return statistics.median(ta), statistics.median(tb), statistics.median(ratios)


def vector_env_rate(n: int, steps: int, repeats: int, torques: np.ndarray) -> float:
    """Median instance-steps/s of the native vector env with N plants, replaying ``torques``
    ``(steps, 3)`` in every plant (zeros: the arms fall and autoreset)."""
    env = gym.make_vec("PhantomTracking-v1", num_envs=n, vectorization_mode="vector_entry_point")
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
    pairs = 2 * repeats + 1

    try:
        reacher_steps = stepping(REFERENCE, None, steps)
    except (gym.error.Error, ImportError) as exc:
        print(f"{REFERENCE} unavailable ({exc}): no ratios")
        return
    rng = np.random.default_rng(0)
    random_torques = rng.uniform(-RANDOM_TORQUE, RANDOM_TORQUE, size=(steps, 3))
    torques = recorded_pd_torques(steps)
    rows = [
        ("reset()", resetting("PhantomTracking-v1", 500), resetting(REFERENCE, 500), "µs",
         ("at most", RESET_TARGET)),
        (f"random ±{RANDOM_TORQUE} N·m, with resets",
         stepping("PhantomTracking-v1", random_torques, steps), reacher_steps, "steps/s",
         ("at least", RANDOM_TARGET)),
        ("recorded PD torques", stepping("PhantomTracking-v1", torques, steps), reacher_steps,
         "steps/s", ("at least", PD_TARGET)),
    ]  # fmt: skip
    print(f"{'PhantomTracking-v1 (gym.make)':34s} {'phantom':>11s} {REFERENCE:>11s}  unit"
          f"      ratio  target")  # fmt: skip
    figures: dict[str, object] = {}
    reacher_rate = None
    for name, phantom, reference, unit, target in rows:
        p, r, ratio = interleaved(phantom, reference, pairs)
        kind, bound = target
        print(f"{name:34s} {p:11,.1f} {r:11,.1f}  {unit:8s} {ratio:6.2f}×  {kind} {bound:g}",
              flush=True)  # fmt: skip
        figures[name] = {"phantom": p, REFERENCE: r, "unit": unit, "ratio": ratio,
                         "target_ratio": bound, "target_kind": kind}  # fmt: skip
        reacher_rate = r if unit == "steps/s" else reacher_rate
    print(f"(medians of {pairs} interleaved pairs)\n")

    runs = [(n, "PD", torques) for n in (1, 64, 1024, 4096)]
    for n, what, these in [*runs, (4096, "zero", np.zeros_like(torques))]:
        vec_steps = max(20, min(2000, 400_000 // n) // (5 if args.quick else 1))
        rate = vector_env_rate(n, vec_steps, repeats, these)
        reacher_rate = reacher_steps()
        target = {("PD", 4096): VECTOR_TARGET, ("zero", 4096): FALLING_TARGET}.get((what, n))
        verdict = "" if target is None else (
            f"  target >= {target / 1e6:.0f} M: {'met' if rate >= target else 'missed'}")
        print(f"vector env N={n:<5d} {what:4s} torques {rate:14,.0f} instance-steps/s "
              f"= {rate / reacher_rate:6.1f}× {REFERENCE}'s steps/s{verdict}", flush=True)
        figures[f"vector env N={n}, {what} torques"] = {
            "instance_steps_per_s": rate, f"{REFERENCE}_steps_per_s": reacher_rate,
            "target_instance_steps_per_s": target}  # fmt: skip
    print(f"record: {write_record('env', figures)}")


if __name__ == "__main__":
    main()
