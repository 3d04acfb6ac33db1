"""Supervisors: the regression and its gate, ΔW, the dwell time, Alg. 1's ring, Alg. 2's resets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_policies_interface import observation_sequences

from phantom_mmac.envs.dynamics import NOMINAL_THETA, regressor
from phantom_mmac.envs.integrator import rk4_period
from phantom_mmac.envs.observation import make_observation
from phantom_mmac.policies import make_policy, presets
from phantom_mmac.policies.base import tracking_signals
from phantom_mmac.policies.candidates import CandidateList
from phantom_mmac.policies.regression import regression_step
from phantom_mmac.policies.switching import MomentumPrediction

DT = 0.005
SCALE = np.array(presets.THETA_BOUND)


def test_regression_recovers_theta_from_exact_data_and_forgets():
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(2, 8)) * SCALE
    xi, beta = np.zeros((2, 8, 8)), np.zeros((2, 8))
    valid = np.ones(2, dtype=bool)
    for _ in range(40):
        y = rng.normal(size=(2, 3, 8))
        tau = np.einsum("nij,nj->ni", y, theta)
        theta_ls, ok = regression_step(xi, beta, y, tau, valid, DT, 0.0, SCALE, 1e-5, 1e-9)
    assert ok.all()
    np.testing.assert_allclose(theta_ls, theta, rtol=1e-9, atol=1e-12)
    # Forgetting f: with no new data (Y = 0) both integrals decay by e^{-f dt} per step.
    before, beta_before = xi.copy(), beta.copy()
    regression_step(xi, beta, np.zeros((2, 3, 8)), np.zeros((2, 3)), valid, DT, 2.0, SCALE, 0.1, 0)
    np.testing.assert_allclose(xi, before * math.exp(-2.0 * DT), rtol=1e-14)
    np.testing.assert_allclose(beta, beta_before * math.exp(-2.0 * DT), rtol=1e-14)
    # Envs marked not valid (an episode's first step) keep their integrals.
    frozen = xi.copy()
    regression_step(xi, beta, y, tau, np.zeros(2, bool), DT, 0.0, SCALE, 1e-5, 0.0)
    np.testing.assert_array_equal(xi, frozen)


def test_regression_lanes_equal_env_by_env_and_numpy():
    """37 envs (two full lanes blocks and a partial one), gates passing and failing: each env's
    ξ, β, θ_LS and verdict are bit-identical to its own one-env call, whatever its lane, and
    agree with NumPy (eigenvalues for the gate, a dense solve for θ_LS)."""
    rng = np.random.default_rng(5)
    n, threshold, floor = 37, 2e-2, 1e-9
    xi = np.zeros((n, 8, 8))
    beta = np.zeros((n, 8))
    for _ in range(12):
        y = rng.normal(size=(n, 3, 8)) / SCALE * (rng.uniform(size=(n, 1, 8)) < 0.9)
        tau = rng.normal(size=(n, 3))
        valid = rng.uniform(size=n) < 0.8
        single = [
            regression_step(xi[i : i + 1].copy(), beta[i : i + 1].copy(), y[i : i + 1],
                            tau[i : i + 1], valid[i : i + 1], DT, 0.5, SCALE, threshold, floor)
            for i in range(n)
        ]  # fmt: skip
        theta, ok = regression_step(xi, beta, y, tau, valid, DT, 0.5, SCALE, threshold, floor)
        np.testing.assert_array_equal(theta, np.concatenate([t for t, _ in single]))
        np.testing.assert_array_equal(ok, np.concatenate([o for _, o in single]))
    xi_s = xi * SCALE[:, None] * SCALE[None, :]
    trace = np.trace(xi_s, axis1=1, axis2=2)
    gate = np.linalg.eigvalsh(xi_s)[:, 0] > np.maximum(threshold * trace, floor)
    assert 0 < gate.sum() < n  # both outcomes are exercised
    np.testing.assert_array_equal(ok, gate)
    expected = np.linalg.solve(xi[ok], beta[ok][..., None])[..., 0]
    np.testing.assert_allclose(theta[ok] / SCALE, expected / SCALE, rtol=0, atol=1e-8)
    assert np.isnan(theta[~ok]).all()


def test_gate_is_exact_on_known_eigenvalues():
    """The gate passes iff λ_min(B ξ B) > max(threshold · trace, floor): checked just above and
    just below both limits on a matrix with prescribed eigenvalues."""
    q, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(8, 8)))
    eig = np.array([2e-3, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0])  # trace 7.102
    xi_s = q @ np.diag(eig) @ q.T
    xi = (xi_s / SCALE[:, None] / SCALE[None, :])[None]

    def gate(threshold: float, floor: float) -> bool:
        _, ok = regression_step(
            xi.copy(), np.ones((1, 8)), np.zeros((1, 3, 8)), np.zeros((1, 3)),
            np.zeros(1, bool), DT, 0.0, SCALE, threshold, floor,
        )  # fmt: skip
        return bool(ok[0])

    ratio = eig[0] / eig.sum()
    assert gate(ratio * (1 - 1e-6), 0.0) and not gate(ratio * (1 + 1e-6), 0.0)
    assert gate(1e-9, eig[0] * (1 - 1e-6)) and not gate(1e-9, eig[0] * (1 + 1e-6))


@pytest.mark.parametrize("threshold", [1e-5, 1e-12])
def test_singular_xi_never_resets_and_never_gives_nan(threshold):
    """The robot at rest on a constant reference: Y has rank ≤ 2 (gravity only), ξ is singular.
    Even with a tiny gate threshold and no floor, θ_LS is never formed and θ̂ never reset."""
    at_rest = make_observation([0.0, 0.1, 0.6], [0.0, 0.1, 0.6], np.zeros(3), np.zeros(3))
    obs = np.tile(at_rest, (3, 1))
    for name in ("mm_instant", "mm_instant_ofb"):
        for model in ("paper", "momentum"):
            policy = make_policy(
                name,
                gate="identified",
                excitation_threshold=threshold,
                excitation_floor=0.0,
                prediction_model=model,
            )
            for _ in range(400):
                action, _ = policy.predict(obs)
                assert np.all(np.isfinite(action))
            diag = policy.diagnostics()
            assert np.all(np.isnan(diag["theta_ls"])) and np.all(np.isnan(diag["delta_w"]))
            assert np.all(diag["switch_count"] == 0) and np.all(diag["active_candidate"] == -1)
            assert np.all(np.isfinite(diag["theta_hat"]))
    # Ill-conditioned, not singular: one direction 1e-12 of the others never passes 1e-5.
    xi = np.diag(np.r_[np.ones(7), 1e-12])[None] / SCALE[:, None] / SCALE[None, :]
    theta, ok = regression_step(
        xi, np.ones((1, 8)), np.zeros((1, 3, 8)), np.zeros((1, 3)), np.zeros(1, bool),
        DT, 0.0, SCALE, 1e-5, 0.0,
    )  # fmt: skip
    assert not ok[0] and np.all(np.isnan(theta))


@pytest.mark.parametrize("diagonal", [True, False])
def test_delta_w_equals_brute_force_on_a_small_list(diagonal):
    """At every step with θ_LS, ΔW = min_i ½(θ_i − θ_LS)ᵀΓ⁻¹(θ_i − θ_LS) − ½(θ̂ − θ_LS)ᵀΓ⁻¹(θ̂ −
    θ_LS) over the 7 candidates, and a reset puts θ̂ on the minimiser."""
    rng = np.random.default_rng(2)
    thetas = NOMINAL_THETA * rng.uniform(0.0, 2.0, size=(7, 8))
    if diagonal:
        gamma = np.diag(rng.uniform(0.2, 1.0, 8))
    else:
        g = rng.normal(size=(8, 8))
        gamma = 0.1 * (g @ g.T) + 0.1 * np.eye(8)
    gamma_inv = np.linalg.inv(gamma)
    policy = make_policy(
        "mm_instant", candidates=CandidateList(thetas), gamma=gamma, gate="wellposed"
    )
    obs = observation_sequences(3, 200, seed=3)
    checked = resets = 0
    for k in range(obs.shape[0]):
        theta_hat = policy.law.theta_hat.copy()  # θ̂ before this step's reset
        policy.predict(obs[k])
        diag = policy.diagnostics()
        for i in np.flatnonzero(np.isfinite(diag["theta_ls"][:, 0])):
            ls = diag["theta_ls"][i]
            d = thetas - ls
            w = 0.5 * np.einsum("ki,ij,kj->k", d, gamma_inv, d)
            w0 = 0.5 * (theta_hat[i] - ls) @ gamma_inv @ (theta_hat[i] - ls)
            np.testing.assert_allclose(diag["delta_w"][i], w.min() - w0, rtol=1e-9, atol=1e-15)
            checked += 1
            if w.min() < w0:
                np.testing.assert_array_equal(diag["theta_hat"][i], thetas[np.argmin(w)])
                resets += 1
            else:
                np.testing.assert_array_equal(diag["theta_hat"][i], theta_hat[i])
    assert checked > 100 and resets > 5


def test_prerouted_dwell_is_respected_exactly():
    """t_d = 12 ms at 5 ms steps: a controller is tested 3 steps (15 ms) after it came in, so
    switch times are ≥ 15 ms apart, and that gap occurs (Alg. 1 here fails almost always)."""
    policy = make_policy("mm_prerouted", dwell=0.012)
    obs = observation_sequences(2, 400, seed=4)
    for k in range(obs.shape[0]):
        policy.predict(obs[k])
    for i in range(2):
        times = np.array(policy.switch_times(i))
        assert len(times) > 20 and times[0] >= 0.015 - 1e-12
        gaps = np.diff(times)
        assert gaps.min() >= 0.012 and gaps.min() == pytest.approx(0.015, abs=1e-12)
        assert np.allclose(gaps / DT, np.round(gaps / DT), atol=1e-9)  # whole steps


@pytest.mark.parametrize("dwell, min_gap", [(0.0, DT), (0.05, 0.05)])
def test_instantaneous_dwell_is_respected_exactly(dwell, min_gap):
    """Resets (hence switches) of Alg. 2 are at least t_d apart; t_d = 0 allows one every step
    (the random motions make θ_LS wander over the paper's grid, so switches are frequent)."""
    policy = make_policy("mm_instant", dwell=dwell, gate="wellposed")
    obs = observation_sequences(2, 400, seed=5)
    for k in range(obs.shape[0]):
        policy.predict(obs[k])
    for i in range(2):
        times = np.array(policy.switch_times(i))
        assert len(times) >= 5
        assert times[0] >= dwell - 1e-12
        assert np.diff(times).min() == pytest.approx(min_gap, abs=1e-12)
    assert policy.diagnostics()["switch_count"].tolist() == [
        len(policy.switch_times(i)) for i in range(2)
    ]


def test_instantaneous_counts_only_changes_of_candidate():
    """With one candidate every reset goes to index 0: reset again and again, switched once."""
    policy = make_policy(
        "mm_instant", candidates=NOMINAL_THETA[None], gamma=5.0, gate="wellposed"
    )
    obs = observation_sequences(1, 300, seed=6)
    policy.predict(obs[0])
    resets = 0
    for k in range(1, obs.shape[0]):
        before = policy.law.theta_hat[0].copy()
        policy.predict(obs[k])
        used = policy.diagnostics()["theta_hat"][0]
        resets += bool(np.array_equal(used, NOMINAL_THETA) and not np.array_equal(before, used))
    assert resets > 3
    assert policy.diagnostics()["switch_count"][0] == 1 and len(policy.switch_times(0)) == 1
    assert policy.diagnostics()["active_candidate"][0] == 0


def _diverging_obs(steps: int, rate: float) -> np.ndarray:
    """A tracking error growing (rate > 0) or shrinking (rate < 0) steadily on every joint."""
    k = np.arange(steps)[:, None]
    q_des = np.array([0.0, 0.1, 0.6]) + 0 * k
    q = q_des + 0.02 * np.exp(rate * k * DT)
    return make_observation(q, q_des, np.zeros_like(q), np.zeros_like(q))


def test_prerouted_ring_order_and_fixed_candidates():
    """A growing error fails V̇ ≤ 0 at every window: CAC → θ_1 → θ_2 → CAC → …, one per step
    (t_d = 0); a candidate in the loop uses its fixed θ_i and CAC's θ̂ is frozen meanwhile."""
    thetas = np.stack([NOMINAL_THETA, 2.0 * NOMINAL_THETA])
    policy = make_policy("mm_prerouted", candidates=thetas, dwell=0.0)
    obs = _diverging_obs(10, rate=5.0)
    active, used, frozen = [], [], []
    for k in range(10):
        before = policy.law.theta_hat.copy() if k else np.zeros((1, 8))
        policy.predict(obs[k])
        diag = policy.diagnostics()
        active.append(int(diag["active_candidate"][0]))
        used.append(diag["theta_hat"][0])
        frozen.append(np.array_equal(before, policy.law.theta_hat))
    # Step 0 opens the first window; from step 1 on each window of one step fails.
    assert active == [-1, 0, 1, -1, 0, 1, -1, 0, 1, -1]
    for a, u, f in zip(active, used, frozen, strict=True):
        if a >= 0:
            np.testing.assert_array_equal(u, thetas[a])
            assert f
    assert policy.diagnostics()["switch_count"][0] == 9
    np.testing.assert_allclose(policy.switch_times(0), DT * np.arange(1, 10), atol=1e-12)
    # A shrinking error passes (V decreases) and CAC stays.
    calm = make_policy("mm_prerouted", candidates=thetas, dwell=0.0)
    for row in _diverging_obs(50, rate=-5.0):
        calm.predict(row)
    assert calm.diagnostics()["switch_count"][0] == 0


def test_prerouted_decay_rate_and_slack_tighten_and_loosen_the_test():
    """V(t) − V(t0) ≤ −c∫‖e‖²dt + k_f (t − t0): a large k_f passes a growing error, a large
    decay rate c fails a shrinking one."""
    thetas = np.stack([NOMINAL_THETA])
    loose = make_policy("mm_prerouted", candidates=thetas, dwell=0.0, k_f=1.0)
    for row in _diverging_obs(20, rate=5.0):
        loose.predict(row)
    assert loose.diagnostics()["switch_count"][0] == 0
    strict = make_policy("mm_prerouted", candidates=thetas, dwell=0.0, decay_rate=100.0)
    for row in _diverging_obs(20, rate=-5.0):
        strict.predict(row)
    assert strict.diagnostics()["switch_count"][0] == 19


def test_momentum_model_holds_on_the_exact_plant():
    """The filtered momentum rows satisfy Y_f θ = τ_f on a frictionless plant driven by a
    zero-order-hold torque, given the true sampled q, q̇ (relative residual < 0.5 %, from the
    discretization); a 20 % wrong θ misses by far more."""
    model = MomentumPrediction(20.0, DT)
    model.allocate(2)
    q = np.array([[0.0, 0.0, 0.5], [0.1, -0.2, 0.7]])
    dq = np.zeros((2, 3))
    tau = np.zeros((2, 3))
    has_prev = np.zeros(2, dtype=bool)
    zero = np.zeros((2, 3))
    rel, rel_wrong = [], []
    for k in range(600):
        sig = tracking_signals(q, dq, q, dq, dq, 2.0, np.full(2, k), with_regressor=False)
        y_f, tau_f = model.rows(sig, tau, has_prev)
        if k >= 100:  # past the filter's start (5 time constants)
            norm = np.linalg.norm(tau_f, axis=1)
            rel.append(np.linalg.norm(y_f @ NOMINAL_THETA - tau_f, axis=1) / norm)
            rel_wrong.append(np.linalg.norm(y_f @ (1.2 * NOMINAL_THETA) - tau_f, axis=1) / norm)
        t = k * DT
        phase = np.array([[0.0, 1.0, 2.0], [2.0, 1.0, 0.0]])
        tau = regressor(q, zero, zero, zero) @ NOMINAL_THETA + 0.03 * np.sin(
            np.array([3.0, 5.0, 7.0]) * t + phase
        )
        q, dq = rk4_period(q, dq, tau, NOMINAL_THETA, DT, 5)
        has_prev[:] = True
    assert np.max(rel) < 5e-3
    assert np.min(rel_wrong) > 10 * np.max(rel)


def test_fused_step_on_all_cores_equals_the_serial_one():
    """From 256 envs on, Alg. 2's fused step runs in parallel chunks; every env's numbers are
    those of the same env in a small (serial) batch, bit for bit, switches included."""
    from phantom_mmac.envs.integrator import PARALLEL_MIN_BATCH

    n = PARALLEL_MIN_BATCH + 8
    obs = observation_sequences(n, 260, seed=8)
    big = make_policy("mm_instant", gate="wellposed")
    small = make_policy("mm_instant", gate="wellposed")
    rows = np.array([0, 1, n // 2, n - 1])
    for k in range(obs.shape[0]):
        a_big, _ = big.predict(obs[k])
        a_small, _ = small.predict(obs[k, rows])
        np.testing.assert_array_equal(a_big[rows], a_small)
    d_big, d_small = big.diagnostics(), small.diagnostics()
    for key, value in d_small.items():
        np.testing.assert_array_equal(d_big[key][rows], value, err_msg=key)
    assert d_small["switch_count"].sum() > 10
    assert [big.switch_times(int(i)) for i in rows] == [small.switch_times(i) for i in range(4)]


@pytest.mark.parametrize("name", ["mm_instant", "mm_prerouted_ofb", "cac"])
def test_prepare_then_act_is_predict(name):
    """The two-phase step (for an external decider) gives exactly predict's torques."""
    obs = observation_sequences(3, 300, seed=9)
    overrides = {} if name == "cac" else {"dwell": 0.0}
    one, two = make_policy(name, **overrides), make_policy(name, **overrides)
    for k in range(obs.shape[0]):
        a1, _ = one.predict(obs[k], episode_start=k == 150)
        two.prepare(obs[k], episode_start=k == 150)
        assert two.signals is not None and two.signals.q.shape == (3, 3)
        a2 = two.act()
        np.testing.assert_array_equal(a1, a2)
    with pytest.raises(RuntimeError, match="prepare"):
        two.act()
    single = make_policy(name)
    single.prepare(obs[0, 0])
    assert single.act().shape == (3,)


def test_external_decisions_reset_only_on_request():
    """automatic=False: the regression runs (θ_LS, ΔW as in automatic mode) but θ̂ follows CAC
    until a reset is requested; a request is carried out only where θ_LS is available."""
    obs = observation_sequences(2, 300, seed=10)
    auto = make_policy("mm_instant", gate="wellposed")
    ext = make_policy("mm_instant", gate="wellposed")
    ext.supervisor.automatic = False
    cac = make_policy("cac")
    requested = 0
    for k in range(obs.shape[0]):
        auto.predict(obs[k])
        ext.prepare(obs[k])
        sup = ext.supervisor
        if k < 200:
            np.testing.assert_array_equal(ext.act(), cac.predict(obs[k])[0])
            if k == 0:  # θ_LS is not available yet: a request is dropped
                sup.request_reset(np.array([0]), np.array([5]))
            continue
        theta, index, dw = sup.ranked_candidates(3, ext.law.theta_hat)
        rows = np.flatnonzero(sup.available)
        np.testing.assert_array_equal(index[rows, 0], sup._best_index[rows])
        sup.request_reset(rows, index[rows, 1])  # the second best, always
        requested += rows.size
        ext.act()
        np.testing.assert_array_equal(ext.law.theta_in_loop()[rows], theta[rows, 1])
    assert requested > 50
    assert ext.diagnostics()["switch_count"].sum() > 0
    assert np.isfinite(auto.diagnostics()["theta_ls"]).all()
