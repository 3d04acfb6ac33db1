"""Same seed, same bits: whatever the batch size, an env's lane in it, the vector env or the
single env, and the CPU the kernels were compiled for.

Why it holds: one RK4 on SIMD lanes serves every batch size (a short block is padded, so every
env runs the same instructions), its functions are plain float64 arithmetic
(:mod:`phantom_mmac.envs.portable_math`), and numba compiles without fast-math, so LLVM neither
reorders nor contracts a multiply and an add into an FMA: packed or scalar, with FMA or without,
each operation is one IEEE-754 rounding.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from numpy._core._multiarray_umath import __cpu_dispatch__  # NumPy's SIMD targets
from plant_states import plant_at
from trajectory_hash import fingerprint

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac._numba import PARALLEL_MIN_BATCH
from phantom_mmac.envs.dynamics import NOMINAL_THETA, min_mass_eigenvalue_bound
from phantom_mmac.envs.lane_block import LANES

TESTS = Path(__file__).parent


def _random_plants(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """n plants: states across the workspace (|q̇| up to a few rad/s), θ within ±50 % of
    nominal with M > 0, friction up to twice the default."""
    rng = np.random.default_rng(seed)
    theta = NOMINAL_THETA * rng.uniform(0.5, 1.5, size=(3 * n, 8))
    theta = theta[min_mass_eigenvalue_bound(theta) > 0][:n]
    assert theta.shape[0] == n
    return (
        rng.uniform(-1.0, 1.0, size=(n, 3)) + np.array([0.0, 0.0, 0.5]),
        rng.normal(size=(n, 3)) * 2.0,
        theta,
        rng.uniform(0.0, 1e-3, size=(n, 3)),
        rng.uniform(0.0, 0.02, size=(n, 3)),
    )


def _run_plants(plants: tuple[np.ndarray, ...], torques: np.ndarray) -> list[np.ndarray]:
    """q, dq, applied torque and code after each period of ``torques (T, n, 3)`` [N·m]."""
    q, dq, theta, visc, coul = plants
    plant = plant_at(q, dq, theta, visc, coul)
    out = []
    for tau in torques:
        applied, _, code = plant.step(tau)
        out.append(np.concatenate([plant.q, plant.dq, applied, code[:, None]], axis=1))
    return out


def test_an_envs_numbers_depend_neither_on_the_batch_size_nor_on_its_lane():
    """4096 plants (the parallel kernel) under saturating torques of ±1 N·m for 20 periods;
    every sub-batch of n = 1, 3, 4, 5, 64 (serial kernel, short blocks padded), and the batch
    rolled by 3 (each env in another lane of its block), gives every env's numbers to the bit."""
    n = 4096
    assert n >= PARALLEL_MIN_BATCH and 3 % LANES != 0
    plants = _random_plants(n, 23200)
    torques = np.random.default_rng(23201).uniform(-1.0, 1.0, size=(20, n, 3))
    full = np.array(_run_plants(plants, torques))
    assert np.any(np.abs(full[:, :, 6:9]) == 0.38)  # saturated
    for m in (1, 3, 4, 5, 64):
        part = np.array(_run_plants(tuple(a[:m] for a in plants), torques[:, :m]))
        np.testing.assert_array_equal(part, full[:, :m])
    rolled = np.array(
        _run_plants(tuple(np.roll(a, 3, axis=0)[:300] for a in plants),
                    np.roll(torques, 3, axis=1)[:, :300])
    )  # fmt: skip
    np.testing.assert_array_equal(rolled[:, 3:], full[:, : 300 - 3])


@pytest.mark.parametrize("n", [1, 3, 4, 5, 64])
def test_every_lane_of_the_vector_env_equals_a_single_env(n):
    """Env i of a vector env of n randomized plants (encoder noise, saturating random torques)
    equals a single env reset with seed s + i: observations, rewards, terminations and the
    privileged state, bit for bit, up to the single env's end of its episode."""
    steps = 40
    actions = np.random.default_rng(23300 + n).uniform(-1.0, 1.0, size=(steps, n, 3))
    kwargs = {"encoder_noise": 1.0}
    vec = gym.make_vec("PhantomTrackingRandomized-v1", num_envs=n,
                       vectorization_mode="vector_entry_point", **kwargs)  # fmt: skip
    obs, _ = vec.reset(seed=23300)
    first, steps_of = obs.copy(), []
    for a in actions:
        obs, reward, terminated, truncated, info = vec.step(a)
        steps_of.append((obs, reward, terminated | truncated, info["q"], info["dq"]))
    for i in sorted({0, n // 2, n - 1}):
        env = gym.make("PhantomTrackingRandomized-v1", **kwargs)
        np.testing.assert_array_equal(env.reset(seed=23300 + i)[0], first[i])
        for a, (obs, reward, ended, q, dq) in zip(actions, steps_of, strict=True):
            obs_i, reward_i, terminated_i, truncated_i, info_i = env.step(a[i])
            assert (reward[i], ended[i]) == (reward_i, terminated_i or truncated_i)
            if ended[i]:  # same_step autoreset: the vector env shows the next episode's start
                break
            np.testing.assert_array_equal(obs[i], obs_i)
            np.testing.assert_array_equal(q[i], info_i["q"])
            np.testing.assert_array_equal(dq[i], info_i["dq"])


def test_a_cpu_without_fma_or_avx_computes_the_same_bits(tmp_path):
    """The fingerprint of tests/trajectory_hash.py (randomized plants under saturating torques,
    and CAC's closed loop) compiled for numba's generic x86-64 CPU — SSE2, no FMA, no AVX —
    in a fresh process with an empty cache, equals this process's, compiled for this CPU. NumPy
    there runs its baseline code too (its AVX2/FMA kernels switched off), as on such a CPU: the
    controllers' NumPy arithmetic (einsum, sums) must not depend on its SIMD dispatch either."""
    if os.uname().machine not in ("x86_64", "AMD64"):
        pytest.skip("the generic CPU named here is x86-64's")
    env = {
        **os.environ,
        "NUMBA_CPU_NAME": "generic",
        "NUMBA_CPU_FEATURES": "-fma,-avx,-avx2,-avx512f",
        "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"),
        "NPY_DISABLE_CPU_FEATURES": " ".join(__cpu_dispatch__),  # every SIMD target it has
        "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
    }
    dispatched = subprocess.run(
        [sys.executable, "-c", "from numpy._core._multiarray_umath import __cpu_features__ as f,"
         " __cpu_dispatch__ as d; print([x for x in d if f[x]])"],
        env=env, capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert dispatched.stdout.strip() == "[]"  # NumPy's SIMD kernels are off there
    result = subprocess.run(
        [sys.executable, str(TESTS / "trajectory_hash.py")], env=env, capture_output=True,
        text=True, timeout=540, check=True,
    )  # fmt: skip
    assert result.stdout.strip() == fingerprint()
