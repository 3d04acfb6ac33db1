"""Fill numba's on-disk cache with the kernels the suite uses, by tiny real calls.

Run as ``python tests/warm_numba_cache.py GROUP``; tests/conftest.py runs the groups before an
xdist run's workers start, so that each kernel is compiled once instead of once per worker and
per subprocess. Every kernel is compiled from the call that needs it (same argument types, so
the same cache entries the tests then load); a kernel missed here is only compiled later, by
the test that needs it.

- ``env``: the plant and the step, single env and vector env, serial and parallel, the
  evaluate runner's metrics, and the parallel kernel of ``mm_robust``;
- ``policies``: the other kernels of every fixed controller, serial and parallel, on
  observations made without stepping a plant (so the two groups compile disjoint kernels side
  by side), then the RL tasks' envs.
"""

from __future__ import annotations

import dataclasses
import itertools
import sys

import gymnasium as gym
import numpy as np

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac._numba import PARALLEL_MIN_BATCH

SMALL = 3  # envs: the serial kernels
LARGE = PARALLEL_MIN_BATCH  # envs: the parallel ones
STEPS = 5


def _env_steps() -> None:
    rng = np.random.default_rng(0)
    # the step's kernel is compiled per layout: one env or several, with encoder noise or not
    for env_id, noise in itertools.product(
        ("PhantomTracking-v1", "PhantomTrackingRandomized-v1"), (0.0, 1.0)
    ):
        env = gym.make(env_id, encoder_noise=noise)
        env.reset(seed=0)
        for _ in range(STEPS):
            env.step(rng.uniform(-1.0, 1.0, size=3))  # beyond the limits: saturated
        for n in (SMALL, LARGE):
            vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                               encoder_noise=noise)  # fmt: skip
            vec.reset(seed=0)
            for _ in range(STEPS):
                vec.step(rng.uniform(-1.0, 1.0, size=(n, 3)))


def _evaluate_runs() -> None:
    """The evaluate runner's env (another autoreset mode) and the metrics, under PD (which
    compiles nothing of its own)."""
    from phantom_mmac.evaluate import runner
    from phantom_mmac.evaluate.scenarios import SCENARIOS, PolicyRun

    sc = dataclasses.replace(SCENARIOS["randomized"], duration=STEPS * 0.005)
    for n in (SMALL, LARGE):
        runner.run_scenario_run(sc, PolicyRun("pd", "pd"), list(range(n)), keep_traces=0)


def _observations(n: int) -> np.ndarray:
    """``(STEPS, n, 12)`` observations of arms near a reference, made without a plant."""
    t = np.arange(STEPS)[:, None, None] * 0.005 + np.zeros((1, n, 3))
    q_des = 0.1 * np.sin(t + np.arange(3))
    noise = np.random.default_rng(1).normal(scale=1e-3, size=q_des.shape)
    return np.concatenate([q_des + noise, q_des, 0.1 * np.cos(t + np.arange(3)), -q_des], axis=-1)


def _predictions(names: tuple[str, ...], sizes: tuple[int, ...]) -> None:
    from phantom_mmac.envs.dynamics import NOMINAL_THETA
    from phantom_mmac.policies.registry import make_policy

    for name in names:
        given = {"theta": NOMINAL_THETA} if name == "computed_torque" else {}
        for n in sizes:
            policy = make_policy(name, **given)
            for obs in _observations(n):
                policy.predict(obs)


def _rl_envs() -> None:
    """The RL tasks' envs (their controllers' kernels are the policies')."""
    from phantom_mmac.train import ENV_IDS

    for env_id in ENV_IDS:
        env = gym.make(env_id)
        env.reset(seed=0)
        for _ in range(STEPS):
            env.step(env.action_space.sample())


ROBUST = ("mm_robust", "mm_robust_ofb")


def warm_env() -> None:
    _env_steps()
    _evaluate_runs()
    # the largest policy kernel, robust's parallel one, balances the two groups (about 40 s of
    # compiling each on the reference machine); Algorithm 2's parallel kernel, which it calls
    # too, the other group compiles first
    _predictions(ROBUST, (LARGE,))


def warm_policies() -> None:
    from phantom_mmac.policies.registry import POLICY_NAMES

    _predictions(tuple(name for name in POLICY_NAMES if name not in ROBUST), (LARGE,))
    _predictions(POLICY_NAMES, (SMALL,))
    _rl_envs()  # by now the env group has compiled the single env's step


GROUPS = {"env": warm_env, "policies": warm_policies}

if __name__ == "__main__":
    GROUPS[sys.argv[1]]()
