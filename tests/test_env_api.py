"""The env ids as Gymnasium clients meet them: keyword errors, render modes, episode length,
and a stateful controller over consecutive episodes under every autoreset mode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.policies import make_policy

IDS = ("PhantomTracking-v1", "PhantomTrackingRandomized-v1", "PhantomResidual-v1",
       "PhantomSwitching-v1")  # fmt: skip
TRACKING_IDS = IDS[:2]
DT = 0.005


@pytest.mark.parametrize("env_id", IDS)
def test_unknown_keyword_is_a_type_error_worded_as_python(env_id):
    """torchrl probes optional keywords (frameskip) and expects TypeError; callers of the first
    release caught ValueError: the error is both."""
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'") as err:
        gym.make(env_id, frameskip=2)
    assert isinstance(err.value, ValueError)


@pytest.mark.filterwarnings("ignore:.*render_mode='ansi'")  # Gymnasium's, before ours
@pytest.mark.parametrize("env_id", IDS)
def test_every_id_renders_the_arm_at_one_frame_per_step(env_id):
    env = gym.make(env_id, render_mode="rgb_array", duration=0.05)
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert env.metadata["render_fps"] == round(1 / DT) == 200
    with pytest.raises(ValueError, match="render_mode"):
        gym.make(env_id, render_mode="ansi")
    env.close()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("duration", [10.0, 24.0, 30.0])
def test_duration_is_the_one_owner_of_the_episode_length(env_id, duration):
    """gym.make(id, duration=d): the spec says d/dt steps and the episode lasts exactly that
    long (no registered TimeLimit cuts a longer one short)."""
    steps = round(duration / DT)
    env = gym.make(env_id, duration=duration)
    # the switching task's step is one decision of 10 control steps
    per_step = 10 if env_id == "PhantomSwitching-v1" else 1
    assert env.spec.max_episode_steps == steps // per_step
    if env_id in TRACKING_IDS:
        obs, _ = env.reset(seed=0)
        policy = make_policy("pd")  # stable on every plant: the episode runs to its end
        n = 0
        while True:
            n += 1
            obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
            if terminated or truncated:
                break
        assert (n, terminated, truncated) == (steps, False, True)
    assert gym.make(env_id).spec.max_episode_steps == 4800 // per_step


@pytest.mark.parametrize("duration", [10.0, 30.0])
def test_vector_env_episode_length_follows_duration(duration):
    vec = gym.make_vec("PhantomTracking-v1", num_envs=2, vectorization_mode="vector_entry_point",
                       duration=duration)  # fmt: skip
    assert vec.unwrapped.core.max_steps == round(duration / DT)
    assert vec.spec.max_episode_steps == round(duration / DT)


def test_an_explicit_time_limit_of_the_caller_stays():
    env = gym.make("PhantomTracking-v1", max_episode_steps=100)
    assert env.spec.max_episode_steps == 100


# ------------------------------------------------------------------------------------------
# A stateful controller over consecutive episodes: every episode as in a fresh env.
# ------------------------------------------------------------------------------------------
EPISODE = 0.5  # s: 100 steps, long enough for the controller's state to matter
SEED = 123


def _fresh_returns(n_episodes: int, seeds: list[int]) -> np.ndarray:
    """Episode k of env i in its own fresh single env and a new policy: (n_envs, n_episodes)."""
    out = np.zeros((len(seeds), n_episodes))
    for i, seed in enumerate(seeds):
        env = gym.make("PhantomTrackingRandomized-v1", duration=EPISODE)
        env.reset(seed=seed)
        for k in range(n_episodes):  # the env's k-th episode, each played by a new policy
            obs, _ = env.reset() if k else env.reset(seed=seed)
            out[i, k] = _play(env, make_policy("cac"), obs)
    return out


def _play(env: gym.Env, policy, obs: np.ndarray) -> float:
    """The return of the episode ``env`` has just been reset into (first observation ``obs``)."""
    done, total = False, 0.0
    while not done:
        action, _ = policy.predict(obs)
        obs, r, term, trunc, _ = env.step(action)
        total += r
        done = term or trunc
    return total


def test_one_policy_object_over_episodes_of_a_single_env():
    """The README quick start run twice with one policy object: the second episode must not
    inherit the first's controller state (policy.reset() after env.reset())."""
    fresh = _fresh_returns(2, [SEED])[0]
    env = gym.make("PhantomTrackingRandomized-v1", duration=EPISODE)
    policy = make_policy("cac")
    returns = []
    for k in range(2):
        obs, _ = env.reset(seed=SEED) if k == 0 else env.reset()
        policy.reset()
        returns.append(_play(env, policy, obs))
    np.testing.assert_allclose(returns, fresh, rtol=1e-12)
    assert abs(fresh[1] - fresh[0]) > 1e-6 * abs(fresh[0])  # two plants: a weak test otherwise


