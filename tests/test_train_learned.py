"""A saved residual agent as a Policy: same torques as in its env, refusal of foreign models."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from phantom_mmac.train.agent_files import agent_metadata, save_agent  # noqa: E402
from phantom_mmac.train.agents import LearnedResidualPolicy, load_learned_policy  # noqa: E402
from phantom_mmac.train.metadata import metadata_path  # noqa: E402
from phantom_mmac.train.task import TrackingTask  # noqa: E402
from phantom_mmac.train.tasks import RESIDUAL_TASK  # noqa: E402
from phantom_mmac.train.vec_env import residual_vec_env  # noqa: E402

ENV = {"duration": 0.1, "base": "cac", "residual_bound": 0.1}


@pytest.fixture(scope="module")
def saved_agent(tmp_path_factory):
    """An untrained PPO agent (random weights: a non-zero residual) saved like a run saves."""
    torch.set_num_threads(1)
    venv = residual_vec_env(2, **ENV)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    path = tmp_path_factory.mktemp("agent") / "model.zip"
    save_agent(path, model, agent_metadata(RESIDUAL_TASK, "ppo", model, ENV))
    return path, model


def test_learned_policy_acts_as_in_its_env(saved_agent):
    """On the tracking env, the loaded policy applies the torques the agent applies in
    PhantomResidual-v1 (bit for bit, across an episode end)."""
    path, model = saved_agent
    policy = load_learned_policy("residual", path)
    assert isinstance(policy, LearnedResidualPolicy)
    n, seed = 2, 7
    venv = residual_vec_env(n, **ENV)
    venv.seed(seed)
    obs = venv.reset()
    tracking = TrackingTask(n, randomize=True, duration=ENV["duration"])
    tracking.seed([seed + i for i in range(n)])
    track_obs, _ = tracking.reset()
    starts = np.ones(n, dtype=bool)
    for _ in range(30):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = venv.step(action)
        tau, _ = policy.predict(track_obs, episode_start=starts)
        step = tracking.step(tau, autoreset=True)
        track_obs, starts = step.obs, step.terminated | step.truncated
        np.testing.assert_array_equal(step.info["tau"], np.stack([i["tau"] for i in infos]))
        np.testing.assert_array_equal(starts, dones)
    assert np.abs(policy.diagnostics()["residual_torque"]).max() > 0


def test_learned_policy_is_deterministic(saved_agent):
    policy = load_learned_policy("residual", saved_agent[0])
    obs = np.zeros(12)
    obs[[2, 5]] = 0.5
    first, _ = policy.predict(obs, episode_start=True)
    second, _ = policy.predict(obs, episode_start=True)
    np.testing.assert_array_equal(first, second)
    assert first.shape == (3,)


def _copy_with_metadata(saved_agent, tmp_path, **changes):
    path = tmp_path / "other.zip"
    path.write_bytes(saved_agent[0].read_bytes())
    meta = json.loads(metadata_path(saved_agent[0]).read_text())
    meta.update(changes)
    metadata_path(path).write_text(json.dumps(meta))
    return path


def test_refuses_other_task_or_layout(saved_agent, tmp_path):
    with pytest.raises(ValueError, match="task 'switching', not 'residual'"):
        load_learned_policy(
            "residual", _copy_with_metadata(saved_agent, tmp_path, task="switching")
        )
    with pytest.raises(ValueError, match="observation layout 'residual-v0'"):
        load_learned_policy(
            "residual", _copy_with_metadata(saved_agent, tmp_path, obs_layout="residual-v0")
        )


def test_refuses_files_without_metadata(saved_agent, tmp_path):
    bare = tmp_path / "bare.zip"
    bare.write_bytes(saved_agent[0].read_bytes())
    with pytest.raises(ValueError, match="no metadata"):
        load_learned_policy("residual", bare)
    with pytest.raises(FileNotFoundError):
        load_learned_policy("residual", tmp_path / "absent.zip")
    with pytest.raises(ValueError, match="not 'switching'"):
        load_learned_policy("switching", saved_agent[0])


def test_observation_normalisation_matches_vec_normalize(tmp_path):
    """A run with VecNormalize(norm_obs) stores its statistics; the policy applies them as
    VecNormalize does (through the JSON round trip)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from phantom_mmac.train.metadata import normalize_observation, read_metadata

    venv = VecNormalize(residual_vec_env(2, seed=0, **ENV), norm_obs=True, clip_obs=3.0)
    venv.reset()
    for _ in range(10):
        obs, *_ = venv.step(np.random.default_rng(0).uniform(-1, 1, (2, 3)).astype(np.float32))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    path = tmp_path / "norm.zip"
    save_agent(path, model, agent_metadata(RESIDUAL_TASK, "ppo", model, ENV))
    raw = venv.get_original_obs()
    stats = read_metadata(path)["obs_normalization"]
    np.testing.assert_array_equal(normalize_observation(raw, stats), venv.normalize_obs(raw))
