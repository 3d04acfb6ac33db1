"""Velocity sources: backward difference and the high-gain observer (3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from phantom_mmac.policies import presets
from phantom_mmac.policies.observer import BackwardDifference, HighGainObserver

DT = presets.CONTROL_PERIOD


def continuous_model(h1: float, h2: float, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """A, B of observer (3) for one joint, written out independently of the module."""
    return np.array([[-h1 / eps, 1.0], [-h2 / eps**2, 0.0]]), np.array([h1 / eps, h2 / eps**2])


def held_input_rhs(_t: float, x: np.ndarray, a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    """x' = A x + B u with the input u held constant (zero-order hold)."""
    return a @ x + b * u


def run(
    source, q_meas: np.ndarray, q_des: np.ndarray, dq_des: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Feed ``(steps, n, 3)`` inputs; returns the stacked ``(q_hat, dq_hat)``."""
    out = [source.update(q, a, b) for q, a, b in zip(q_meas, q_des, dq_des, strict=True)]
    return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])


def sine_inputs(n_steps: int, dt: float, n_envs: int = 1, phase: float = 0.0):
    """e1 = 0.1 sin(3t + phase) sampled exactly around a moving reference."""
    t = np.arange(n_steps)[:, None, None] * dt + np.zeros((1, n_envs, 3))
    q_des = 0.2 * np.cos(t) + np.arange(3) * 0.1
    dq_des = -0.2 * np.sin(t)
    e1 = 0.1 * np.sin(3.0 * t + phase + np.arange(n_envs)[None, :, None])
    return q_des + e1, q_des, dq_des, e1


# --- backward difference -------------------------------------------------------------------


def test_backward_difference_exact_on_linear_motion() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    t = np.arange(20)[:, None, None] * DT
    q = a + b * t
    dq_des = np.broadcast_to(rng.normal(size=(4, 3)), q.shape)
    source = BackwardDifference(DT)
    source.reset(4)
    q_hat, dq_hat = run(source, q, np.zeros_like(q), dq_des)
    np.testing.assert_array_equal(q_hat, q)
    np.testing.assert_array_equal(dq_hat[0], dq_des[0])  # no previous sample: the reference
    np.testing.assert_allclose(dq_hat[1:], np.broadcast_to(b, dq_hat[1:].shape), atol=1e-10)


def test_backward_difference_masked_reset() -> None:
    q = np.arange(12.0).reshape(4, 3)
    dq_des = np.full((4, 3), 7.0)
    source = BackwardDifference(0.5)
    source.reset(4)
    source.update(q, q, dq_des)
    source.reset(4, np.array([False, True, False, False]))
    _, dq_hat = source.update(q + 1.0, q, dq_des)
    np.testing.assert_array_equal(dq_hat[[0, 2, 3]], 2.0)
    np.testing.assert_array_equal(dq_hat[1], 7.0)


# --- high-gain observer --------------------------------------------------------------------


def test_poles_and_discrete_poles() -> None:
    s = np.sort(np.roots([1.0, 15.0 / 0.05, 5.0 / 0.05**2]))[::-1]  # −6.82, −293.2 rad/s
    for disc, z in (("euler", 1.0 + DT * s), ("exact", np.exp(DT * s))):
        obs = HighGainObserver(DT, discretization=disc)
        np.testing.assert_allclose(obs.poles, np.broadcast_to(s, (3, 2)), rtol=1e-12)
        np.testing.assert_allclose(obs.discrete_poles, np.broadcast_to(z, (3, 2)), rtol=1e-10)
    euler = HighGainObserver(DT).discrete_poles[0]
    assert euler[1].real == pytest.approx(-0.466, abs=1e-3)  # near Euler's limit (−1)
    assert np.all(np.abs(euler) < 1.0)


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_error_decays_at_the_slow_pole_rate(disc: str) -> None:
    obs = HighGainObserver(DT, n_joints=3, discretization=disc)
    z_slow = abs(obs.discrete_poles[0, 0])
    n = 2
    obs.reset(n, q_meas=np.zeros((n, 3)), q_des=np.zeros((n, 3)))  # ê1 = 0, ê2 = 0
    offset = np.array([[0.05, -0.02, 0.01], [0.1, 0.2, -0.3]])  # then e1 jumps and stays
    steps = 200
    q_hat, dq_hat = run(obs, np.broadcast_to(offset, (steps, n, 3)), *np.zeros((2, steps, n, 3)))
    k0 = 40  # the fast mode is gone: |z_fast|^40 < 1e-13
    ratio = np.abs(dq_hat[k0 + 100]) / np.abs(dq_hat[k0])
    np.testing.assert_allclose(ratio, z_slow**100, rtol=0.05)
    np.testing.assert_allclose(q_hat[-1], offset, rtol=1e-2)


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_sine_tracking_matches_the_predicted_response(disc: str) -> None:
    # Steady state of the linear map x_{k+1} = F x_k + G e1_k for e1_k = Im(a e^{iωkT}) is
    # x_k = Im((zI − F)⁻¹ G a e^{iωkT}), z = e^{iωT}; the returned estimate is x_{k+1}.
    # What is left decays like the slow discrete pole.
    h1, h2, eps, omega, steps = 15.0, 5.0, 0.05, 3.0, 400
    obs = HighGainObserver(DT, n_joints=3, discretization=disc)
    a_c, b_c = continuous_model(h1, h2, eps)
    if disc == "euler":
        f, g = np.eye(2) + DT * a_c, DT * b_c
    else:
        f = expm(a_c * DT)
        g = np.linalg.solve(a_c, (f - np.eye(2)) @ b_c)
    q_meas, q_des, dq_des, e1 = sine_inputs(steps, DT)
    obs.reset(1, q_meas=q_meas[0], q_des=q_des[0])
    _, dq_hat = run(obs, q_meas, q_des, dq_des)
    z = np.exp(1j * omega * DT)
    k = np.arange(1, steps + 1)
    x_ss = np.linalg.solve(z * np.eye(2) - f, g * 0.1)[:, None] * z ** k[None, :]
    e2_ss = x_ss[1].imag
    deviation = np.abs(dq_hat[:, 0, 0] - dq_des[:, 0, 0] - e2_ss)
    z_slow = abs(obs.discrete_poles[0, 0])
    np.testing.assert_allclose(deviation[140] / deviation[40], z_slow**100, rtol=0.05)
    assert deviation[-1] < 1e-4 * np.abs(e2_ss).max()


def test_exact_discretisation_equals_the_continuous_solution() -> None:
    h1, h2, eps = np.array([15.0, 10.0, 20.0]), np.array([5.0, 3.0, 8.0]), 0.05
    steps = 60
    obs = HighGainObserver(DT, h1=h1, h2=h2, epsilon=eps, discretization="exact")
    q_meas, q_des, dq_des, e1 = sine_inputs(steps, DT)
    obs.reset(1, q_meas=q_meas[0], q_des=q_des[0])
    q_hat, dq_hat = run(obs, q_meas, q_des, dq_des)
    for j in range(3):
        a_c, b_c = continuous_model(h1[j], h2[j], eps)
        x = np.array([e1[0, 0, j], 0.0])
        for k in range(steps):
            sol = solve_ivp(
                held_input_rhs,
                (0.0, DT),
                x,
                method="DOP853",
                args=(a_c, b_c, e1[k, 0, j]),
                rtol=1e-12,
                atol=1e-14,
            )
            x = sol.y[:, -1]
            assert q_hat[k, 0, j] - q_des[k, 0, j] == pytest.approx(x[0], abs=1e-9)
            assert dq_hat[k, 0, j] - dq_des[k, 0, j] == pytest.approx(x[1], abs=1e-9)


def test_euler_differs_from_exact_at_first_order() -> None:
    def gap(dt: float) -> float:
        steps = round(0.3 / dt)
        q_meas, q_des, dq_des, _ = sine_inputs(steps, dt)
        estimates = []
        for disc in ("euler", "exact"):
            obs = HighGainObserver(dt, discretization=disc)
            obs.reset(1)
            estimates.append(run(obs, q_meas, q_des, dq_des)[1])
        return float(np.max(np.abs(estimates[0] - estimates[1])))

    gaps = [gap(dt) for dt in (1e-3, 5e-4, 2.5e-4)]
    assert gaps[0] > 1e-6
    for coarse, fine in zip(gaps, gaps[1:], strict=False):
        assert 1.7 < coarse / fine < 2.3


@pytest.mark.parametrize("cls", [HighGainObserver, BackwardDifference])
def test_batched_update_equals_per_env_updates(cls) -> None:
    n, steps = 5, 30
    q_meas, q_des, dq_des, _ = sine_inputs(steps, DT, n_envs=n)
    batch = cls(DT)
    batch.reset(n, q_meas=q_meas[0], q_des=q_des[0], dq_des=dq_des[0])
    q_b, dq_b = run(batch, q_meas, q_des, dq_des)
    for i in range(n):
        single = cls(DT)
        one = slice(i, i + 1)
        single.reset(1, q_meas=q_meas[0, one], q_des=q_des[0, one], dq_des=dq_des[0, one])
        q_s, dq_s = run(single, q_meas[:, one], q_des[:, one], dq_des[:, one])
        np.testing.assert_array_equal(q_b[:, one], q_s)
        np.testing.assert_array_equal(dq_b[:, one], dq_s)


@pytest.mark.parametrize("with_measurement", [True, False])
def test_masked_reset_reinitialises_exactly_one_env(with_measurement: bool) -> None:
    n, steps, k_reset = 4, 40, 20
    q_meas, q_des, dq_des, _ = sine_inputs(steps, DT, n_envs=n)
    reset_obs, untouched = HighGainObserver(DT), HighGainObserver(DT)
    for obs in (reset_obs, untouched):
        obs.reset(n, q_meas=q_meas[0], q_des=q_des[0])
        run(obs, q_meas[:k_reset], q_des[:k_reset], dq_des[:k_reset])
    mask = np.array([False, False, True, False])
    given = {"q_meas": q_meas[k_reset], "q_des": q_des[k_reset]} if with_measurement else {}
    reset_obs.reset(n, mask, **given)
    fresh = HighGainObserver(DT)
    fresh.reset(1, q_meas=q_meas[k_reset, 2:3], q_des=q_des[k_reset, 2:3])
    rest = slice(k_reset, None)
    q_r, dq_r = run(reset_obs, q_meas[rest], q_des[rest], dq_des[rest])
    q_u, dq_u = run(untouched, q_meas[rest], q_des[rest], dq_des[rest])
    q_f, dq_f = run(fresh, q_meas[rest, 2:3], q_des[rest, 2:3], dq_des[rest, 2:3])
    others = [0, 1, 3]
    np.testing.assert_array_equal(q_r[:, others], q_u[:, others])
    np.testing.assert_array_equal(dq_r[:, others], dq_u[:, others])
    np.testing.assert_array_equal(q_r[:, 2:3], q_f)
    np.testing.assert_array_equal(dq_r[:, 2:3], dq_f)
    assert np.abs(dq_r[0, 2] - dq_u[0, 2]).max() > 1e-6  # env 2 really was re-initialised


def test_reset_without_measurement_initialises_from_the_first_update() -> None:
    q_meas, q_des, dq_des, _ = sine_inputs(10, DT, n_envs=3, phase=1.0)
    late, early = HighGainObserver(DT), HighGainObserver(DT)
    late.reset(3)
    early.reset(3, q_meas=q_meas[0], q_des=q_des[0])
    late_run, early_run = run(late, q_meas, q_des, dq_des), run(early, q_meas, q_des, dq_des)
    for a, b in zip(late_run, early_run, strict=True):
        np.testing.assert_array_equal(a, b)


# --- argument checks -----------------------------------------------------------------------


def _allocated(cls, n: int = 2):
    source = cls(DT)
    source.reset(n)
    return source


Z2 = np.zeros((2, 3))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: HighGainObserver(0.0), "dt"),
        (lambda: BackwardDifference(-1.0), "dt"),
        (lambda: BackwardDifference(float("nan")), "dt"),
        (lambda: BackwardDifference("0.005"), "dt"),
        (lambda: BackwardDifference(True), "dt"),
        (lambda: BackwardDifference(DT, n_joints=0), "n_joints"),
        (lambda: HighGainObserver(DT, epsilon=0.0), "epsilon"),
        (lambda: HighGainObserver(DT, epsilon=-0.05), "epsilon"),
        (lambda: HighGainObserver(DT, h1=-15.0), "h1"),
        (lambda: HighGainObserver(DT, h1=[15.0, 15.0]), "h1"),
        (lambda: HighGainObserver(DT, h2=0.0), "h2"),
        (lambda: HighGainObserver(DT, h2=[5.0, np.inf, 5.0]), "h2"),
        (lambda: HighGainObserver(DT, discretization="rk4"), "discretization"),
        (lambda: HighGainObserver(DT).reset(0), "n_envs"),
        (lambda: HighGainObserver(DT).reset(2.0), "n_envs"),
        (lambda: _allocated(HighGainObserver).reset(3, np.ones(3, dtype=bool)), "n_envs"),
        (lambda: _allocated(HighGainObserver).reset(2, np.ones(3, dtype=bool)), "mask"),
        (lambda: _allocated(BackwardDifference).reset(2, np.ones(2)), "mask"),
        (lambda: HighGainObserver(DT).reset(2, q_meas=Z2), "q_meas and q_des"),
        (lambda: HighGainObserver(DT).reset(2, q_meas=np.zeros((3, 3)), q_des=Z2), "q_meas"),
        (lambda: _allocated(HighGainObserver).update(np.zeros((2, 2)), Z2, Z2), "q_meas"),
        (lambda: _allocated(HighGainObserver).update(Z2, np.zeros(3), Z2), "q_des"),
        (lambda: _allocated(BackwardDifference).update(Z2, Z2, np.zeros((1, 3))), "dq_des"),
    ],
)
def test_invalid_arguments_raise_value_error_naming_them(call, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        call()


@pytest.mark.parametrize("cls", [HighGainObserver, BackwardDifference])
def test_update_before_reset_is_an_error(cls) -> None:
    with pytest.raises(RuntimeError, match="reset"):
        cls(DT).update(Z2, Z2, Z2)


def test_failed_reset_leaves_the_state_unchanged() -> None:
    obs = HighGainObserver(DT)
    obs.reset(2, q_meas=np.ones((2, 3)), q_des=Z2)
    with pytest.raises(ValueError, match="q_des"):
        obs.reset(5, q_meas=np.ones((5, 3)), q_des=Z2)
    assert obs.n_envs == 2
    q_hat, _ = obs.update(np.ones((2, 3)), Z2, Z2)
    np.testing.assert_allclose(q_hat, 1.0)
