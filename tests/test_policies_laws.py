"""The control laws on their own: backward difference + CAC, projection, PD, computed torque."""

from __future__ import annotations

import numpy as np
from test_policies_interface import observation_sequences

from phantom_mmac.envs.dynamics import (
    NOMINAL_THETA,
    coriolis_matrix,
    gravity,
    mass_matrix,
    regressor,
)
from phantom_mmac.envs.observation import make_observation
from phantom_mmac.policies import make_policy, presets
from phantom_mmac.policies.observer import HighGainObserver

DT = 0.005


def linear_motion(steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Encoder angles moving at a constant velocity off a smooth reference: ``(obs, v)``."""
    k = np.arange(steps)[:, None]
    v = np.array([0.2, -0.1, 0.3])
    t = k * DT
    q_des = np.array([0.0, 0.0, 0.5]) + 0.3 * np.sin(t)
    dq_des = 0.3 * np.cos(t) * np.ones(3)
    ddq_des = -0.3 * np.sin(t) * np.ones(3)
    q = np.array([0.05, -0.02, 0.53]) + v * t
    return make_observation(q, q_des, dq_des, ddq_des), v


def test_backward_difference_cac_matches_the_law_step_by_step():
    """τ_k = Y(q, q̇_r, q̇_d, q̈_d) θ̂_k − K_P e1 − K_D e2 and θ̂_{k+1} = Proj(θ̂_k − dt Γ Yᵀ S),
    recomputed by hand with full (non-diagonal) gains, on a motion whose backward difference is
    exactly its velocity (from the second step on; the first step uses q̇_d)."""
    obs, v = linear_motion(6)
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    kp = a @ a.T + np.eye(3)
    kd = 0.5 * (a + a.T) @ (a + a.T) + 0.1 * np.eye(3)
    g = rng.normal(size=(8, 8))
    gamma = 1e-2 * (g @ g.T + np.eye(8))
    theta_hat = 0.5 * NOMINAL_THETA
    bounds = np.array(presets.THETA_BOUND)
    policy = make_policy("cac", kp=kp, kd=kd, gamma=gamma, theta0=theta_hat, lambda0=3.0)
    for k in range(len(obs)):
        q, q_des, dq_des, ddq_des = obs[k, :3], obs[k, 3:6], obs[k, 6:9], obs[k, 9:]
        dq = dq_des if k == 0 else v
        action, _ = policy.predict(obs[k])
        np.testing.assert_allclose(policy.diagnostics()["dq_hat"][0], dq, rtol=1e-9)
        e1, e2 = q - q_des, dq - dq_des
        lam = 3.0 / (1.0 + np.linalg.norm(e1))
        s = e2 + lam * e1
        y = regressor(q, dq_des - lam * e1, dq_des, ddq_des)
        expected = y @ theta_hat - kp @ e1 - kd @ e2
        np.testing.assert_allclose(action, expected, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(policy.diagnostics()["theta_hat"][0], theta_hat, rtol=1e-12)
        theta_hat = np.clip(theta_hat - DT * gamma @ (y.T @ s), -bounds, bounds)
        np.testing.assert_allclose(policy.law.theta_hat[0], theta_hat, rtol=1e-9, atol=1e-18)


def test_cac_torque_is_linear_in_theta_hat():
    """Two CACs that differ only in θ̂(0) differ in their first torque by exactly Y Δθ."""
    obs, _ = linear_motion(1)
    theta_a, theta_b = 0.3 * NOMINAL_THETA, -0.7 * NOMINAL_THETA
    tau_a, _ = make_policy("cac", theta0=theta_a).predict(obs[0])
    tau_b, _ = make_policy("cac", theta0=theta_b).predict(obs[0])
    q, q_des, dq_des, ddq_des = obs[0, :3], obs[0, 3:6], obs[0, 6:9], obs[0, 9:]
    lam = presets.LAMBDA0 / (1.0 + np.linalg.norm(q - q_des))
    y = regressor(q, dq_des - lam * (q - q_des), dq_des, ddq_des)
    np.testing.assert_allclose(tau_a - tau_b, y @ (theta_a - theta_b), rtol=1e-10, atol=1e-16)


def test_cac_with_zero_theta_hat_is_pd():
    """With θ̂ = 0 CAC is exactly PD (the first step, before any adaptation)."""
    obs = observation_sequences(3, 1, seed=5)[0]
    tau_cac, _ = make_policy("cac").predict(obs)
    tau_pd, _ = make_policy("pd").predict(obs)
    np.testing.assert_array_equal(tau_cac, tau_pd)
    e1 = obs[:, :3] - obs[:, 3:6]  # first step: q̇̂ = q̇_d, so e2 = 0
    np.testing.assert_allclose(tau_pd, -e1 @ np.array(presets.KP).T, rtol=1e-14)


def test_projection_keeps_theta_hat_inside_the_bounds():
    """A huge Γ drives θ̂ onto the box; it must never leave it, and must reach it."""
    obs = observation_sequences(6, 300, seed=6)
    bounds = 0.2 * np.array(presets.THETA_BOUND)
    policy = make_policy("cac", gamma=1e4, theta_bounds=bounds)
    reached = np.zeros(8, dtype=bool)
    for k in range(obs.shape[0]):
        action, _ = policy.predict(obs[k])
        theta_hat = policy.law.theta_hat
        assert np.all(np.abs(theta_hat) <= bounds)
        assert np.all(np.isfinite(action))
        reached |= np.any(np.abs(theta_hat) == bounds, axis=0)
    assert reached.all(), f"every parameter should hit its bound with Γ = 1e4, got {reached}"


def test_computed_torque_is_the_inverse_dynamics_of_the_outer_loop():
    obs = observation_sequences(4, 3, seed=7)
    theta = 1.3 * NOMINAL_THETA
    kp, kd = np.diag([400.0, 500.0, 600.0]), np.diag([40.0, 45.0, 50.0])
    policy = make_policy("computed_torque", theta=theta, kp=kp, kd=kd)
    q_prev = None
    for k in range(obs.shape[0]):
        action, _ = policy.predict(obs[k])
        q, q_des, dq_des, ddq_des = obs[k, :, :3], obs[k, :, 3:6], obs[k, :, 6:9], obs[k, :, 9:]
        dq = dq_des if q_prev is None else (q - q_prev) / DT
        a = ddq_des - (q - q_des) @ kp.T - (dq - dq_des) @ kd.T
        m, c, g = mass_matrix(q, theta), coriolis_matrix(q, dq, theta), gravity(q, theta)
        expected = np.einsum("nij,nj->ni", m, a) + np.einsum("nij,nj->ni", c, dq) + g
        np.testing.assert_allclose(action, expected, rtol=1e-9, atol=1e-14)
        q_prev = q


def test_ofb_variants_use_the_high_gain_observer():
    """cac_ofb's velocity is the paper's observer (3) with ε = 0.05, H1 = 15, H2 = 5."""
    obs = observation_sequences(2, 50, seed=8)
    policy = make_policy("cac_ofb")
    observer = HighGainObserver(DT, h1=15.0, h2=5.0, epsilon=0.05)
    observer.reset(2)
    for k in range(obs.shape[0]):
        policy.predict(obs[k])
        _, dq_hat = observer.update(obs[k, :, :3], obs[k, :, 3:6], obs[k, :, 6:9])
        np.testing.assert_allclose(policy.diagnostics()["dq_hat"], dq_hat, rtol=1e-12)
    np.testing.assert_array_equal(
        np.diagonal(policy.law.gamma.matrix), np.diagonal(presets.GAMMA_OUTPUT_FEEDBACK)
    )
