"""PhantomSwitching-v1: spaces, both baselines inside its action space, batch = single envs,
a train smoke run and the saved agent as a policy."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml
from vec_env_checks import assert_same_step

import phantom_mmac  # noqa: F401  (registers the tracking ids)
import phantom_mmac.train  # noqa: F401  (registers PhantomSwitching-v1)
from phantom_mmac.policies import make_policy
from phantom_mmac.train import ENV_IDS
from phantom_mmac.train.switching import (
    ENV_ID,
    OBS_BASE_DIM,
    SwitchingTask,
    make_controller,
    switching_vec_env,
)
from phantom_mmac.train.task import TrackingTask

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

SHORT = 0.1  # s: 20 control steps, 2 decisions of 50 ms
FAST_GATE = {"gate": "wellposed"}  # the default gate: θ_LS from ≈ 0.3 s on, resets early


def test_registration_imports_no_torch():
    assert ENV_IDS[ENV_ID] == "phantom_mmac.train.switching:PhantomSwitchingEnv"
    code = (
        "import sys, gymnasium as gym, phantom_mmac.train;"
        f"gym.make('{ENV_ID}').reset(seed=0);"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("randomize", [True, False])
def test_check_env_gymnasium_and_sb3(randomize):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, duration=SHORT, randomize=randomize)
    assert env.observation_space == gym.spaces.Box(-100, 100, (OBS_BASE_DIM + 8,), np.float32)
    assert env.action_space == gym.spaces.Discrete(9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # both checkers report problems as warnings
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def _tracking_twin(seed: int, **env_kwargs):
    """The plain tracking task on the same plant and episodes as the switching env."""
    task = TrackingTask(1, **env_kwargs)
    task.seed([seed])
    return task


@pytest.mark.parametrize("randomize", [True, False])
def test_keep_everywhere_is_cac(randomize):
    """Action 0 at every decision: the torques and the trajectory of make_policy("cac") on the
    same plant, control step by control step (k = 1) and summed over decisions (k = 7, an
    episode of 66 steps: a shorter last decision), over an episode end and the next episode."""
    seed, duration = 4, 0.33
    for k in (1, 7):
        env = gym.make(ENV_ID, duration=duration, randomize=randomize, decision_steps=k)
        twin = _tracking_twin(seed, duration=duration, randomize=randomize)
        cac = make_policy("cac")
        env.reset(seed=seed)
        obs, _ = twin.reset()
        start = True
        for _ in range(2):  # two episodes
            done = False
            while not done:
                reward, steps = 0.0, 0
                while steps < k:
                    tau, _ = cac.predict(obs[0], episode_start=start)
                    start = False
                    step = twin.step(tau[None])
                    obs, reward, steps = step.obs, reward + step.reward[0], steps + 1
                    if step.truncated[0] or step.terminated[0]:
                        break
                _, r, term, trunc, info = env.step(0)
                np.testing.assert_array_equal(info["tau"], step.info["tau"][0])
                np.testing.assert_array_equal(info["q"], step.info["q"][0])
                assert r == reward and info["switch_count"] == 0
                assert (term, trunc) == (bool(step.terminated[0]), bool(step.truncated[0]))
                done = term or trunc
            env.reset()
            obs, _ = twin.reset()
            start = True


@pytest.mark.parametrize("controller", ["mm_instant", "mm_instant_ofb"])
@pytest.mark.parametrize("randomize", [True, False])
def test_delta_w_best_everywhere_is_algorithm_2(controller, randomize):
    """k = 1 and, at every decision, the choice with the lowest ΔW (candidate 1 where its
    ΔW < 0, else keep): the torques and the switches of make_policy(controller), Algorithm 2,
    control step by control step (6 s: 15–160 resets, 15–72 switches in these episodes)."""
    seed, duration = 2, 6.0
    env = gym.make(
        ENV_ID, duration=duration, randomize=randomize, decision_steps=1,
        controller=controller, controller_overrides=FAST_GATE,
    )  # fmt: skip
    twin = _tracking_twin(seed, duration=duration, randomize=randomize)
    alg2 = make_policy(controller, **FAST_GATE)
    _, info = env.reset(seed=seed)
    obs, _ = twin.reset()
    start, resets = True, 0
    while True:
        best = info["theta_ls_available"] and info["delta_w"][0] < 0
        resets += best
        tau, _ = alg2.predict(obs[0], episode_start=start)
        start = False
        step = twin.step(tau[None])
        obs = step.obs
        _, r, term, trunc, info = env.step(int(best))
        np.testing.assert_array_equal(info["tau"], step.info["tau"][0])
        assert r == step.reward[0]
        assert info["switch_count"] == alg2.diagnostics()["switch_count"][0]
        if term or trunc:
            break
    assert resets >= 15 and info["switch_count"] >= 10


def test_first_candidate_is_algorithm_2s_choice():
    """The offered candidates are the K Γ⁻¹-nearest to θ_LS by increasing ΔW; the first is the
    one Algorithm 2 resets to, with the very ΔW it compares with 0."""
    task = SwitchingTask(3, duration=6.0, decision_steps=1, controller_overrides=FAST_GATE)
    task.seed([0, 1, 2])
    task.reset()
    sup = task.controller.supervisor
    checked = 0
    for _ in range(1100):
        step = task.step(np.zeros(3, dtype=np.int64))
        avail = step.info["theta_ls_available"]
        if not avail.any():
            continue
        index, dw = step.info["candidate_index"][avail], step.info["delta_w"][avail]
        np.testing.assert_array_equal(index[:, 0], sup._best_index[avail])
        np.testing.assert_array_equal(dw[:, 0], sup.diagnostics()["delta_w"][avail])
        assert np.all(np.diff(dw, axis=1) >= 0)
        checked += avail.sum()
    assert checked > 100


@pytest.mark.parametrize(
    "kwargs",
    [
        {"duration": SHORT},
        # decisions of 7 steps; a runaway limit of 0.3 rad/s ends episodes inside decisions, at
        # different times in different envs
        {"duration": 0.3, "decision_steps": 7, "max_speed": 0.3, "initial_state_noise": 0.05},
        # θ_LS from ≈ 2.2 s on: random actions reset θ̂ (an episode is 30 decisions of 20 steps)
        {"duration": 3.0, "decision_steps": 20, "controller_overrides": FAST_GATE},
        {"duration": SHORT, "controller": "mm_instant_ofb", "n_candidates": 3, "randomize": False},
    ],
)  # fmt: skip
def test_vec_env_equals_dummy_vec_env(kwargs):
    n = 3
    ours = switching_vec_env(n, **kwargs)
    theirs = DummyVecEnv([lambda: gym.make(ENV_ID, **kwargs) for _ in range(n)])
    ours.seed(11)
    theirs.seed(11)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    ended = resets = mid_decision = 0
    for k in range(40):
        actions = rng.integers(0, ours.action_space.n, n)
        step = ours.step(actions)
        assert_same_step(step, theirs.step(actions), k)
        ended += step[2].sum()
        resets += sum(info["requested_reset"] for info in step[3])
        mid_decision += sum("termination_reason" in info for info in step[3])
        if k == 33:  # an unseeded reset continues every env's seed sequence in both
            np.testing.assert_array_equal(ours.reset(), theirs.reset())
    assert ended >= n
    if "max_speed" in kwargs:
        assert mid_decision >= 5
    if "controller_overrides" in kwargs:
        assert resets >= 10


def test_actions_and_arguments_are_checked():
    task = SwitchingTask(2, duration=SHORT, n_candidates=4)
    task.seed([0, 1])
    task.reset()
    for bad in (np.array([0, 5]), np.array([-1, 0]), np.array([0.5, 1.0]), np.zeros(3)):
        with pytest.raises(ValueError, match="switching action"):
            task.step(bad)
    with pytest.raises(ValueError, match="controller must be one of"):
        SwitchingTask(1, controller="cac")
    with pytest.raises(ValueError, match="decision_steps"):
        SwitchingTask(1, decision_steps=0)
    with pytest.raises(ValueError, match="n_candidates"):
        SwitchingTask(1, n_candidates=0)
    with pytest.raises(ValueError, match="unknown override"):
        SwitchingTask(1, controller_overrides={"k_f": 1.0})
    with pytest.raises(RuntimeError, match="external-decision"):
        make_policy("mm_instant").supervisor.request_reset(np.array([0]), np.array([0]))
    assert make_controller("mm_instant_ofb", 0.005).supervisor.automatic is False


# --------------------------------------------------------------------------------------------
# Training and the saved agent.
# --------------------------------------------------------------------------------------------
TINY = {
    "n_envs": 2,
    "env": {"duration": 0.25},  # 5 decisions per episode
    "eval": {"freq": 200, "n_episodes": 2, "n_envs": 2},
    "final_eval": {"n_episodes": 2},
    "checkpoint": {"freq": 200, "keep": 2},
}
TINY_ALGO = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}},
    "dqn": {
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 2000,
        "train_freq": 4,
        "target_update_interval": 100,
        "policy_kwargs": {"net_arch": [16]},
    },
}


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_train_smoke_run_and_evaluate(tmp_path, algo):
    import json

    from phantom_mmac.cli import main
    from phantom_mmac.train.agents import SwitchingAgentPolicy, load_learned_policy

    config = tmp_path / f"tiny_{algo}.yaml"
    config.write_text(yaml.safe_dump({**TINY, "algo": TINY_ALGO[algo]}))
    run = tmp_path / "run"
    args = ["--task", "switching", "--algo", algo, "--config", str(config), "--timesteps", "500"]
    assert main(["train", *args, "--out", str(run), "--quiet"]) == 0
    for name in ("config.yaml", "model.zip", "model.json", "final_eval.json"):
        assert (run / name).is_file(), name
    meta = json.loads((run / "model.json").read_text())
    assert meta["task"] == "switching" and meta["decision_steps"] == 10
    result = json.loads((run / "final_eval.json").read_text())
    assert set(result["agents"]) == {"final", "best", "baseline"}

    policy = load_learned_policy("switching", run / "model.zip")
    assert isinstance(policy, SwitchingAgentPolicy)
    out = tmp_path / "eval"
    code = main(
        [
            "evaluate",
            "--scenario", "paper_state_feedback", "--policy", f"switching:{run / 'model.zip'}",
            "--duration", "1", "--workers", "1", "--quiet", "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 0
    summary = json.loads(next(out.rglob("summary.json")).read_text())
    assert "switching:model" in json.dumps(summary)


def test_saved_agent_acts_as_in_its_env(tmp_path):
    """The loaded agent on the tracking env applies the torques it applies in
    PhantomSwitching-v1 (its resets included), across an episode end."""
    import torch
    from stable_baselines3 import PPO

    from phantom_mmac.train.agent_files import agent_metadata, save_agent
    from phantom_mmac.train.agents import load_learned_policy
    from phantom_mmac.train.tasks import SWITCHING_TASK

    torch.set_num_threads(1)
    env_kwargs = {"duration": 3.0, "decision_steps": 10, "controller_overrides": FAST_GATE}
    n, seed = 2, 5
    venv = switching_vec_env(n, **env_kwargs)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    path = tmp_path / "model.zip"
    save_agent(path, model, agent_metadata(SWITCHING_TASK, "ppo", model, env_kwargs))
    policy = load_learned_policy("switching", path)

    venv.seed(seed)
    obs = venv.reset()
    tracking = TrackingTask(n, randomize=True, duration=env_kwargs["duration"])
    tracking.seed([seed + i for i in range(n)])
    track_obs, _ = tracking.reset()
    starts = np.ones(n, dtype=bool)
    resets = 0
    for _ in range(65):  # 650 control steps: past the 600-step episode end; θ_LS from 2.2 s
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = venv.step(action)
        for _ in range(env_kwargs["decision_steps"]):
            tau, _ = policy.predict(track_obs, episode_start=starts)
            step = tracking.step(tau, autoreset=True)
            track_obs, starts = step.obs, step.terminated | step.truncated
            if starts.any():
                break
        np.testing.assert_array_equal(step.info["tau"], np.stack([i["tau"] for i in infos]))
        np.testing.assert_array_equal(starts, dones)
        resets += sum(info["requested_reset"] for info in infos)
    assert resets > 0 and policy.diagnostics()["switch_count"].shape == (n,)
