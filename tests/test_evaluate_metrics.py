"""episode_metrics and aggregate on hand-made traces whose answers are known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from phantom_mmac.envs.dynamics import NOMINAL_THETA, gravity
from phantom_mmac.evaluate import metrics
from phantom_mmac.evaluate.metrics import METRICS, aggregate, episode_metrics

DT = 0.005
TAU_MAX = np.array([0.38, 0.32, 0.32])


def make_trace(n: int = 1, steps: int = 400, **arrays: np.ndarray) -> dict[str, np.ndarray]:
    """A trace batch in the format of metrics.py: zeros, nominal θ, no θ̂, all valid."""
    tr = {
        "t": np.arange(1, steps + 1) * DT,
        "error": np.zeros((n, steps, 3)),
        "q": np.zeros((n, steps, 3)),
        "q_start": np.zeros((n, 3)),
        "q_des": np.zeros((n, steps, 3)),
        "tau": np.zeros((n, steps, 3)),
        "theta": np.broadcast_to(NOMINAL_THETA, (n, steps, 8)).copy(),
        "theta_hat": np.full((n, steps, 8), np.nan),
        "active_candidate": np.full((n, steps), -1, dtype=np.int64),
        "switch_count": np.zeros((n, steps), dtype=np.int64),
        "valid": np.ones((n, steps), dtype=bool),
        "tau_max": TAU_MAX.copy(),
    }
    for key, value in arrays.items():
        tr[key] = np.asarray(value)
    return tr


def test_every_documented_metric_is_returned_with_its_shape():
    out = episode_metrics(make_trace(n=2), period=1.0)
    assert set(out) == set(METRICS)
    for name, (per_joint, _, _) in METRICS.items():
        assert out[name].shape == ((2, 3) if per_joint else (2,)), name


def test_constant_error_gives_rms_equal_to_peak():
    e = np.array([0.01, -0.02, 0.03])
    tr = make_trace(error=np.broadcast_to(e, (1, 400, 3)).copy())
    out = episode_metrics(tr, period=0.5)
    np.testing.assert_allclose(out["rms_error"][0], np.abs(e), rtol=1e-12)
    np.testing.assert_allclose(out["peak_error"][0], np.abs(e), rtol=1e-12)
    np.testing.assert_allclose(out["rms_error_transient"][0], np.abs(e), rtol=1e-12)
    norm = np.linalg.norm(e)
    for name in ("rms_error_norm", "rms_error_norm_transient", "rms_error_norm_last_period"):
        assert out[name][0] == pytest.approx(norm, rel=1e-12), name


def test_sine_error_rms_is_amplitude_over_root_two():
    # 1 Hz sampled at 200 Hz over 2 whole periods: mean of sin^2 over the samples is exactly 1/2
    amp = np.array([0.1, 0.05, 0.2])
    tr = make_trace()
    s = np.sin(2 * np.pi * 1.0 * tr["t"])
    tr["error"] = (s[:, None] * amp)[None]
    out = episode_metrics(tr, period=None)
    sampled = np.sqrt(np.mean((s[:, None] * amp) ** 2, axis=0))  # the exact discrete sum
    np.testing.assert_allclose(out["rms_error"][0], sampled, rtol=1e-12)
    np.testing.assert_allclose(out["rms_error"][0], amp / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(out["peak_error"][0], amp, rtol=1e-12)  # t = 0.25 s is sampled
    # ||e|| = |s| ||amp|| so its RMS is ||amp|| / sqrt(2)
    assert out["rms_error_norm"][0] == pytest.approx(np.linalg.norm(amp) / math.sqrt(2), 1e-12)


def test_sine_error_off_grid_matches_the_sampled_sum():
    # 0.7 Hz does not fit the window: the metric is the RMS of the samples, not A/sqrt(2)
    tr = make_trace(steps=301)
    s = 0.3 * np.sin(2 * np.pi * 0.7 * tr["t"] + 0.2)
    tr["error"][0, :, 1] = s
    out = episode_metrics(tr, period=None)
    assert out["rms_error"][0, 1] == pytest.approx(math.sqrt(np.sum(s**2) / 301), rel=1e-12)
    assert out["rms_error"][0, 0] == 0.0
    assert out["peak_error"][0, 1] == pytest.approx(np.max(np.abs(s)), rel=1e-15)


def test_effort_of_a_constant_torque():
    tau = np.array([0.1, 0.2, -0.3])
    steps = 400
    tr = make_trace(steps=steps, tau=np.broadcast_to(tau, (1, steps, 3)).copy())
    out = episode_metrics(tr, period=None)
    duration = steps * DT  # 2 s
    assert out["effort"][0] == pytest.approx(0.14 * duration, rel=1e-12)
    np.testing.assert_allclose(out["peak_torque"][0], np.abs(tau), rtol=1e-15)
    np.testing.assert_array_equal(out["torque_variation"][0], 0.0)
    np.testing.assert_array_equal(out["saturation_fraction"][0], 0.0)


def test_effort_beyond_gravity_vanishes_when_tau_is_the_true_gravity():
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, size=(2, 300, 3))
    theta = np.broadcast_to(NOMINAL_THETA, (2, 300, 8)).copy()
    theta[1, :, 6:] *= 1.3  # a heavier plant in episode 1: G must use the plant's theta
    tau = gravity(q, theta)
    tr = make_trace(n=2, steps=300, q=q, theta=theta, tau=tau)
    out = episode_metrics(tr, period=None)
    np.testing.assert_allclose(out["effort_beyond_gravity"], 0.0, atol=1e-25)
    expected = np.sum(tau**2, axis=(1, 2)) * DT
    np.testing.assert_allclose(out["effort"], expected, rtol=1e-12)
    assert out["effort"][1] > out["effort"][0] > 0
    # with zero torque the "beyond gravity" effort is the gravity effort itself
    tr["tau"] = np.zeros_like(tau)
    out = episode_metrics(tr, period=None)
    np.testing.assert_allclose(out["effort_beyond_gravity"], expected, rtol=1e-12)


def test_torque_variation_of_a_square_wave():
    steps, half = 400, 20  # toggles every 20 samples: 19 jumps in 2 s
    amp = np.array([0.1, 0.05, 0.0])
    sign = np.where((np.arange(steps) // half) % 2 == 0, 1.0, -1.0)
    tr = make_trace(steps=steps, tau=(sign[:, None] * amp)[None])
    out = episode_metrics(tr, period=None)
    jumps = steps // half - 1
    expected = jumps * 2 * amp / (steps * DT)  # N m per second
    np.testing.assert_allclose(out["torque_variation"][0], expected, rtol=1e-12)
    assert out["torque_variation"][0, 0] == pytest.approx(19 * 0.2 / 2.0)


def test_transient_efforts_cover_the_first_period_only():
    rng = np.random.default_rng(11)
    steps, period = 400, 0.5  # the first period: t <= 0.5 s, samples 0..99
    q = rng.uniform(-1.0, 1.0, size=(2, steps, 3))
    tau = rng.uniform(-0.3, 0.3, size=(2, steps, 3))
    theta = np.broadcast_to(NOMINAL_THETA, (2, steps, 8)).copy()
    out = episode_metrics(make_trace(n=2, steps=steps, q=q, tau=tau, theta=theta), period)
    first = slice(0, 100)
    expected = np.sum(tau[:, first] ** 2, axis=(1, 2)) * DT
    beyond = np.sum((tau - gravity(q, theta))[:, first] ** 2, axis=(1, 2)) * DT
    np.testing.assert_allclose(out["effort_transient"], expected, rtol=1e-13)
    np.testing.assert_allclose(out["effort_beyond_gravity_transient"], beyond, rtol=1e-13)
    assert np.all(out["effort_transient"] < out["effort"])
    # the energies over the same samples: R i² with i = τ / (η k_t), and max(τ Δq, 0) from
    # the start pose (0 here) through the first period's last sample
    current = tau / (np.array([13.3, 11.2, 11.2]) * 0.0234)
    copper = 2.18 * np.sum(current[:, first] ** 2, axis=(1, 2)) * DT
    np.testing.assert_allclose(out["energy_copper_loss_transient"], copper, rtol=1e-13)
    moves = np.diff(np.concatenate([np.zeros((2, 1, 3)), q], axis=1), axis=1)
    work = np.sum(np.maximum(tau * moves, 0.0)[:, first], axis=(1, 2))
    np.testing.assert_allclose(out["mechanical_work_transient"], work, rtol=1e-13)


def test_copper_loss_of_a_constant_torque_from_the_data_sheet():
    tau = np.array([0.1, 0.2, -0.05])  # N m at the joints
    steps = 400
    tr = make_trace(steps=steps, tau=np.broadcast_to(tau, (1, steps, 3)).copy())
    out = episode_metrics(tr, period=None)
    # Maxon RE 25 118743: k_t = 23.4 mN m/A, R = 2.18 ohm; cable ratios 13.3, 11.2, 11.2
    current = tau / (np.array([13.3, 11.2, 11.2]) * 0.0234)  # A
    expected = 2.18 * np.sum(current**2) * steps * DT  # J
    assert out["energy_copper_loss"][0] == pytest.approx(expected, rel=1e-13)
    # by hand: 0.321, 0.763, 0.191 A; 2.18 ohm x 0.722 A² = 1.574 W for 2 s
    assert out["energy_copper_loss"][0] == pytest.approx(3.148, rel=1e-3)


def test_the_motor_resistance_agrees_with_the_data_sheets_other_numbers():
    # two independent reads of R from docs/model.md's Maxon RE 25 values: the stall current
    # 5.5 A at the 12 V winding, U / I = 2.18 ohm; and the mechanical time constant
    # tau_m = R J / k_t^2 = 4.25 ms with J = 10.3 g cm^2 (the data sheet rounds each value)
    assert metrics.MOTOR_RESISTANCE == pytest.approx(12.0 / 5.5, rel=0.01)
    from_time_constant = 4.25e-3 * metrics.MOTOR_TORQUE_CONSTANT**2 / 1.03e-6
    assert metrics.MOTOR_RESISTANCE == pytest.approx(from_time_constant, rel=0.04)
    assert metrics.MOTOR_TORQUE_CONSTANT * 5.5 == pytest.approx(0.129, rel=0.01)  # stall torque


def test_mechanical_work_counts_the_positive_work_only():
    steps = 400  # joint j moves out by 0.1 rad and back, under a constant push +0.2 N m
    ramp = np.concatenate([np.linspace(0.0, 0.1, 201)[1:], np.linspace(0.1, 0.0, 201)[1:]])
    q = np.broadcast_to(ramp[:, None], (1, steps, 3)).copy()
    tau = np.full((1, steps, 3), 0.2)
    out = episode_metrics(make_trace(steps=steps, q=q, tau=tau), period=None)
    # out: 0.2 N m x 0.1 rad on each joint; back: negative work, not counted
    assert out["mechanical_work"][0] == pytest.approx(3 * 0.02, rel=1e-12)
    tr = make_trace(steps=steps, q=q, tau=-tau)  # the push opposes the motion out instead
    assert episode_metrics(tr, period=None)["mechanical_work"][0] == pytest.approx(0.06, 1e-12)


def test_mechanical_work_matches_a_direct_sum_from_the_start_pose():
    rng = np.random.default_rng(2)
    q = np.cumsum(rng.normal(size=(2, 300, 3)) * 1e-3, axis=1) + 0.3
    q_start = np.array([[0.3, 0.3, 0.3], [0.2, 0.25, 0.35]])
    tau = rng.uniform(-0.3, 0.3, size=(2, 300, 3))
    out = episode_metrics(make_trace(n=2, steps=300, q=q, q_start=q_start, tau=tau), None)
    displacement = np.diff(np.concatenate([q_start[:, None], q], axis=1), axis=1)
    expected = np.sum(np.maximum(tau * displacement, 0.0), axis=(1, 2))
    np.testing.assert_allclose(out["mechanical_work"], expected, rtol=1e-13)


def _two_tones(steps: int, slow: float, fast: float, fast_hz: float) -> np.ndarray:
    """A 0.125 Hz sine of amplitude ``slow`` plus a ``fast_hz`` sine of amplitude ``fast``
    [rad] on every joint, ``(1, steps, 3)``."""
    t = np.arange(1, steps + 1) * DT
    e = slow * np.sin(2 * np.pi * t / 8.0) + fast * np.sin(2 * np.pi * fast_hz * t)
    return np.broadcast_to(e[:, None], (1, steps, 3)).copy()


def test_joint_oscillation_is_the_rms_above_the_reference_band():
    steps = 4800  # 24 s, the paper's episode
    both = episode_metrics(make_trace(steps=steps, error=_two_tones(steps, 0.1, 0.01, 8.0)), 8.0)
    # the 8 Hz tone alone (RMS 0.01 / sqrt 2) passes; the filter's edges cost a little
    np.testing.assert_allclose(both["joint_oscillation"][0], 0.01 / math.sqrt(2), rtol=0.01)
    slow = episode_metrics(make_trace(steps=steps, error=_two_tones(steps, 0.1, 0.0, 8.0)), 8.0)
    # the reference-band sine, 10 times larger, leaves less than 1 % of the tone's RMS (the
    # filter's edge transients: the pass band alone attenuates it by 16^-8)
    assert np.all(slow["joint_oscillation"][0] < 0.01 * 0.01 / math.sqrt(2))


def test_joint_oscillation_filters_only_the_samples_before_divergence():
    steps, k = 4800, 3000
    error = _two_tones(steps, 0.1, 0.01, 8.0)
    valid = np.ones((1, steps), dtype=bool)
    valid[0, k:] = False
    error[0, k:] = np.nan  # what follows a divergence
    out = episode_metrics(make_trace(steps=steps, error=error, valid=valid), 8.0)
    np.testing.assert_allclose(out["joint_oscillation"][0], 0.01 / math.sqrt(2), rtol=0.01)


def test_error_reversals_count_the_sign_changes_of_the_error_rate():
    steps = 400  # 2 s of a 5 Hz sine: its rate changes sign twice a period, 20 times
    t = np.arange(1, steps + 1) * DT
    e = 0.01 * np.sin(2 * np.pi * 5.0 * t + 0.1)
    error = np.stack([e, np.zeros(steps), 0.001 * t], axis=-1)[None]
    out = episode_metrics(make_trace(steps=steps, error=error), None)
    direct = np.count_nonzero(np.diff(np.sign(np.diff(e))))
    assert direct == 20
    np.testing.assert_allclose(out["error_reversals"][0], [20 / 2.0, 0.0, 0.0], rtol=1e-15)


def test_saturation_fraction_counts_samples_at_the_limit():
    steps = 200
    tau = np.zeros((1, steps, 3))
    tau[0, :50, 0] = TAU_MAX[0]  # 50 samples at +limit
    tau[0, 50:60, 0] = -TAU_MAX[0]  # 10 at -limit
    tau[0, 60:100, 0] = TAU_MAX[0] - 1e-6  # close but not at the limit
    tau[0, :20, 1] = -TAU_MAX[1]
    tau[0, :, 2] = 0.5 * TAU_MAX[2]
    out = episode_metrics(make_trace(steps=steps, tau=tau), period=None)
    np.testing.assert_allclose(out["saturation_fraction"][0], [60 / 200, 20 / 200, 0.0])
    np.testing.assert_allclose(out["peak_torque"][0], [TAU_MAX[0], TAU_MAX[1], 0.16])


def test_transient_window_is_the_first_period_only():
    steps, period = 400, 0.5  # 2 s, first period = samples t <= 0.5 s (indices 0..99)
    err = np.zeros((1, steps, 3))
    err[0, 100:, :] = 0.3  # large error only after the first period
    out = episode_metrics(make_trace(steps=steps, error=err), period=period)
    np.testing.assert_array_equal(out["rms_error_transient"][0], 0.0)
    np.testing.assert_array_equal(out["peak_error_transient"][0], 0.0)
    assert out["rms_error_norm_transient"][0] == 0.0
    np.testing.assert_allclose(out["rms_error"][0], 0.3 * math.sqrt(300 / 400), rtol=1e-12)
    np.testing.assert_allclose(out["peak_error"][0], 0.3)
    # the sample at exactly t = period belongs to the first period
    err = np.zeros((1, steps, 3))
    err[0, 99, 2] = 0.1
    out = episode_metrics(make_trace(steps=steps, error=err), period=period)
    assert out["peak_error_transient"][0, 2] == 0.1
    assert out["rms_error_transient"][0, 2] == pytest.approx(0.1 / math.sqrt(100), rel=1e-12)


def test_without_a_period_the_windows_are_the_whole_episode():
    rng = np.random.default_rng(0)
    err = rng.normal(size=(2, 250, 3)) * 0.01
    out = episode_metrics(make_trace(n=2, steps=250, error=err), period=None)
    for short, whole in (
        ("rms_error_transient", "rms_error"),
        ("peak_error_transient", "peak_error"),
        ("rms_error_norm_transient", "rms_error_norm"),
        ("rms_error_norm_last_period", "rms_error_norm"),
    ):
        np.testing.assert_allclose(out[short], out[whole], rtol=1e-13, err_msg=short)


def test_last_period_window():
    steps, period = 400, 0.5  # last period = the last 100 samples, t in (1.5, 2.0]
    err = np.zeros((1, steps, 3))
    err[0, :300] = 1.0  # large early error must not leak into the last period
    err[0, 300:] = [0.03, 0.04, 0.0]  # ||e|| = 0.05
    out = episode_metrics(make_trace(steps=steps, error=err), period=period)
    assert out["rms_error_norm_last_period"][0] == pytest.approx(0.05, rel=1e-12)
    err[0, 299] = 0.0  # the sample at t = 1.5 s is outside the last period ...
    err[0, 300] = [0.0, 0.0, 1.0]  # ... the one at t = 1.505 s inside
    out = episode_metrics(make_trace(steps=steps, error=err), period=period)
    expected = math.sqrt((99 * 0.05**2 + 1.0) / 100)
    assert out["rms_error_norm_last_period"][0] == pytest.approx(expected, rel=1e-12)


def test_switch_count_and_mean_dwell_from_a_staircase():
    steps = 200
    sw = np.zeros((3, steps), dtype=np.int64)
    for k in (10, 30, 70):  # episode 0: switches at samples 10, 30, 70
        sw[0, k:] += 1
    sw[1, 50:] = 1  # episode 1: one switch -> no dwell
    tr = make_trace(n=3, steps=steps, switch_count=sw)
    t = tr["t"]
    out = episode_metrics(tr, period=None)
    np.testing.assert_array_equal(out["switch_count"], [3.0, 1.0, 0.0])
    assert out["mean_dwell"][0] == pytest.approx(((t[30] - t[10]) + (t[70] - t[30])) / 2)
    assert out["mean_dwell"][0] == pytest.approx(0.15)
    assert np.isnan(out["mean_dwell"][1]) and np.isnan(out["mean_dwell"][2])


def test_switches_after_divergence_are_not_counted():
    steps = 200
    sw = np.zeros((1, steps), dtype=np.int64)
    for k in (10, 30, 150, 160):
        sw[0, k:] += 1
    valid = np.ones((1, steps), dtype=bool)
    valid[0, 100:] = False
    out = episode_metrics(make_trace(steps=steps, switch_count=sw, valid=valid), period=None)
    assert out["switch_count"][0] == 2.0
    assert out["mean_dwell"][0] == pytest.approx(20 * DT)


def test_final_theta_error():
    steps = 100
    theta = np.broadcast_to(NOMINAL_THETA, (2, steps, 8)).copy()
    theta_hat = theta.copy()
    theta_hat[:, :-1] += 10.0  # far off before the end
    delta = np.array([3e-4, 0, 0, 0, 0, 0, 4e-4, 0])
    theta_hat[0, -1] += delta
    theta_hat[1] = np.nan  # a policy without an estimate
    out = episode_metrics(make_trace(n=2, steps=steps, theta=theta, theta_hat=theta_hat), None)
    assert out["final_theta_error"][0] == pytest.approx(5e-4, rel=1e-9)
    assert np.isnan(out["final_theta_error"][1])


def test_final_theta_error_uses_the_last_valid_sample():
    steps, k = 100, 60
    theta = np.broadcast_to(NOMINAL_THETA, (1, steps, 8)).copy()
    theta_hat = theta + 1.0
    theta_hat[0, k - 1] = theta[0, k - 1] + np.array([0, 0, 0, 0, 0, 0, 0, 2e-3])
    valid = np.ones((1, steps), dtype=bool)
    valid[0, k:] = False
    tr = make_trace(steps=steps, theta=theta, theta_hat=theta_hat, valid=valid)
    assert episode_metrics(tr, None)["final_theta_error"][0] == pytest.approx(2e-3, rel=1e-9)


def _diverging_trace(k: int, steps: int = 400):
    """Episode 0 valid for samples < k, then a huge error and torque; episode 1 runs through."""
    err = np.full((2, steps, 3), 0.01)
    tau = np.full((2, steps, 3), 0.1)
    err[0, k:] = 1e6
    tau[0, k:] = 50.0
    valid = np.ones((2, steps), dtype=bool)
    valid[0, k:] = False
    return make_trace(n=2, steps=steps, error=err, tau=tau, valid=valid)


def test_divergence_flags_time_and_excludes_later_samples():
    k = 150
    tr = _diverging_trace(k)
    out = episode_metrics(tr, period=1.0)
    np.testing.assert_array_equal(out["diverged"], [1.0, 0.0])
    assert out["diverged_time"][0] == tr["t"][k - 1]  # the last sample that happened
    assert np.isnan(out["diverged_time"][1])
    for name in ("rms_error", "peak_error", "rms_error_transient", "peak_error_transient"):
        np.testing.assert_allclose(out[name], 0.01, rtol=1e-12, err_msg=name)
    assert out["rms_error_norm"][0] == pytest.approx(0.01 * math.sqrt(3), rel=1e-12)
    np.testing.assert_allclose(out["peak_torque"], 0.1)
    assert out["effort"][0] == pytest.approx(3 * 0.01 * k * DT, rel=1e-12)
    assert out["effort"][1] == pytest.approx(3 * 0.01 * 400 * DT, rel=1e-12)
    np.testing.assert_array_equal(out["torque_variation"], 0.0)  # the jump to 50 is excluded
    np.testing.assert_array_equal(out["saturation_fraction"], 0.0)


def test_divergence_at_the_first_step_gives_nan_errors_not_a_crash():
    tr = _diverging_trace(0)
    out = episode_metrics(tr, period=1.0)
    assert out["diverged"][0] == 1.0 and out["diverged_time"][0] == tr["t"][0]
    assert np.isnan(out["rms_error"][0]).all() and np.isnan(out["peak_error"][0]).all()
    assert out["effort"][0] == 0.0


def test_diverged_time_is_the_last_valid_sample():
    k = 150
    tr = _diverging_trace(k + 1)  # valid through sample k, false after it
    assert episode_metrics(tr, period=1.0)["diverged_time"][0] == tr["t"][k]


def test_non_finite_samples_after_divergence_are_excluded_from_sums():
    k = 150
    tr = _diverging_trace(k)
    tr["tau"][0, k:] = np.nan
    tr["q"][0, k:] = np.nan
    out = episode_metrics(tr, period=1.0)
    assert out["effort"][0] == pytest.approx(3 * 0.01 * k * DT, rel=1e-12)
    assert np.isfinite(out["effort_beyond_gravity"][0])
    np.testing.assert_array_equal(out["torque_variation"][0], 0.0)


def test_episodes_are_independent():
    rng = np.random.default_rng(5)
    err = rng.normal(size=(3, 200, 3)) * 0.02
    tau = rng.uniform(-0.3, 0.3, size=(3, 200, 3))
    q = np.cumsum(rng.normal(size=(3, 200, 3)) * 1e-3, axis=1)
    both = episode_metrics(make_trace(n=3, steps=200, error=err, tau=tau, q=q), period=0.5)
    for i in range(3):
        one = episode_metrics(
            make_trace(n=1, steps=200, error=err[i : i + 1], tau=tau[i : i + 1], q=q[i : i + 1]),
            period=0.5,
        )
        for name in METRICS:
            np.testing.assert_allclose(both[name][i], one[name][0], rtol=1e-13, err_msg=name)


# ---------------------------------------------------------------- aggregate


def test_aggregate_scalar_ignores_nan_episodes():
    agg = aggregate(np.array([1.0, np.nan, 3.0, 5.0]))
    assert agg["mean"] == 3.0
    assert agg["std"] == pytest.approx(math.sqrt(8 / 3))  # population std of 1, 3, 5
    assert agg["min"] == 1.0 and agg["max"] == 5.0
    assert agg["per_episode"] == [1.0, None, 3.0, 5.0]
    json.dumps(agg, allow_nan=False)  # strictly JSON


def test_aggregate_per_joint():
    values = np.array([[1.0, 10.0, np.nan], [3.0, np.nan, np.nan], [5.0, 30.0, np.nan]])
    agg = aggregate(values)
    assert agg["mean"] == [3.0, 20.0, None]
    assert agg["std"][0] == pytest.approx(math.sqrt(8 / 3)) and agg["std"][1] == 10.0
    assert agg["std"][2] is None
    assert agg["min"] == [1.0, 10.0, None] and agg["max"] == [5.0, 30.0, None]
    assert agg["per_episode"][1] == [3.0, None, None]
    text = json.dumps(agg, allow_nan=False)
    assert json.loads(text) == agg


def test_aggregate_all_nan_and_inf_become_none():
    agg = aggregate(np.array([np.nan, np.nan]))
    assert agg == {"mean": None, "std": None, "min": None, "max": None, "per_episode": [None, None]}
    agg = aggregate(np.array([2.0, np.inf]))
    assert agg["mean"] == 2.0 and agg["max"] == 2.0 and agg["per_episode"] == [2.0, None]
    for v in (agg["mean"], agg["min"]):
        assert type(v) is float  # not a numpy scalar
