"""PhantomResidual-v1 and the SB3 VecEnv over the batched tasks."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import phantom_mmac  # noqa: F401  (registers the tracking ids)
import phantom_mmac.train  # noqa: F401  (registers PhantomResidual-v1)
from phantom_mmac.policies import make_policy
from phantom_mmac.train.residual import OBS_DIM, ResidualTask

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402
from vec_env_checks import assert_same_step

from phantom_mmac.train.vec_env import residual_vec_env, tracking_vec_env  # noqa: E402

SHORT = 0.1  # s: 20-step episodes, so a few steps cross several resets


def test_registration_imports_no_torch():
    code = (
        "import sys, gymnasium as gym, phantom_mmac.train;"
        "gym.make('PhantomResidual-v1').reset(seed=0);"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_check_env_gymnasium_and_sb3():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("PhantomResidual-v1", duration=SHORT)
    assert env.observation_space.shape == (OBS_DIM,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # both checkers report problems as warnings
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("randomize", [True, False])
def test_zero_residual_is_the_base_controller(randomize):
    """Zero action: the same torques and the same trajectory as the base policy on the
    tracking env itself, over an episode end and the next episode."""
    seed, n_steps = 3, 45
    residual = gym.make("PhantomResidual-v1", duration=SHORT, randomize=randomize)
    tracking = gym.make("PhantomTracking-v1", duration=SHORT, randomize=randomize)
    base = make_policy("mm_instant")
    residual.reset(seed=seed)
    obs, _ = tracking.reset(seed=seed)
    start = True
    for _ in range(n_steps):
        tau, _ = base.predict(obs, episode_start=start)
        obs, r_t, term_t, trunc_t, info_t = tracking.step(tau)
        _, r_r, term_r, trunc_r, info_r = residual.step(np.zeros(3, dtype=np.float32))
        np.testing.assert_array_equal(info_r["tau_base"], tau)
        for key in ("tau", "q", "dq", "tracking_error", "theta"):
            np.testing.assert_array_equal(info_r[key], info_t[key], err_msg=key)
        assert r_r == r_t and info_r["residual_cost"] == 0.0
        assert (term_r, trunc_r) == (term_t, trunc_t)
        start = term_t or trunc_t
        if start:
            obs, _ = tracking.reset()
            residual.reset()


@pytest.mark.parametrize(
    "env_id, factory, kwargs",
    [
        ("PhantomResidual-v1", residual_vec_env, {"duration": SHORT}),
        ("PhantomResidual-v1", residual_vec_env, {"duration": SHORT, "base": "cac_ofb"}),
        ("PhantomTracking-v1", tracking_vec_env, {"duration": SHORT, "randomize": True}),
    ],
)
def test_vec_env_equals_dummy_vec_env(env_id, factory, kwargs):
    n = 3
    ours = factory(n, **kwargs)
    theirs = DummyVecEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])
    ours.seed(11)
    theirs.seed(11)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    low, high = ours.action_space.low, ours.action_space.high
    for k in range(50):
        actions = rng.uniform(low, high, (n, 3)).astype(ours.action_space.dtype)
        assert_same_step(ours.step(actions), theirs.step(actions), k)
        if k == 30:  # an unseeded reset continues every env's seed sequence in both
            np.testing.assert_array_equal(ours.reset(), theirs.reset())


def test_vec_env_has_sb3_conventions():
    venv = residual_vec_env(2, seed=0, duration=SHORT)
    obs = venv.reset()
    assert obs.shape == (2, OBS_DIM) and obs.dtype == np.float32
    for _ in range(20):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert rewards.dtype == np.float32 and dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"].shape == (OBS_DIM,) for info in infos)
    assert venv.get_attr("dt") == [0.005, 0.005]
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]


def test_residual_task_rejects_bad_input():
    with pytest.raises(ValueError, match="residual_bound"):
        ResidualTask(1, residual_bound=-0.1)
    with pytest.raises(ValueError, match="residual_weight"):
        ResidualTask(1, residual_weight="big")
    with pytest.raises(ValueError, match="unknown policy name"):
        ResidualTask(1, base="nope")
    with pytest.raises(ValueError, match="unknown override"):
        ResidualTask(1, base="pd", base_overrides={"gamma": 1.0})
    with pytest.raises(TypeError, match="unexpected keyword argument 'colour'"):
        ResidualTask(1, colour="red")
    task = ResidualTask(2)
    task.seed([0, 1])
    task.reset()
    with pytest.raises(ValueError, match="shape"):
        task.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        task.step(np.full((2, 3), np.nan))


def test_residual_action_is_clipped_and_scaled():
    env = gym.make("PhantomResidual-v1", duration=SHORT, residual_bound=[0.01, 0.02, 0.03])
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -0.5, 0.0], dtype=np.float32))
    np.testing.assert_allclose(info["residual_torque"], [0.01, -0.01, 0.0])
    assert info["residual_cost"] == pytest.approx(0.1 * (1 + 0.25))
