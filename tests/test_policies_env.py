"""The controllers on the real PhantomTracking-v1 (nominal plant, θ̂(0) = 0, paper reference)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac.envs.dynamics import NOMINAL_THETA, mass_matrix
from phantom_mmac.envs.plant import ENCODER_RESOLUTION
from phantom_mmac.envs.reference import make_reference
from phantom_mmac.policies import POLICY_NAMES, make_policy
from phantom_mmac.policies.baselines import CT_KP

DT = 0.005
PERIOD = 8.0  # the paper's square-wave period [s]
PER_PERIOD = int(PERIOD / DT)


def build(name: str):
    overrides = {"theta": NOMINAL_THETA} if name == "computed_torque" else {}
    return make_policy(name, **overrides)


def play(policy, seed: int = 0, **env_kwargs) -> dict[str, np.ndarray]:
    """One episode with our own loop: per-step true tracking error (n, 3), rewards, the policy."""
    env = gym.make("PhantomTracking-v1", **env_kwargs)
    obs, _ = env.reset(seed=seed)
    errors, rewards = [], []
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=start)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        errors.append(info["tracking_error"])
        rewards.append(reward)
        if terminated or truncated:
            break
    env.close()
    assert not terminated
    return {"error": np.array(errors), "reward": np.array(rewards)}


@pytest.fixture(scope="module")
def cac_and_pd():
    return play(make_policy("cac")), play(make_policy("pd"))


def test_cac_error_decays_from_its_transient(cac_and_pd):
    """θ̂(0) = 0 leaves gravity uncompensated at first (PD's sag is G/K_P ≈ 0.07 rad on joint
    2); CAC learns it. Its RMS ‖e‖ over the last period must fall below 0.4× its first-period
    peak (measured ≈ 0.24: 0.011 vs 0.045 rad) and below 0.25× PD's last-period RMS (measured
    ≈ 0.15), the error left by friction and quantization once θ̂ has adapted."""
    cac, pd = cac_and_pd
    norm = np.linalg.norm(cac["error"], axis=1)
    assert len(norm) == 3 * PER_PERIOD
    first_peak = norm[:PER_PERIOD].max()
    last_rms = np.sqrt(np.mean(norm[-PER_PERIOD:] ** 2))
    pd_last_rms = np.sqrt(np.mean(np.linalg.norm(pd["error"], axis=1)[-PER_PERIOD:] ** 2))
    assert first_peak > 0.03
    assert last_rms < 0.4 * first_peak
    assert last_rms < 0.25 * pd_last_rms


def test_computed_torque_tracks_to_the_encoder_scale():
    """With θ exact, the error loop is e'' + K_D' e' + K_P' e = (quantization, sampling,
    friction). Without friction only quantization is left: peak |e_j| within 8 encoder counts
    (measured ≈ 4) and RMS within 2 (measured < 1). With the env's Coulomb friction τ_c the
    static error adds τ_c/(M_jj K_P'), M_jj the smallest diagonal inertia over the path. One
    period suffices: nothing adapts."""
    res = np.array(ENCODER_RESOLUTION)
    clean = play(build("computed_torque"), duration=PERIOD, friction=False)["error"]
    assert np.all(np.abs(clean).max(axis=0) < 8 * res)
    assert np.all(np.sqrt(np.mean(clean**2, axis=0)) < 2 * res)

    env = gym.make("PhantomTracking-v1")
    coulomb = np.asarray(env.unwrapped.core.plant.config.coulomb)
    env.close()
    q_des, _, _ = make_reference()(np.arange(PER_PERIOD) * DT)
    m_min = np.diagonal(mass_matrix(q_des, NOMINAL_THETA), axis1=1, axis2=2).min(axis=0)
    bound = coulomb / (m_min * np.diagonal(CT_KP)) + 8 * res
    rough = play(build("computed_torque"), duration=PERIOD)["error"]
    assert np.all(np.abs(rough).max(axis=0) < bound)
    assert np.all(np.abs(rough).max(axis=0) > np.abs(clean).max(axis=0))  # friction shows


def _mm_instant_run(**overrides) -> tuple[dict[str, np.ndarray], object]:
    policy = make_policy("mm_instant", **overrides)
    return play(policy), policy


@pytest.fixture(scope="module")
def wellposed_and_identified():
    return _mm_instant_run(), _mm_instant_run(gate="identified")


def _joint_rms(error: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(error**2, axis=0))


def test_default_gate_uses_theta_ls_from_the_first_transient(cac_and_pd, wellposed_and_identified):
    """The paper's reading (gate="wellposed"): θ_LS is used as soon as ξ is numerically
    invertible, within 0.5 s of the start (measured 0.30 s), while the reference's first move
    is still under way. The evidence then acts on the first transient: joint 2's RMS error and
    the first period's peak error (max joint) fall below 0.85× CAC's (measured 0.76× and
    0.58×): the issue's target for the paper's effect on the nominal plant."""
    cac, _ = cac_and_pd
    (run, policy), _ = wellposed_and_identified
    since = policy.diagnostics()["theta_ls_since"][0]
    assert 0.0 < since <= 0.5
    assert policy.switch_times(0)[0] >= since
    assert _joint_rms(run["error"])[1] < 0.85 * _joint_rms(cac["error"])[1]
    peak = np.abs(run["error"][:PER_PERIOD]).max()
    assert peak < 0.85 * np.abs(cac["error"][:PER_PERIOD]).max()


def test_identified_gate_waits_for_identification(cac_and_pd, wellposed_and_identified):
    """gate="identified" (excitation_threshold 1e-5, floor 1e-6) waits for identification:
    θ_LS first at 4.305 s (the first move alone does not separate θ1 from θ2), two switches
    at 6.44 s and 8.1 s, and until the first reset the run is CAC's to the last bit."""
    cac, _ = cac_and_pd
    _, (run, policy) = wellposed_and_identified
    assert policy.diagnostics()["theta_ls_since"][0] == pytest.approx(4.305, abs=1e-9)
    assert policy.switch_times(0) == [6.44, 8.1]
    np.testing.assert_array_equal(run["error"][:1280], cac["error"][:1280])  # 6.4 s


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_evaluate_policy_runs_and_matches_our_loop(name):
    """SB3's evaluate_policy accepts every policy; its mean reward is our loop's return.

    SB3's DummyVecEnv keeps rewards in a float32 buffer and sums them in float64, so our
    return is summed the same way; then the two agree to rounding (the actions are equal)."""
    seed = 7
    vec = DummyVecEnv([lambda: gym.make("PhantomTracking-v1", duration=2.0)])
    vec.seed(seed)
    mean, std = evaluate_policy(build(name), vec, n_eval_episodes=1, warn=False)
    ours = play(build(name), seed=seed, duration=2.0)["reward"]
    assert len(ours) == int(2.0 / DT)
    assert std == 0.0
    assert mean == pytest.approx(ours.astype(np.float32).astype(np.float64).sum(), rel=1e-12)
    assert mean == pytest.approx(ours.sum(), rel=1e-6)
