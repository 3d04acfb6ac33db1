"""A fingerprint of the simulation's numbers: randomized plants under saturating torques, and a
closed loop of CAC, hashed to the bit. Run as a script, it prints the fingerprint, so a test can
compare a process compiled for another CPU with its own (tests/test_reproducibility.py)."""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.policies import make_policy

N_ENVS = 5
STEPS = 120


def trajectories() -> list[np.ndarray]:
    """Observations, rewards and true angles of ``N_ENVS`` randomized plants (seeds 23100 …):
    open loop under uniform torques of ±1 N·m (beyond every limit, so saturated), then a closed
    loop of CAC on ``N_ENVS`` nominal plants. Both on the vector env, with encoder noise: a
    single env runs the same code as each of its lanes (tests/test_reproducibility.py), so it
    would add compiling, not numbers."""
    arrays = []
    vec = gym.make_vec("PhantomTrackingRandomized-v1", num_envs=N_ENVS, encoder_noise=0.5,
                       vectorization_mode="vector_entry_point")  # fmt: skip
    obs, _ = vec.reset(seed=23100)
    actions = np.random.default_rng(23101).uniform(-1.0, 1.0, size=(STEPS, N_ENVS, 3))
    arrays.append(obs)
    for action in actions:
        obs, reward, _, _, info = vec.step(action)
        arrays += [obs, reward, info["q"]]
    vec = gym.make_vec("PhantomTracking-v1", num_envs=N_ENVS, encoder_noise=0.5,
                       vectorization_mode="vector_entry_point")  # fmt: skip
    policy = make_policy("cac")
    obs, _ = vec.reset(seed=23102)
    for _ in range(STEPS):
        action, _ = policy.predict(obs)
        obs, reward, _, _, info = vec.step(action)
        arrays += [action, obs, reward, info["q"]]
    return arrays


def fingerprint() -> str:
    """SHA-256 of every array of :func:`trajectories`, byte for byte."""
    digest = hashlib.sha256()
    for array in trajectories():
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return digest.hexdigest()


if __name__ == "__main__":
    print(fingerprint())
