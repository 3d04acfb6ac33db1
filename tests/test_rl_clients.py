"""The RL ecosystem's own clients on the registered ids: rl-zoo3 with the shipped
hyperparameter files, torchrl's GymEnv, SB3's make_vec_env and both env checkers."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.envs.reference import make_reference

IDS = ("PhantomTracking-v1", "PhantomTrackingRandomized-v1", "PhantomResidual-v1",
       "PhantomSwitching-v1")  # fmt: skip
ZOO = Path(phantom_mmac.__file__).parent / "train" / "zoo"
DT = 0.005
SHORT = 0.1  # s: 20 control steps, 2 decisions of the switching task


def _zoo_train(tmp_path: Path, algo: str, env_id: str, steps: int, *params: str) -> Path:
    """Run ``python -m rl_zoo3.train`` with the shipped file; returns the run's folder."""
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id,
           "--gym-packages", "phantom_mmac", "-conf", str(ZOO / f"{algo}.yml"), "-n", str(steps),
           "--seed", "0", "--eval-freq", "-1", "--log-folder", str(tmp_path),
           "-params", *params]  # fmt: skip
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    (run,) = (tmp_path / algo).iterdir()
    return run


def _saved_hyperparams(run: Path, env_id: str) -> dict:
    """The hyperparameters the zoo recorded for the run (config.yml: a list of pairs)."""
    return dict(yaml.load((run / env_id / "config.yml").read_text(), Loader=yaml.UnsafeLoader))


def test_zoo_files_cover_every_id_where_the_algorithm_applies():
    """PPO takes every id; SAC and TD3 the continuous ones (the switching task is discrete)."""
    keys = {algo: set(yaml.safe_load((ZOO / f"{algo}.yml").read_text())) for algo in
            ("ppo", "sac", "td3")}  # fmt: skip
    assert keys["ppo"] == set(IDS)
    continuous = {i for i in IDS if isinstance(gym.make(i).action_space, gym.spaces.Box)}
    assert continuous == set(IDS) - {"PhantomSwitching-v1"}
    assert keys["sac"] == keys["td3"] == continuous


def test_rl_zoo3_trains_ppo_on_the_tracking_id(tmp_path):
    """2048 steps of PPO on 2 envs with the shipped file: the zoo uses its hyperparameters
    (the command-line -params win), normalises as the file says, and the normaliser has seen
    every observation: one per env and step, plus the first reset's (count starts at 1e-4)."""
    run = _zoo_train(tmp_path, "ppo", "PhantomTracking-v1", 2048,
                     "n_envs:2", "n_steps:512", "batch_size:128")  # fmt: skip
    shipped = yaml.safe_load((ZOO / "ppo.yml").read_text())["PhantomTracking-v1"]
    used = _saved_hyperparams(run, "PhantomTracking-v1")
    for key in ("gamma", "gae_lambda", "learning_rate", "clip_range", "policy_kwargs"):
        assert used[key] == shipped[key], key
    assert (used["n_envs"], used["n_steps"]) == (2, 512)
    with open(run / "PhantomTracking-v1" / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)  # noqa: S301  (written by the zoo run above)
    assert norm.norm_obs and norm.norm_reward
    assert norm.obs_rms.count == pytest.approx(2048 + 2 + 1e-4, abs=1e-6)
    assert norm.obs_rms.mean.shape == (12,)
    # `evaluate --policy zoo:FOLDER` reads this very folder: the model's actions on SB3's own
    # normalisation of observations around the run's statistics (seeds 40000…)
    from stable_baselines3 import PPO

    from phantom_mmac.train.agents import load_learned_policy

    rng = np.random.default_rng(40_002)
    obs = norm.obs_rms.mean + np.sqrt(norm.obs_rms.var) * rng.normal(0.0, 3.0, (6, 12))
    model = PPO.load(run / "PhantomTracking-v1.zip", device="cpu")
    expected, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    action, _ = load_learned_policy("zoo", run).predict(obs)
    np.testing.assert_array_equal(action, expected.astype(np.float64))


def test_rl_zoo3_trains_sac_on_the_residual_id(tmp_path):
    """SAC on the residual task: a saved model whose actions stay in the task's [-1, 1]."""
    from stable_baselines3 import SAC

    run = _zoo_train(tmp_path, "sac", "PhantomResidual-v1", 600,
                     "n_envs:2", "learning_starts:200", "gradient_steps:1")  # fmt: skip
    model = SAC.load(run / "PhantomResidual-v1.zip", device="cpu")
    assert model.num_timesteps >= 600
    obs = np.zeros((5, *model.observation_space.shape), dtype=np.float32)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (5, 3) and np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("env_id", IDS)
def test_torchrl_gym_env_specs_and_rollout(env_id):
    """torchrl's GymEnv wraps every id (it probes optional keywords and needs a TypeError for
    unknown ones), its specs check, and a rollout lasts exactly the episode: 20 control steps
    (the switching task: 2 decisions). On the tracking ids the observed reference equals the
    paper's reference at the control instants, whatever the plant."""
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(env_id, duration=SHORT)
    check_env_specs(env)
    env.set_seed(0)
    td = env.rollout(100)
    expected = round(SHORT / DT) // (10 if env_id == "PhantomSwitching-v1" else 1)
    assert td.batch_size[0] == expected
    assert bool(td["next", "done"][-1]) and not td["next", "done"][:-1].any()
    if env_id.startswith("PhantomTracking"):
        obs = td["observation"].numpy()
        q_des, dq_des, _ = make_reference()(np.arange(expected) * DT)
        np.testing.assert_allclose(obs[:, 3:6], q_des, rtol=0, atol=1e-12)
        np.testing.assert_allclose(obs[:, 6:9], dq_des, rtol=0, atol=1e-12)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_make_vec_env_and_both_env_checkers(env_id):
    """SB3's make_vec_env builds every id (it passes render_mode), and the Gymnasium and SB3
    env checkers pass (their only remarks on the tracking ids are about the unbounded
    observation and the torque units of the action, both by design: docs/training.md)."""
    from gymnasium.utils.env_checker import check_env as gymnasium_check
    from stable_baselines3.common.env_checker import check_env as sb3_check
    from stable_baselines3.common.env_util import make_vec_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        gymnasium_check(gym.make(env_id, duration=SHORT).unwrapped)
        sb3_check(gym.make(env_id, duration=SHORT))
    vec = make_vec_env(env_id, n_envs=2, seed=3, env_kwargs={"duration": SHORT})
    obs = vec.reset()
    single, _ = gym.make(env_id, duration=SHORT).reset(seed=3)
    np.testing.assert_allclose(obs[0], single, rtol=1e-6)  # SB3 seeds env i with seed + i