@pytest.mark.parametrize("mode", ["same_step", "next_step", "disabled"])
def test_vector_env_loop_gives_every_episode_as_a_fresh_env(mode):
    """SAME_STEP (default): the natural SB3 loop, episode_start = done of the previous step.
    NEXT_STEP: episode_start = done of the step before the previous one (the reset step's
    observation starts the episode). DISABLED: reset the ended envs by mask, then start them."""
    n, n_episodes = 3, 3
    seeds = [SEED + i for i in range(n)]
    fresh = _fresh_returns(n_episodes, seeds)
    vec = gym.make_vec("PhantomTrackingRandomized-v1", num_envs=n, duration=EPISODE,
                       vectorization_mode="vector_entry_point", autoreset_mode=mode)  # fmt: skip
    policy = make_policy("cac")
    obs, _ = vec.reset(seed=SEED)
    start = np.ones(n, dtype=bool)
    prev_done = np.zeros(n, dtype=bool)
    totals = np.zeros(n)
    returns = [[] for _ in range(n)]
    steps = round(EPISODE / DT)
    for _ in range(n_episodes * (steps + (mode == "next_step"))):
        action, _ = policy.predict(obs, episode_start=start)
        obs, reward, term, trunc, _ = vec.step(action)
        done = term | trunc
        totals += reward
        for i in np.flatnonzero(done):
            returns[i].append(totals[i])
            totals[i] = 0.0
        if mode == "same_step":
            start = done
        elif mode == "next_step":
            start, prev_done = prev_done, done
        else:
            start = done
            if done.any():
                obs, _ = vec.reset(options={"reset_mask": done})
    np.testing.assert_allclose(np.array(returns), fresh, rtol=1e-12)


# ------------------------------------------------------------------------------------------
# A reward that falling cannot beat.
# ------------------------------------------------------------------------------------------
def _episode(env_id: str, policy=None, seed: int = 0) -> tuple[float, int, dict]:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    total, n = 0.0, 0
    while True:
        action = policy.predict(obs)[0] if policy is not None else np.zeros(3)
        obs, r, terminated, truncated, info = env.step(action)
        total += r
        n += 1
        if terminated or truncated:
            return total, n, info


def test_falling_scores_below_every_fixed_controllers_full_episode():
    """Zero torque falls. Without a terminal cost a fall's few steps would cost less than a full
    episode of pd, cac_ofb or Algorithm 1; the divergence pays the per-step bound for every step
    left, which no full episode can undercut: its steps each cost at most that."""
    fall, steps, info = _episode("PhantomTracking-v1")
    assert steps < 100 and info["termination_reason"]
    cap = 3 * (0.25 / 0.02) ** 2 + 3 * 0.01  # the largest cost of one step
    assert info["terminal_cost"] == pytest.approx((4800 - steps) * cap, rel=1e-12)
    for name in ("pd", "cac_ofb", "mm_prerouted", "mm_prerouted_ofb"):
        full, n, last = _episode("PhantomTracking-v1", make_policy(name))
        assert n == 4800 and last["terminal_cost"] == 0.0
        assert fall < full
        assert full >= -4800 * cap  # every full episode lies within the bound


@pytest.mark.parametrize(
    "name", ["PhantomTracking", "PhantomTrackingRandomized", "PhantomResidual", "PhantomSwitching"]
)
def test_the_v0_ids_are_deprecated_in_favour_of_v1(name: str) -> None:
    """v1 changed every trajectory (the portable plant math) and the code behind v0's numbers
    is gone, so v0 is not registered: Gymnasium's DeprecatedEnv names the version to use."""
    assert f"{name}-v1" in gym.registry and f"{name}-v0" not in gym.registry
    with pytest.raises(gym.error.DeprecatedEnv, match=f"{name}-v1"):
        gym.make(f"{name}-v0")
