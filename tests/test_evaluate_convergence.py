"""The metrics of claims 8 and 9: parameter energy ½θ̃ᵀΓ⁻¹θ̃, convergence times, the window
after an event, and the Γ the runner records, on traces whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_evaluate_metrics import DT, make_trace

from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.evaluate.metrics import (
    CONVERGENCE_FRACTION,
    EVENT_WINDOW,
    GRAVITY_PARAMETERS,
    convergence_time,
    episode_metrics,
    parameter_energy,
)
from phantom_mmac.evaluate.runner import adaptation_gain
from phantom_mmac.policies import make_policy, presets

GAMMA = np.diag(np.arange(1.0, 9.0))  # distinct entries: a wrong index or inverse shows


def _decaying(tau_s: float, steps: int = 400, n: int = 1) -> dict[str, np.ndarray]:
    """θ̂ = θ (1 − exp(−t/τ)): θ̃ = −θ exp(−t/τ), so ½θ̃ᵀΓ⁻¹θ̃ ∝ exp(−2t/τ)."""
    tr = make_trace(n=n, steps=steps)
    decay = np.exp(-tr["t"] / tau_s)[None, :, None]
    tr["theta_hat"] = tr["theta"] * (1 - decay)
    tr["gamma"] = GAMMA
    return tr


def test_parameter_energy_is_the_weighted_square_norm():
    rng = np.random.default_rng(0)
    theta, theta_hat = rng.normal(size=(2, 5, 8)), rng.normal(size=(2, 5, 8))
    a = rng.normal(size=(8, 8))
    gamma = a @ a.T + 8 * np.eye(8)  # symmetric positive definite, not diagonal
    err = theta_hat - theta
    expected = 0.5 * np.einsum("ntp,ntp->nt", err, np.linalg.solve(gamma, err[..., None])[..., 0])
    np.testing.assert_allclose(parameter_energy(theta_hat, theta, gamma), expected, rtol=1e-12)
    # the gravity part is the same form with every other error set to zero
    only = np.zeros_like(err)
    only[..., list(GRAVITY_PARAMETERS)] = err[..., list(GRAVITY_PARAMETERS)]
    np.testing.assert_allclose(
        parameter_energy(theta_hat, theta, gamma, GRAVITY_PARAMETERS),
        parameter_energy(theta + only, theta, gamma),
        rtol=1e-12,
    )
    diag = parameter_energy(theta_hat, theta, GAMMA)
    np.testing.assert_allclose(diag, 0.5 * np.sum(err**2 / np.arange(1.0, 9.0), -1), rtol=1e-12)


def test_parameter_energy_without_a_gain_is_nan():
    theta = np.zeros((1, 3, 8))
    assert np.isnan(parameter_energy(theta, theta, np.full((8, 8), np.nan))).all()


def test_convergence_time_of_an_exponential_decay():
    # energy ∝ exp(−2t/τ) falls below 10 % of its first sample (t0 = dt) at t0 + τ ln(10)/2:
    # the metric is the first sample at or after that instant
    tau_s = 0.3
    out = episode_metrics(_decaying(tau_s), period=None)
    crossing = DT + tau_s * math.log(1 / CONVERGENCE_FRACTION) / 2
    expected = math.ceil(round(crossing / DT, 9)) * DT
    assert out["theta_convergence_time"][0] == pytest.approx(expected, abs=1e-12)
    assert out["gravity_convergence_time"][0] == pytest.approx(expected, abs=1e-12)
    assert out["theta_converged"][0] == out["gravity_converged"][0] == 1.0


def test_convergence_never_reached_is_censored_at_the_last_valid_sample():
    tr = _decaying(tau_s=100.0)  # 2 s of a 100 s decay: 96 % of the energy is left
    out = episode_metrics(tr, period=None)
    assert out["theta_convergence_time"][0] == pytest.approx(tr["t"][-1])
    assert out["theta_converged"][0] == 0.0
    tr["valid"][0, 150:] = False  # a divergence at step 150: censored there
    out = episode_metrics(tr, period=None)
    assert out["theta_convergence_time"][0] == pytest.approx(tr["t"][149])


def test_gravity_converges_alone_when_only_theta7_theta8_are_learned():
    tr = make_trace(steps=400)
    tr["gamma"] = GAMMA
    tr["theta_hat"] = np.zeros_like(tr["theta"])
    tr["theta_hat"][0, 200:, 6:] = NOMINAL_THETA[6:]  # gravity exact from step 200 on
    out = episode_metrics(tr, period=None)
    assert out["gravity_convergence_time"][0] == pytest.approx(tr["t"][200])
    # the other six errors stay: the whole energy drops only by the gravity share
    share = parameter_energy(tr["theta_hat"][:, :1], tr["theta"][:, :1], GAMMA, (6, 7))[0, 0]
    total = parameter_energy(tr["theta_hat"][:, :1], tr["theta"][:, :1], GAMMA)[0, 0]
    converged = (total - share) <= CONVERGENCE_FRACTION * total
    assert out["theta_converged"][0] == float(converged)


def test_convergence_time_is_nan_without_an_estimate():
    out = episode_metrics(make_trace(), period=None)  # θ̂ NaN and no Γ: PD, computed torque
    for name in ("theta_convergence_time", "gravity_convergence_time", "theta_error_after_event"):
        assert np.isnan(out[name]).all(), name
    assert out["theta_converged"][0] == 0.0


def test_convergence_time_function_per_episode():
    t = np.arange(1, 6) * DT
    energy = np.array([[1.0, 0.5, 0.1, 0.2, 0.05], [2.0, 2.0, 2.0, 2.0, 2.0]])
    time, reached = convergence_time(energy, np.ones((2, 5), dtype=bool), t)
    np.testing.assert_allclose(time, [t[2], t[4]])  # 0.1 ≤ 0.1·1 at the third sample
    np.testing.assert_array_equal(reached, [1.0, 0.0])


def test_after_event_window_covers_the_event_window_only():
    steps = 1600  # 8 s
    tr = make_trace(steps=steps)
    t = tr["t"]
    inside = (t > 2.0 + 1e-12) & (t <= 2.0 + EVENT_WINDOW + 1e-12)
    e = np.array([0.01, -0.02, 0.03])
    tr["error"][0, inside] = e
    tr["error"][0, ~inside] = 1.0  # outside the window: must not count
    tr["tau"][0, inside] = 0.1
    tr["gamma"] = GAMMA
    tr["theta_hat"] = tr["theta"].copy()
    tr["theta_hat"][0, inside, 0] += 2.0  # θ̃1 = 2 inside: ½·4/Γ11 = 2 J
    out = episode_metrics(tr, period=None, event_time=2.0)
    assert inside.sum() == round(EVENT_WINDOW / DT)
    np.testing.assert_allclose(out["rms_error_after_event"][0], np.abs(e), rtol=1e-12)
    assert out["rms_error_norm_after_event"][0] == pytest.approx(np.linalg.norm(e), rel=1e-12)
    assert out["effort_after_event"][0] == pytest.approx(3 * 0.01 * EVENT_WINDOW, rel=1e-9)
    assert out["theta_error_after_event"][0] == pytest.approx(0.5 * 4 / GAMMA[0, 0], rel=1e-12)


def test_after_event_metrics_are_nan_without_an_event_or_past_the_end():
    tr = make_trace(steps=400)
    for event in (None, 5.0):  # the episode is 2 s long: nothing after 5 s
        out = episode_metrics(tr, period=None, event_time=event)
        for name in ("rms_error_after_event", "rms_error_norm_after_event", "effort_after_event"):
            assert np.isnan(out[name]).all(), (event, name)


def test_the_runner_records_the_policys_own_gain():
    np.testing.assert_array_equal(
        adaptation_gain(make_policy("cac")), presets.GAMMA_STATE_FEEDBACK
    )
    np.testing.assert_array_equal(
        adaptation_gain(make_policy("mm_instant_ofb")), presets.GAMMA_OUTPUT_FEEDBACK
    )
    tenth = presets.GAMMA_STATE_FEEDBACK[0, 0] / 10
    np.testing.assert_allclose(
        adaptation_gain(make_policy("mm_instant", gamma=tenth)), tenth * np.eye(8), rtol=1e-15
    )
    assert np.isnan(adaptation_gain(make_policy("pd"))).all()
