"""Tests of ``PhantomTracking-v1`` (``phantom_mmac.envs.tracking``): the Gymnasium contract, the
observation layout, the physics of one step against independent integrations, reward, seeding,
episode end, reset options and rendering.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.envs.dynamics import (
    NOMINAL_THETA,
    PhantomParameters,
    forward_dynamics,
    gravity,
    point_mass_theta,
)
from phantom_mmac.envs.integrator import rk4_period
from phantom_mmac.envs.reference import FilteredSquareWave
from phantom_mmac.envs.tracking import PhantomTrackingEnv

DT = 0.005
TAU_MAX = np.array([0.380, 0.320, 0.320])  # docs/model.md §6.1, continuous limits [N·m]
RESOLUTION = 2 * np.pi / (4096 * np.array([13.3, 11.2, 11.2]))  # rad per encoder count
VISCOUS, COULOMB, COULOMB_VELOCITY = 5e-4, 0.01, 0.05  # the env's default friction
NO_GRAVITY_THETA = np.concatenate([NOMINAL_THETA[:6], [0.0, 0.0]])  # at rest it stays at rest


def _env(**kwargs) -> PhantomTrackingEnv:
    return PhantomTrackingEnv(**kwargs)


def _actions(seed: int, n: int, scale: float = 0.3) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale, scale, size=(n, 3)) * TAU_MAX


def _gravity_hold(info: dict, kp: float = 1.0, kd: float = 0.05) -> np.ndarray:
    """PD + gravity compensation on the true state (keeps the arm inside its limits)."""
    q_des = info["q"] - info["tracking_error"]
    return gravity(info["q"], info["theta"]) + kp * (q_des - info["q"]) - kd * info["dq"]


# --------------------------------------------------------------------------------------
# Gymnasium / SB3 contract
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["PhantomTracking-v1", "PhantomTrackingRandomized-v1"])
def test_env_checkers(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        # infinite observation bounds, float64 and a non-[-1, 1] action box are by design
        warnings.simplefilter("ignore")
        check_env(gym.make(env_id).unwrapped)
        sb3_check_env(gym.make(env_id).unwrapped)


def test_spaces() -> None:
    env = _env()
    assert env.observation_space.shape == (12,)
    assert env.observation_space.dtype == np.float64
    np.testing.assert_allclose(env.action_space.high, TAU_MAX)
    np.testing.assert_allclose(env.action_space.low, -TAU_MAX)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float64 and obs.shape == (12,)


# --------------------------------------------------------------------------------------
# Observation layout
# --------------------------------------------------------------------------------------
def _check_encoder(obs: np.ndarray, q_true: np.ndarray) -> None:
    counts = obs[:3] / RESOLUTION
    # obs = round(q / res) · res: whole counts up to float rounding (|counts| ≲ 1e5)
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-7)
    assert np.all(np.abs(obs[:3] - q_true) <= 0.5 * RESOLUTION * (1 + 1e-9))


@pytest.mark.parametrize("seed", [0, 7])
def test_reset_observation_layout(seed: int) -> None:
    env = _env()
    obs, info = env.reset(seed=seed)
    q_des, dq_des, ddq_des = FilteredSquareWave()(0.0)
    assert info["t"] == 0.0
    # the robot starts at rest on the reference
    np.testing.assert_array_equal(info["q"], q_des)
    np.testing.assert_array_equal(info["dq"], dq_des)
    np.testing.assert_array_equal(info["tracking_error"], 0.0)
    np.testing.assert_array_equal(info["tau"], 0.0)
    _check_encoder(obs, info["q"])
    np.testing.assert_array_equal(obs[3:6], q_des)
    np.testing.assert_array_equal(obs[6:9], dq_des)
    np.testing.assert_array_equal(obs[9:12], ddq_des)
    # the reference starts at q_des = home, q̇_d = 0 and accelerates: q̈_d(0) = A ω_n² = 2 rad/s²
    np.testing.assert_allclose(obs[9:12], 0.5 * 2.0**2)


def test_observation_while_moving_is_encoder_and_reference() -> None:
    env = _env()
    obs, info = env.reset(seed=1)
    ref = FilteredSquareWave()
    for k, a in enumerate(_actions(1, 60), start=1):
        obs, _, terminated, _, info = env.step(_gravity_hold(info) + a)
        assert not terminated
        assert info["t"] == pytest.approx(k * DT, abs=1e-12)
        _check_encoder(obs, info["q"])
        q_des, dq_des, ddq_des = ref(k * DT)
        np.testing.assert_allclose(obs[3:], np.concatenate([q_des, dq_des, ddq_des]), rtol=1e-13)
        np.testing.assert_allclose(info["tracking_error"], info["q"] - q_des, rtol=1e-13)
    assert np.abs(info["dq"]).max() > 0.01  # the arm did move, so quantization was exercised


def test_reference_through_a_switch_instant() -> None:
    # Zero gravity and zero torque: the arm stays exactly at rest, so the run cannot diverge;
    # q̈_d jumps at t = 4 s (the square wave switches): the table must follow k·dt exactly.
    env = _env()
    env.reset(seed=0, options={"theta": NO_GRAVITY_THETA})
    ref = FilteredSquareWave()
    jumps = 0.0
    prev = None
    for k in range(1, 811):
        obs, _, terminated, truncated, info = env.step(np.zeros(3))
        assert not (terminated or truncated)
        expected = np.concatenate(ref(k * DT))
        np.testing.assert_allclose(obs[3:], expected, rtol=1e-12, atol=1e-12)
        if prev is not None:
            jumps = max(jumps, np.abs(obs[9:] - prev).max())
        prev = obs[9:].copy()
    assert jumps > 3.0  # q̈_d went from ≈ 0 to ≈ −2·A·ω_n² = −4 rad/s² at t = 4 s
    np.testing.assert_array_equal(info["q"], [0.0, 0.0, 0.5])


# --------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------
def test_saturation_applies_exactly_tau_max() -> None:
    env = _env()
    _, info0 = env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1e6, -1e6, 50.0]))
    np.testing.assert_array_equal(info["tau"], [TAU_MAX[0], -TAU_MAX[1], TAU_MAX[2]])
    # and the plant felt exactly that torque
    q1, dq1 = rk4_period(
        info0["q"], info0["dq"], info["tau"], info0["theta"], DT, 5,
        viscous=VISCOUS, coulomb=COULOMB, coulomb_velocity=COULOMB_VELOCITY,
    )  # fmt: skip
    np.testing.assert_allclose(info["q"], q1, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(info["dq"], dq1, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize(
    "action",
    [np.zeros(2), np.zeros(4), np.zeros((3, 3)), np.float64(0.0), [np.nan, 0, 0], [0, np.inf, 0]],
)
def test_bad_action_raises(action) -> None:
    env = _env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


# --------------------------------------------------------------------------------------
# One step against independent integrations
# --------------------------------------------------------------------------------------
TAUS = [np.array([0.05, -0.1, 0.08]), np.array([0.3, 0.25, -0.3])]


@pytest.mark.parametrize("tau", TAUS)
def test_step_equals_rk4_period_with_env_friction(tau: np.ndarray) -> None:
    env = _env()
    _, info0 = env.reset(seed=3)
    q, dq = info0["q"], info0["dq"]
    for k in range(3):
        _, _, _, _, info = env.step(tau * (k + 1) / 3)
        q, dq = rk4_period(
            q, dq, tau * (k + 1) / 3, info0["theta"], DT, 5,
            viscous=VISCOUS, coulomb=COULOMB, coulomb_velocity=COULOMB_VELOCITY,
        )  # fmt: skip
        # same arithmetic, possibly in another kernel: agreement to rounding
        np.testing.assert_allclose(info["q"], q, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(info["dq"], dq, rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(info["theta"], info0["theta"])


def _ivp_step(q, dq, tau, theta, visc, coul, v_eps=COULOMB_VELOCITY, dt=DT):
    def rhs(_t, x):
        return np.concatenate(
            [x[3:], forward_dynamics(x[:3], x[3:], tau, theta, visc, coul, v_eps)]
        )

    sol = solve_ivp(
        rhs, (0.0, dt), np.concatenate([q, dq]), method="DOP853", rtol=1e-13, atol=1e-14
    )
    return sol.y[:3, -1], sol.y[3:, -1]


@pytest.mark.parametrize("tau", TAUS)
def test_step_matches_solve_ivp_without_friction(tau: np.ndarray) -> None:
    # Smooth dynamics: 5 RK4 sub-steps over 5 ms have a local error ~ (ωh)⁵ ≪ 1e-9.
    env = _env(friction=False)
    _, info0 = env.reset(seed=3)
    _, _, _, _, info = env.step(tau)
    q, dq = _ivp_step(info0["q"], info0["dq"], tau, info0["theta"], 0.0, 0.0)
    np.testing.assert_allclose(info["q"], q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(info["dq"], dq, rtol=0, atol=1e-9)


@pytest.mark.parametrize("tau", TAUS)
def test_step_matches_solve_ivp_with_friction(tau: np.ndarray) -> None:
    # The tanh Coulomb term has a time constant M·v_eps/coulomb ≈ 2.5 ms at rest (joint 3), i.e.
    # ~2.5 of the default 1 ms sub-steps: starting from rest the default 5 sub-steps are only
    # accurate to ~2e-4 rad/s. With 320 sub-steps (h ≈ 16 µs) RK4's error is ~1e-11, so the
    # env's dynamics (friction law included) must match the reference solution to 1e-9.
    env = _env(n_substeps=320)
    _, info0 = env.reset(seed=3)
    _, _, _, _, info = env.step(tau)
    q, dq = _ivp_step(info0["q"], info0["dq"], tau, info0["theta"], VISCOUS, COULOMB)
    np.testing.assert_allclose(info["q"], q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(info["dq"], dq, rtol=0, atol=1e-9)
    assert np.abs(dq).min() > 1e-3  # all joints moved, so friction was active


def test_reward_formula() -> None:
    env = _env()
    _, info = env.reset(seed=5)
    for a in _actions(5, 30, scale=1.5):  # includes saturated torques
        _, reward, _, _, info = env.step(_gravity_hold(info) + a)
        e, tau = info["tracking_error"], info["tau"]
        tracking = np.sum((e / 0.02) ** 2)
        effort = 0.01 * np.sum((tau / TAU_MAX) ** 2)
        assert reward == pytest.approx(-(tracking + effort), rel=1e-12, abs=1e-15)
        assert info["tracking_cost"] == pytest.approx(tracking, rel=1e-12, abs=1e-15)
        assert info["torque_cost"] == pytest.approx(effort, rel=1e-12, abs=1e-15)
    assert effort > 0 and tracking > 0


# --------------------------------------------------------------------------------------
# Seeding
# --------------------------------------------------------------------------------------
def _rollout(env, seed, actions, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    infos = [info]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.concatenate([obs, [r, term, trunc]]))
        infos.append(info)
    q = np.array([i["q"] for i in infos])
    th = np.array([i["theta"] for i in infos])
    return np.concatenate(out), q, th


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("PhantomTracking-v1", {}),
        ("PhantomTracking-v1", {"encoder_noise": 2.0}),
        ("PhantomTrackingRandomized-v1", {"encoder_noise": 1.0}),
    ],
)
def test_same_seed_same_trajectory(env_id: str, kwargs: dict) -> None:
    actions = _actions(9, 40)
    a = _rollout(gym.make(env_id, **kwargs).unwrapped, 123, actions)
    b = _rollout(gym.make(env_id, **kwargs).unwrapped, 123, actions)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    if kwargs.get("encoder_noise"):
        c = _rollout(gym.make(env_id, **kwargs).unwrapped, 124, actions)
        assert not np.array_equal(a[0], c[0])  # the noise differs with the seed


def test_encoder_noise_is_noise_in_counts() -> None:
    env = _env(encoder_noise=3.0, reference={"kind": "setpoint", "position": [0.1, 0.2, 0.6]})
    diffs = []
    for seed in range(300):
        obs, info = env.reset(seed=seed, options={"theta": NO_GRAVITY_THETA})
        diffs.append((obs[:3] - info["q"]) / RESOLUTION)
    diffs = np.array(diffs)
    # N(0, 3²) counts then rounding: std ≈ sqrt(9 + 1/12) ≈ 3.01; 300×3 samples → ±5 %
    assert np.std(diffs) == pytest.approx(3.0, rel=0.1)
    assert abs(np.mean(diffs)) < 0.5  # zero mean: 900 samples, std of the mean ≈ 0.1
    # noisy readings are still whole counts
    counts = diffs + info["q"] / RESOLUTION
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-7)


def test_randomized_env_draws_different_plants_per_seed() -> None:
    env = gym.make("PhantomTrackingRandomized-v1").unwrapped
    thetas = np.array([env.reset(seed=s)[1]["theta"] for s in range(8)])
    assert len({tuple(t) for t in thetas}) == 8
    # each θ is a valid (positive definite) plant and near the nominal one (±20 % masses,
    # 35–65 g tip): well within a factor 3 of NOMINAL_THETA for θ1…θ6
    ratio = thetas[:, :6] / NOMINAL_THETA[:6]
    assert np.all(np.abs(ratio) < 3) and np.all(ratio[:, [0, 1, 3, 4, 5]] > 0.3)
    assert not np.allclose(thetas[0], NOMINAL_THETA)


def test_plant_stream_independent_of_noise_and_actions() -> None:
    # "episode k is the same for every policy": the plant drawn for a seed does not depend on
    # the noise setting, nor on what the policy did in earlier episodes.
    quiet = gym.make("PhantomTrackingRandomized-v1").unwrapped
    noisy = gym.make("PhantomTrackingRandomized-v1", encoder_noise=4.0).unwrapped
    th_q = [quiet.reset(seed=42)[1]["theta"]]
    th_n = [noisy.reset(seed=42)[1]["theta"]]
    for a in _actions(1, 5):
        quiet.step(np.zeros(3))
        noisy.step(a)
    th_q.append(quiet.reset()[1]["theta"])
    th_n.append(noisy.reset()[1]["theta"])
    np.testing.assert_array_equal(th_q, th_n)
    assert not np.array_equal(th_q[0], th_q[1])  # the second episode is a new plant


# --------------------------------------------------------------------------------------
# Episode end
# --------------------------------------------------------------------------------------
def test_default_episode_truncates_at_24_s() -> None:
    # both the registered env (TimeLimit 4800) and the bare env (its own duration = 24 s)
    wrapped, bare = gym.make("PhantomTracking-v1"), _env()
    for env in (wrapped, bare):
        env.reset(seed=0, options={"theta": NO_GRAVITY_THETA})
    for k in range(1, 4801):
        for env in (wrapped, bare):
            _, _, terminated, truncated, info = env.step(np.zeros(3))
            assert not terminated
            assert truncated == (k == 4800)
    assert info["t"] == pytest.approx(24.0, abs=1e-9)


def test_duration_sets_truncation() -> None:
    env = gym.make("PhantomTracking-v1", duration=1.0)
    env.reset(seed=0, options={"theta": NO_GRAVITY_THETA})
    flags = [env.step(np.zeros(3))[3] for _ in range(200)]
    assert flags == [False] * 199 + [True]


@pytest.mark.parametrize("joint", [0, 1, 2])
def test_divergence_terminates_with_reason(joint: int) -> None:
    env = _env()
    env.reset(seed=0, options={"theta": NOMINAL_THETA * 1e-3})
    action = np.zeros(3)
    action[joint] = TAU_MAX[joint]
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(info["q"])) and np.all(np.isfinite(info["dq"]))
        assert np.isfinite(reward)
        if terminated:
            break
    assert terminated and not truncated
    assert info["termination_reason"] in {"runaway_speed", "joint_limit_exceeded"}
    # the reason is true: speed above 50 rad/s or a limit exceeded by more than 0.5 rad
    if info["termination_reason"] == "runaway_speed":
        assert np.abs(info["dq"]).max() > 50.0


@pytest.mark.parametrize(
    ("q0", "diverges"),
    [
        ([np.pi / 2 + 0.45, 0.0, 0.5], False),  # q1 0.45 rad past +90°: tolerated (≤ 0.5 rad)
        ([np.pi / 2 + 0.55, 0.0, 0.5], True),  # 0.55 rad past: terminated
        ([0.0, 1.5, 0.05], False),  # q2 − q3 = 1.45 rad, 0.316 past the 65° coupling limit
        ([0.0, 1.5, -0.2], True),  # q2 − q3 = 1.7 rad, 0.566 past it
        ([0.0, -0.5, 1.4], True),  # q3 − q2 = 1.9 rad, 0.94 past the 55° coupling limit
    ],
)
def test_joint_limit_termination(q0: list, diverges: bool) -> None:
    # no gravity, no torque, at rest: the state does not move, only the limit check acts
    env = _env()
    env.reset(seed=0, options={"theta": NO_GRAVITY_THETA, "initial_state": {"q": q0}})
    _, _, terminated, _, info = env.step(np.zeros(3))
    np.testing.assert_array_equal(info["q"], q0)
    assert terminated == diverges
    if diverges:
        assert info["termination_reason"] == "joint_limit_exceeded"


def test_no_termination_reason_while_running() -> None:
    env = _env()
    _, info = env.reset(seed=0)
    _, _, terminated, _, info = env.step(_gravity_hold(info))
    assert not terminated and "termination_reason" not in info


# --------------------------------------------------------------------------------------
# Reset options
# --------------------------------------------------------------------------------------
def test_theta_option() -> None:
    env = _env()
    theta = NOMINAL_THETA * 1.3
    _, info = env.reset(seed=0, options={"theta": theta})
    np.testing.assert_array_equal(info["theta"], theta)
    _, _, _, _, info = env.step(np.zeros(3))
    np.testing.assert_array_equal(info["theta"], theta)


def test_payload_option_adds_point_mass() -> None:
    env = _env()
    _, base = env.reset(seed=0)
    _, info = env.reset(seed=0, options={"payload": 0.1})
    p = PhantomParameters()
    expected = base["theta"] + 0.1 * np.array(
        [0, p.l1**2, 0, p.l1**2, p.l2**2, p.l1 * p.l2, p.g * p.l1, p.g * p.l2]
    )
    np.testing.assert_allclose(info["theta"], expected, rtol=1e-13)
    # with an explicit theta the payload is added on top of it
    _, info = env.reset(seed=0, options={"theta": NO_GRAVITY_THETA, "payload": 0.1})
    np.testing.assert_allclose(
        info["theta"], NO_GRAVITY_THETA + point_mass_theta(0.1, p.l1, p.l2, p.g), rtol=1e-13
    )


def test_payload_schedule_switches_theta() -> None:
    env = _env()
    options = {"theta": NO_GRAVITY_THETA, "payload_schedule": [(0.5, 0.1)]}
    _, info = env.reset(seed=0, options=options)
    np.testing.assert_array_equal(info["theta"], NO_GRAVITY_THETA)
    after = NO_GRAVITY_THETA + point_mass_theta(0.1)
    prev = info
    switched_at = None
    for _ in range(110):
        _, _, terminated, _, info = env.step(np.zeros(3))
        assert not terminated
        t_start = info["t"] - DT  # θ in info is the plant's θ during [t − dt, t)
        if t_start < 0.5 - 1e-9:
            np.testing.assert_array_equal(info["theta"], NO_GRAVITY_THETA)
        else:
            np.testing.assert_allclose(info["theta"], after, rtol=1e-15)
            if switched_at is None:
                switched_at = info["t"]
                # and that θ is what moved the plant during this period (gravity appears)
                q1, dq1 = rk4_period(
                    prev["q"], prev["dq"], np.zeros(3), after, DT, 5,
                    viscous=VISCOUS, coulomb=COULOMB, coulomb_velocity=COULOMB_VELOCITY,
                )  # fmt: skip
                np.testing.assert_allclose(info["dq"], dq1, rtol=1e-12, atol=1e-15)
                assert np.abs(info["dq"]).max() > 0
                np.testing.assert_array_equal(prev["dq"], 0.0)  # at rest before the switch
        prev = info
    assert switched_at == pytest.approx(0.505, abs=1e-9)  # first period starting at t ≥ 0.5 s


def test_initial_state_option() -> None:
    env = _env()
    q0, dq0 = np.array([0.3, -0.2, 0.9]), np.array([0.1, 0.0, -0.2])
    obs, info = env.reset(seed=0, options={"initial_state": {"q": q0, "dq": dq0}})
    np.testing.assert_array_equal(info["q"], q0)
    np.testing.assert_array_equal(info["dq"], dq0)
    _check_encoder(obs, q0)
    np.testing.assert_allclose(info["tracking_error"], q0 - FilteredSquareWave()(0.0)[0])
    _, info = env.reset(seed=0, options={"initial_state": {"q": q0}})
    np.testing.assert_array_equal(info["dq"], 0.0)  # q̇ from the reference (at rest)


def test_delay_option_delays_torque_by_whole_steps() -> None:
    env = _env()
    _, info0 = env.reset(seed=0, options={"delay": 2, "theta": NO_GRAVITY_THETA})
    actions = _actions(3, 6)
    q, dq = info0["q"], info0["dq"]
    for k, a in enumerate(actions):
        _, _, _, _, info = env.step(a)
        expected = np.zeros(3) if k < 2 else actions[k - 2]
        np.testing.assert_array_equal(info["tau"], expected)
        q, dq = rk4_period(
            q, dq, expected, NO_GRAVITY_THETA, DT, 5,
            viscous=VISCOUS, coulomb=COULOMB, coulomb_velocity=COULOMB_VELOCITY,
        )  # fmt: skip
        np.testing.assert_allclose(info["q"], q, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(info["dq"], dq, rtol=1e-13, atol=1e-15)
        if k < 2:
            np.testing.assert_array_equal(info["dq"], 0.0)  # nothing reached the motors yet
    # a fresh episode without the option has no delay again
    env.reset(seed=0)
    _, _, _, _, info = env.step(actions[0])
    np.testing.assert_array_equal(info["tau"], actions[0])


def test_disturbance_option_adds_to_dynamics() -> None:
    env = _env()
    d = np.array([0.01, -0.02, 0.03])
    _, info0 = env.reset(seed=0, options={"disturbance": d})
    tau = np.array([0.02, 0.05, -0.04])
    _, _, _, _, info = env.step(tau)
    np.testing.assert_array_equal(info["tau"], tau)  # the applied motor torque, without d
    q1, dq1 = rk4_period(
        info0["q"], info0["dq"], tau + d, info0["theta"], DT, 5,
        viscous=VISCOUS, coulomb=COULOMB, coulomb_velocity=COULOMB_VELOCITY,
    )  # fmt: skip
    np.testing.assert_allclose(info["q"], q1, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(info["dq"], dq1, rtol=1e-13, atol=1e-15)
    # ... and it made a difference
    env.reset(seed=0)
    _, _, _, _, plain = env.step(tau)
    assert np.abs(plain["dq"] - info["dq"]).min() > 1e-3


def test_setpoint_reference_option() -> None:
    env = _env()
    position = np.array([0.1, 0.2, 0.3])
    obs, info = env.reset(seed=0, options={"reference": {"kind": "setpoint", "position": position}})
    np.testing.assert_array_equal(obs[3:6], position)
    np.testing.assert_array_equal(obs[6:12], 0.0)
    np.testing.assert_array_equal(info["q"], position)  # starts on the reference
    obs, _, _, _, _ = env.step(np.zeros(3))
    np.testing.assert_array_equal(obs[3:6], position)
    # the next reset without the option is back to the default square wave
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[3:6], FilteredSquareWave()(0.0)[0])


_NON_PD = NOMINAL_THETA.copy()
_NON_PD[3] = -1e-3

BAD_OPTIONS = [
    ({"bogus": 1}, "bogus"),
    ({"theta": np.ones(7)}, "theta"),
    ({"theta": np.tile(NOMINAL_THETA, (2, 1))}, "theta"),
    ({"theta": _NON_PD}, "theta"),
    ({"payload": -0.1}, "payload"),
    ({"payload": "heavy"}, "payload"),
    ({"payload_schedule": [(0.5, 0.1), (0.2, 0.1)]}, "payload_schedule"),
    ({"payload_schedule": [(0.5, -0.1)]}, "payload_schedule"),
    ({"payload_schedule": [(-1.0, 0.1)]}, "payload_schedule"),
    ({"payload_schedule": 5}, "payload_schedule"),
    ({"delay": 9}, "delay"),  # max_delay = 8
    ({"delay": -1}, "delay"),
    ({"delay": 1.5}, "delay"),
    ({"initial_state": {"q": np.zeros(3), "bogus": 1}}, "initial_state"),
    ({"initial_state": {"q": np.zeros(2)}}, "initial_state"),
    ({"initial_state": [0.0, 0.0, 0.0]}, "initial_state"),
    ({"disturbance": np.zeros(2)}, "disturbance"),
    ({"disturbance": [0.0, np.nan, 0.0]}, "disturbance"),
    ({"encoder_noise": -1.0}, "encoder_noise"),
    ({"parameters": 5}, "parameters"),
]


@pytest.mark.parametrize(("options", "key"), BAD_OPTIONS, ids=[str(o) for o, _ in BAD_OPTIONS])
def test_bad_reset_option_raises_naming_key(options: dict, key: str) -> None:
    env = _env()
    with pytest.raises(ValueError, match=key):
        env.reset(seed=0, options=options)
    # the env is still usable afterwards
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["q"], FilteredSquareWave()(0.0)[0])


def test_bad_reference_type_raises_value_error_naming_key() -> None:
    env = _env()
    with pytest.raises(ValueError, match="reference"):
        env.reset(seed=0, options={"reference": 5})


@pytest.mark.parametrize("how", ["constructor", "reset_option"])
def test_parameters_payload_is_not_silently_dropped(how: str) -> None:
    params = PhantomParameters(payload=0.05)
    try:
        if how == "constructor":
            env = _env(parameters=params)
            _, info = env.reset(seed=0)
        else:
            _, info = _env().reset(seed=0, options={"parameters": params})
    except ValueError as err:  # rejecting the ambiguous input would be a fix too
        assert "payload" in str(err)
        return
    np.testing.assert_allclose(info["theta"], params.theta(), rtol=1e-13)


BAD_KWARGS = [
    ({"bogus": 1}, "bogus"),
    ({"dt": 0.0}, "dt"),
    ({"dt": -0.005}, "dt"),
    ({"viscous": (-1e-4, 5e-4, 5e-4)}, "viscous"),
    ({"coulomb": (0.01, 0.01)}, "coulomb"),
    ({"n_substeps": 0}, "n_substeps"),
    ({"duration": 0.0}, "duration"),
    ({"tau_max": (0.3, -0.3, 0.3)}, "tau_max"),
    ({"render_mode": "bogus"}, "render_mode"),
    ({"delay": 20}, "delay"),
    ({"payload": -1.0}, "payload"),
    ({"dt": True}, "dt"),  # a bool is an int to Python, not a period
    ({"n_substeps": "5"}, "n_substeps"),
    ({"max_speed": None}, "max_speed"),
    ({"parameters": 1}, "parameters"),
    ({"coulomb_velocity": float("nan")}, "coulomb_velocity"),
    ({"coulomb_velocity": 1e-310}, "coulomb_velocity"),  # 1 / width overflows to inf
]


@pytest.mark.parametrize(("kwargs", "key"), BAD_KWARGS, ids=[str(k) for k, _ in BAD_KWARGS])
def test_bad_constructor_kwargs_raise_naming_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ValueError, match=key):
        PhantomTrackingEnv(**kwargs)


def test_constructor_kwargs_take_effect() -> None:
    env = _env(dt=0.001, tau_max=(0.1, 0.2, 0.3), duration=0.01)
    np.testing.assert_allclose(env.action_space.high, [0.1, 0.2, 0.3])
    _, info0 = env.reset(seed=0)
    flags = []
    for _ in range(10):
        _, _, _, trunc, info = env.step(np.ones(3))
        flags.append(trunc)
    assert flags == [False] * 9 + [True]  # 10 ms at 1 ms
    assert info["t"] == pytest.approx(0.01, abs=1e-12)
    np.testing.assert_array_equal(info["tau"], [0.1, 0.2, 0.3])


# --------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------
def test_render_rgb_array_changes_with_pose() -> None:
    env = _env(render_mode="rgb_array")
    try:
        env.reset(seed=0, options={"initial_state": {"q": [0.0, 0.0, 0.5]}})
        a = env.render()
        env.reset(seed=0, options={"initial_state": {"q": [0.8, -0.6, 1.3]}})
        b = env.render()
    finally:
        env.close()
    assert isinstance(a, np.ndarray) and a.dtype == np.uint8
    assert a.ndim == 3 and a.shape[2] == 3 and a.shape[0] > 50 and a.shape[1] > 50
    assert a.shape == b.shape
    assert np.mean(np.any(a != b, axis=-1)) > 1e-3  # more than a few pixels differ
    assert math.isfinite(float(a.mean())) and 0 < a.mean() < 255
