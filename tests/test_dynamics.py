"""Tests of ``phantom_mmac.envs.dynamics`` and ``integrator``: the model against physics identities
and against an independent implementation written from ``docs/model.md`` §4 in this file.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phantom_mmac.envs import dynamics as dyn
from phantom_mmac.envs import integrator, lane_block, portable_math
from phantom_mmac.envs.dynamics import (
    NOMINAL_THETA,
    PhantomParameters,
    coriolis_matrix,
    forward_dynamics,
    gravity,
    kinetic_gradient_regressor,
    mass_matrix,
    min_mass_eigenvalue_bound,
    momentum_regressor,
    point_mass_theta,
    potential_energy,
    regressor,
    regressor_and_trig,
    regressor_trig,
    total_energy,
    validate_theta,
)
from phantom_mmac.envs.kinematics import JOINT_LOWER, JOINT_UPPER

RNG_SEED = 20240611


def _rng(k: int = 0) -> np.random.Generator:
    return np.random.default_rng(RNG_SEED + k)


def _random_q(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.uniform(JOINT_LOWER, JOINT_UPPER, size=shape + (3,))


def _random_theta(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Plausible physical θ: the nominal one with every entry scaled by U(0.5, 1.5)."""
    return NOMINAL_THETA * rng.uniform(0.5, 1.5, size=shape + (8,))


# --------------------------------------------------------------------------------------
# Independent model, written from docs/model.md §4 (plain NumPy, no code shared with dyn).
# --------------------------------------------------------------------------------------
def ref_mass(q: np.ndarray, th: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    th = np.asarray(th, dtype=float)
    q2, q3 = q[..., 1], q[..., 2]
    t = [th[..., i] for i in range(8)]
    batch = np.broadcast_shapes(q.shape[:-1], th.shape[:-1])
    m = np.zeros(batch + (3, 3))
    m[..., 0, 0] = (
        t[0]
        + t[1] * np.cos(q2) ** 2
        + (t[2] + t[4]) * np.sin(q3) ** 2
        + 2 * t[5] * np.cos(q2) * np.sin(q3)
    )
    m[..., 1, 1] = t[3]
    m[..., 2, 2] = t[4]
    m[..., 1, 2] = m[..., 2, 1] = t[5] * np.sin(q3 - q2)
    return m


def ref_gravity(q: np.ndarray, th: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    th = np.asarray(th, dtype=float)
    batch = np.broadcast_shapes(q.shape[:-1], th.shape[:-1])
    g = np.zeros(batch + (3,))
    g[..., 1] = th[..., 6] * np.cos(q[..., 1])
    g[..., 2] = th[..., 7] * np.sin(q[..., 2])
    return g


def ref_dmass(q: np.ndarray, th: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """∂M_ij/∂q_k by central differences of ref_mass, shape (..., 3, 3, 3) with k last."""
    q = np.asarray(q, dtype=float)
    cols = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        cols.append((ref_mass(q + e, th) - ref_mass(q - e, th)) / (2 * h))
    return np.stack(cols, axis=-1)


def ref_coriolis(q: np.ndarray, dq: np.ndarray, th: np.ndarray) -> np.ndarray:
    """C_ij = Σ_k c_ijk q̇_k with c_ijk = ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)."""
    dm = ref_dmass(q, th)  # dm[..., i, j, k] = ∂M_ij/∂q_k
    christoffel = 0.5 * (
        dm + np.swapaxes(dm, -1, -2) - np.moveaxis(dm, -1, -3)  # ∂M_ik/∂q_j, ∂M_jk/∂q_i
    )
    return np.einsum("...ijk,...k->...ij", christoffel, dq)


def test_reference_christoffel_index_convention() -> None:
    # Guard the test's own einsum/axis juggling against the closed form C12 of docs/model.md
    # §5.1: C12 = −q̇1 s2 (θ2 c2 + θ6 s3). Central differences with h = 1e-6 are accurate to
    # ~h² |M'''| + eps|M|/h ≈ 1e-12·|θ|, hence the 1e-9·max|θ| bound.
    rng = _rng(1)
    q, dq, th = _random_q(rng, ()), rng.normal(size=3), _random_theta(rng, ())
    s2, c2, s3 = np.sin(q[1]), np.cos(q[1]), np.sin(q[2])
    c12 = -dq[0] * s2 * (th[1] * c2 + th[5] * s3)
    c32 = -th[5] * np.cos(q[1] - q[2]) * dq[1]
    c = ref_coriolis(q, dq, th)
    assert c[0, 1] == pytest.approx(c12, abs=1e-9 * np.abs(th).max())
    assert c[2, 1] == pytest.approx(c32, abs=1e-9 * np.abs(th).max())


# --------------------------------------------------------------------------------------
# Regressor identity and broadcasting
# --------------------------------------------------------------------------------------
BATCH_CASES = [
    ((), ()),
    ((7,), ()),  # θ (8,) broadcast against q (7, 3)
    ((7,), (7,)),
    ((4, 5), ()),
    ((4, 5), (5,)),  # θ (5, 8) broadcast against (4, 5, 3)
    ((4, 5), (4, 1)),
    ((1, 6), (3, 1)),  # both sides broadcast: result (3, 6)
]


@pytest.mark.parametrize(("qshape", "thshape"), BATCH_CASES)
def test_regressor_identity_batched(qshape, thshape) -> None:
    rng = _rng(2)
    q = _random_q(rng, qshape)
    v, w, a = (rng.normal(scale=2.0, size=qshape + (3,)) for _ in range(3))
    th = _random_theta(rng, thshape)
    batch = np.broadcast_shapes(qshape, thshape)

    y = regressor(q, v, w, a)
    assert y.shape == qshape + (3, 8)
    lhs = np.einsum("...ij,...j->...i", y, np.broadcast_to(th, batch + (8,)))
    m, c, g = mass_matrix(q, th), coriolis_matrix(q, v, th), gravity(q, th)
    assert m.shape == batch + (3, 3) and c.shape == batch + (3, 3) and g.shape == batch + (3,)
    rhs = np.einsum("...ij,...j->...i", m, a) + np.einsum("...ij,...j->...i", c, w) + g
    # Both sides are short sums of O(|θ|·|v||w|) products: rounding is ~1e-16 of the scale.
    scale = np.abs(th).max() * (1 + np.abs(v).max() * np.abs(w).max() + np.abs(a).max())
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-13 * scale)
    # ... and the same numbers from the independent model
    rhs_ref = (
        np.einsum("...ij,...j->...i", ref_mass(q, th), a)
        + np.einsum("...ij,...j->...i", ref_coriolis(q, v, th), w)
        + ref_gravity(q, th)
    )
    # ref_coriolis uses central differences (error ~1e-10 relative, see above)
    np.testing.assert_allclose(lhs, rhs_ref, rtol=1e-7, atol=1e-8 * scale)


def test_regressor_does_not_depend_on_theta_and_is_linear_in_a() -> None:
    # Y θ = M a + C(q,v) w + G, so Y(q, v, w, a1 + a2) − Y(q, v, w, a2) = Y(q, 0, 0, a1) − Y_G.
    rng = _rng(3)
    q = _random_q(rng, (10,))
    v, w, a1, a2 = (rng.normal(size=(10, 3)) for _ in range(4))
    z = np.zeros_like(v)
    lhs = regressor(q, v, w, a1 + a2) - regressor(q, v, w, a2)
    rhs = regressor(q, z, z, a1) - regressor(q, z, z, z)
    np.testing.assert_allclose(lhs, rhs, atol=1e-14)


# --------------------------------------------------------------------------------------
# M, C, G against the independent implementation
# --------------------------------------------------------------------------------------
def test_mass_gravity_coriolis_match_independent_model() -> None:
    rng = _rng(4)
    q = _random_q(rng, (200,))
    dq = rng.normal(scale=3.0, size=(200, 3))
    th = _random_theta(rng, (200,))
    np.testing.assert_allclose(mass_matrix(q, th), ref_mass(q, th), rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(gravity(q, th), ref_gravity(q, th), rtol=1e-13, atol=1e-18)
    # The Christoffel C from central differences of the test's own M (h = 1e-6): truncation
    # h²|M'''| ≈ 1e-12|θ| plus rounding eps·|M|/h ≈ 1e-10|θ|, times |q̇| ≲ 10.
    c_ref = ref_coriolis(q, dq, th)
    tol = 1e-8 * np.abs(th).max()
    np.testing.assert_allclose(coriolis_matrix(q, dq, th), c_ref, atol=tol)
    # the non-trivial C entries really are non-zero here (the comparison is not vacuous)
    assert np.abs(c_ref).max() > 1e4 * tol


def test_nominal_home_mass_matrix_matches_reference_note() -> None:
    # docs/model.md §4.5: without rotor and tip mass, M(home) = diag(3.573e-3, 2.426e-3,
    # 9.319e-4) and at q = (0, −0.4, 1.2): M11 = 4.693e-3, M23 = 4.560e-4 (4 digits printed).
    th = PhantomParameters(tip_mass=0.0, rotor_inertia=0.0).theta()
    m0 = mass_matrix(np.zeros(3), th)
    np.testing.assert_allclose(np.diag(m0), [3.573e-3, 2.426e-3, 9.319e-4], rtol=3e-4)
    assert m0[1, 2] == 0.0
    m1 = mass_matrix(np.array([0.0, -0.4, 1.2]), th)
    assert m1[0, 0] == pytest.approx(4.693e-3, rel=3e-4)
    assert m1[1, 2] == pytest.approx(4.560e-4, rel=3e-4)


def test_mass_matrix_symmetric_positive_definite_in_joint_range() -> None:
    q = _random_q(_rng(5), (5000,))
    th = NOMINAL_THETA
    m = mass_matrix(q, th)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    eig = np.linalg.eigvalsh(m)
    # M = (M11) ⊕ [[θ4, m23], [m23, θ5]] with |m23| ≤ |θ6|, so λ_min(M) ≥ min(min_q M11,
    # (θ4 + θ5)/2 − sqrt(((θ4 − θ5)/2)² + θ6²)); for the nominal θ min M11 = θ1 (its quadratic
    # form in (cos q2, sin q3) is positive definite, so the minimum is at (0, 0)).
    block = (th[3] + th[4]) / 2 - np.hypot((th[3] - th[4]) / 2, th[5])
    lower = min(th[0], block)
    assert lower > 0
    assert eig.min() >= lower * (1 - 1e-12)
    # the joint box reaches |sin(q3 − q2)| ≈ 1 and cos q2 ≈ 0 = sin q3, so the sample gets close
    assert eig.min() < 1.05 * lower


def test_mdot_minus_2c_is_skew_symmetric() -> None:
    rng = _rng(6)
    q = _random_q(rng, (300,))
    dq = rng.normal(scale=2.0, size=(300, 3))
    th = _random_theta(rng, (300,))
    h = 1e-6
    mdot = (mass_matrix(q + h * dq, th) - mass_matrix(q - h * dq, th)) / (2 * h)
    n = mdot - 2 * coriolis_matrix(q, dq, th)
    # FD error of Ṁ ≈ h²|q̇|³|M'''| + eps|M|/h ≈ 1e-10·|θ|·|q̇|³
    np.testing.assert_allclose(n + np.swapaxes(n, -1, -2), 0.0, atol=1e-7 * np.abs(th).max())
    assert np.abs(n).max() > 1e-4 * np.abs(th).max()  # not trivially zero


def test_coriolis_transpose_v_is_kinetic_energy_gradient() -> None:
    rng = _rng(7)
    q = _random_q(rng, (300,))
    v = rng.normal(scale=2.0, size=(300, 3))
    th = _random_theta(rng, (300,))
    h = 1e-6

    def kinetic(qq):
        return 0.5 * np.einsum("...i,...ij,...j->...", v, ref_mass(qq, th), v)

    grad = np.stack(
        [
            (kinetic(q + h * np.eye(3)[k]) - kinetic(q - h * np.eye(3)[k])) / (2 * h)
            for k in range(3)
        ],
        axis=-1,
    )
    ctv = np.einsum("...ji,...j->...i", coriolis_matrix(q, v, th), v)
    tol = 1e-8 * np.abs(th).max() * np.abs(v).max() ** 2
    np.testing.assert_allclose(ctv, grad, atol=tol)
    yk = kinetic_gradient_regressor(q, v)
    assert yk.shape == (300, 3, 8)
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", yk, th), ctv, rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(yk[..., 6:], 0.0)  # no gravity in a kinetic-energy gradient


def test_momentum_regressor() -> None:
    rng = _rng(8)
    q = _random_q(rng, (4, 25))
    v = rng.normal(size=(4, 25, 3))
    th = _random_theta(rng, (25,))
    yp = momentum_regressor(q, v)
    p = np.einsum("...ij,...j->...i", yp, np.broadcast_to(th, (4, 25, 8)))
    np.testing.assert_allclose(p, np.einsum("...ij,...j->...i", ref_mass(q, th), v), rtol=1e-12)


def test_potential_energy_gradient_is_gravity() -> None:
    rng = _rng(9)
    q = _random_q(rng, (100,))
    th = _random_theta(rng, (100,))
    h = 1e-6
    grad = np.stack(
        [
            (
                potential_energy(q + h * np.eye(3)[k], th)
                - potential_energy(q - h * np.eye(3)[k], th)
            )
            / (2 * h)
            for k in range(3)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(grad, gravity(q, th), atol=1e-9)


# --------------------------------------------------------------------------------------
# Forward dynamics
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("coulomb_velocity", [0.01, 0.3])
def test_forward_dynamics_inverts_the_model(coulomb_velocity: float) -> None:
    rng = _rng(10)
    q = _random_q(rng, (6, 50))
    dq = rng.normal(scale=0.5, size=(6, 50, 3))
    tau = rng.uniform(-0.4, 0.4, size=(6, 50, 3))
    th = _random_theta(rng, (50,))
    visc = np.array([5e-4, 1e-3, 2e-3])
    coul = np.array([0.01, 0.02, 0.005])
    ddq = forward_dynamics(q, dq, tau, th, visc, coul, coulomb_velocity)
    assert ddq.shape == (6, 50, 3)
    friction = visc * dq + coul * np.tanh(dq / coulomb_velocity)
    residual = (
        np.einsum("...ij,...j->...i", ref_mass(q, th), ddq)
        + np.einsum("...ij,...j->...i", ref_coriolis(q, dq, th), dq)
        + ref_gravity(q, th)
        + friction
    )
    # ref_coriolis carries ~1e-10 relative FD error; torques are O(0.1–1) N·m
    np.testing.assert_allclose(residual, tau, atol=1e-10)
    # friction_torque is the same law
    np.testing.assert_allclose(
        dyn.friction_torque(dq, visc, coul, coulomb_velocity), friction, rtol=1e-15
    )


@pytest.mark.parametrize(
    "lanes",
    [
        [0.0] * 8,
        [-0.0, 0.0] * 4,  # at rest, signed zeros
        [19.1, -19.1, 40.0, -1e300, np.inf, -np.inf, 19.1, 25.0],  # saturated, boundary included
        [19.0] * 8,  # tanh 19 = 1 − 2⁻⁵³: not saturated
        [19.1] * 7 + [19.0],  # one lane short of saturated
        [0.0] * 7 + [1e-300],  # one lane not at rest
        [np.nan] + [19.1] * 7,  # NaN: the polynomial, NaN out
    ],
)
def test_coulomb_factors_equal_tanh_lane_by_lane(lanes: list[float]) -> None:
    """The factors F of one block equal portable_math.tanh of each lane's q̇ / v_eps to the
    bit (sign of zero included), whichever path a joint takes; joints 0–2 get the pattern,
    rolled by one lane per joint, with v_eps = 1 (1 / v_eps = 1, so the pattern is q̇ / v_eps)."""
    block = np.zeros(lane_block.BLOCK_SIZE)
    expected = np.empty((3, lane_block.LANES))
    for j in range(3):
        v = np.roll(np.asarray(lanes), j)
        block[(lane_block.W + j) * lane_block.LANES : (lane_block.W + j + 1) * lane_block.LANES] = v
        expected[j] = [portable_math.tanh(x) for x in v]
    dyn._coulomb_factors(block, 1.0)
    factors = block[lane_block.F * lane_block.LANES : (lane_block.F + 3) * lane_block.LANES]
    np.testing.assert_array_equal(factors.reshape(3, -1), expected)
    assert np.array_equal(np.signbit(factors.reshape(3, -1)), np.signbit(expected))


def test_coulomb_shortcuts_give_the_polynomials_bits() -> None:
    """A joint fast in every lane of a block (|q̇| ≥ 19.1 v_eps, the boundary included) or at
    rest in every lane (±0) takes its Coulomb factor ±1 / ±0 without tanh's polynomial, the
    others the polynomial. Each env alone (its block all copies of it: the shortcut for such
    joints, the polynomial for the rest, in any mix) and beside seven slow envs in one block
    (the polynomial for every joint) must give the same accelerations to the bit, and those
    must agree with NumPy's tanh in the model (tests above)."""
    v_eps = 0.05
    edge = portable_math.TANH_SATURATION * v_eps
    below = 19.0 * v_eps  # tanh 19 = 1 − 2⁻⁵³, not 1: a shortcut taken here would show
    fast = np.array([
        [0.0, 2.0, -3.0],  # a falling arm: the base at rest, the others fast
        [-0.0, edge, -edge],  # at the saturation boundary, a negative zero
        [40.0, -1e3, 7.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.3, 2.0],  # the polynomial for the middle joint only
        [0.3, 2.0, 0.3],  # for the outer joints, the fast one between them
        [2.0, -2.0, 0.3],  # for the last joint only
        [below, -below, 3.0],  # below the saturation: the polynomial
    ])  # fmt: skip
    rng = _rng(11)
    q = _random_q(rng, (len(fast),))
    tau = rng.uniform(-0.3, 0.3, size=(len(fast), 3))
    th = _random_theta(rng, (len(fast),))
    visc, coul = np.array([5e-4, 1e-3, 2e-3]), np.array([0.01, 0.02, 0.005])
    slow = rng.uniform(-0.5, 0.5, size=(7, 3))  # |q̇| < 19.1 v_eps: polynomial lanes
    for k in range(len(fast)):
        alone = forward_dynamics(q[k], fast[k], tau[k], th[k], visc, coul, v_eps)
        mixed = forward_dynamics(
            np.vstack([q[k], _random_q(rng, (7,))]), np.vstack([fast[k], slow]),
            np.vstack([tau[k], np.zeros((7, 3))]), np.vstack([th[k], _random_theta(rng, (7,))]),
            visc, coul, v_eps,
        )[0]  # fmt: skip
        np.testing.assert_array_equal(alone, mixed)
        friction = visc * fast[k] + coul * np.tanh(fast[k] / v_eps)
        residual = (
            ref_mass(q[k], th[k]) @ alone
            + ref_coriolis(q[k], fast[k], th[k]) @ fast[k]
            + ref_gravity(q[k], th[k])
            + friction
        )
        # ref_coriolis' finite differences: ~1e-10 relative of C q̇, which grows as |q̇|²
        scale = 1.0 + np.abs(fast[k]).max() ** 2
        np.testing.assert_allclose(residual, tau[k], atol=1e-9 * scale)


@pytest.mark.parametrize("width", [0.0, -0.01, np.nan, np.inf, 1e-310])
def test_forward_dynamics_and_rk4_reject_a_bad_coulomb_width(width: float) -> None:
    """Not > 0, not finite, or so small that the stages' 1 / width is inf (0 · inf = NaN)."""
    z = np.zeros(3)
    with pytest.raises(ValueError, match="coulomb_velocity must be a finite number >= 1e-300"):
        forward_dynamics(z, z, z, NOMINAL_THETA, 0, 0, width)
    with pytest.raises(ValueError, match="coulomb_velocity"):
        integrator.rk4_period(z, z, z, NOMINAL_THETA, 0.005, coulomb_velocity=width)


# --------------------------------------------------------------------------------------
# Integration: energy, convergence, kernels
# --------------------------------------------------------------------------------------
def _roll(q, dq, n_periods, tau=None, n_sub=5, dt=0.005, **friction):
    qs, vs = [], []
    for k in range(n_periods):
        t = np.zeros(3) if tau is None else tau[k]
        q, dq = integrator.rk4_period(q, dq, t, NOMINAL_THETA, dt, n_sub, **friction)
        qs.append(q)
        vs.append(dq)
    return np.array(qs), np.array(vs)


Q0 = np.array([0.0, 0.1, 0.5])
V0 = np.array([0.5, -0.5, 0.5])


def test_energy_conserved_without_friction() -> None:
    qs, vs = _roll(Q0, V0, 2000)  # 10 s
    e0 = float(total_energy(Q0, V0, NOMINAL_THETA))
    e = total_energy(qs, vs, NOMINAL_THETA)
    kinetic = e - potential_energy(qs, NOMINAL_THETA)
    # U's zero is arbitrary, so "relative" is taken against the energy actually exchanged
    # between U and T (the peak kinetic energy). RK4 (h = 1 ms) is not symplectic: its energy
    # error is O(h⁴ω⁴) per unit time; measured ~1e-9 here, a wrong term in M, C or G gives
    # errors of order 1.
    assert kinetic.max() > 10 * kinetic[0] > 0  # the arm really swings (gravity at work)
    assert np.max(np.abs(e - e0)) < 1e-8 * kinetic.max()


def test_energy_strictly_decreases_with_viscous_friction() -> None:
    visc = 5e-4
    qs, vs = _roll(Q0, V0, 2000, viscous=visc)
    e = np.concatenate([[total_energy(Q0, V0, NOMINAL_THETA)], total_energy(qs, vs, NOMINAL_THETA)])
    assert np.all(np.diff(e) < 0)
    # dE/dt = −viscous·|q̇|²; over each 5 ms period the loss matches that integral (trapezoid)
    v_all = np.concatenate([V0[None], vs])
    speed2 = np.sum(v_all**2, axis=1)
    predicted = -visc * 0.005 * 0.5 * (speed2[1:] + speed2[:-1])
    np.testing.assert_allclose(np.diff(e), predicted, rtol=0.05, atol=1e-9)


def _ivp_zoh(q0, v0, taus, dt=0.005, visc=0.0, coul=0.0, v_eps=0.01, theta=NOMINAL_THETA):
    x = np.concatenate([q0, v0])
    for tau in taus:

        def rhs(_t, s, tau=tau):
            acc = forward_dynamics(s[:3], s[3:], tau, theta, visc, coul, v_eps)
            return np.concatenate([s[3:], acc])

        x = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    return x


def test_rk4_matches_solve_ivp_and_is_fourth_order() -> None:
    rng = _rng(11)
    taus = rng.uniform(-0.05, 0.05, size=(200, 3))  # 1 s of ZOH torques
    q0, v0 = np.array([0.1, 0.2, 0.6]), np.array([1.0, -0.8, 1.5])
    x_ref = _ivp_zoh(q0, v0, taus)
    errors = []
    for n_sub in (5, 10):
        qs, vs = _roll(q0, v0, 200, tau=taus, n_sub=n_sub)
        errors.append(np.max(np.abs(np.concatenate([qs[-1], vs[-1]]) - x_ref)))
    # RK4 global error is O(h⁴): C·T·(ωh)⁴·|x| with ω ≲ 10 rad/s (the arm's fastest motion
    # here), h = 1 ms, T = 1 s gives ~1e-8; measured 7e-10. DOP853 at rtol 1e-12 is ~1e-11.
    assert errors[0] < 1e-8
    # halving h divides a 4th-order error by 2⁴ = 16 (10…22 allows for the higher-order terms
    # and the reference's own ~1e-12 error)
    assert 10 < errors[0] / errors[1] < 22


def test_parallel_and_serial_kernels_bit_identical() -> None:
    rng = _rng(12)
    n = 300
    q = _random_q(rng, (n,))
    dq = rng.normal(size=(n, 3))
    tau = rng.uniform(-0.3, 0.3, size=(n, 3))
    th = _random_theta(rng, (n,))
    visc = rng.uniform(0, 1e-3, size=(n, 3))
    coul = rng.uniform(0, 0.02, size=(n, 3))
    outs = []
    for kernel in (integrator._period_serial, integrator._period_parallel):
        q_out, dq_out = np.empty_like(q), np.empty_like(q)
        kernel(q, dq, tau, th, visc, coul, 0.01, 0.005, 5, q_out, dq_out)
        outs.append((q_out, dq_out))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
    # and the public front end (which picks the parallel kernel at n >= 256) agrees too
    q1, v1 = integrator.rk4_period(q, dq, tau, th, 0.005, 5, viscous=visc, coulomb=coul)
    np.testing.assert_array_equal(q1, outs[0][0])
    np.testing.assert_array_equal(v1, outs[0][1])
    assert not np.array_equal(q1, q)  # something moved


def test_rk4_single_substep_matches_hand_written_rk4() -> None:
    # One classical RK4 step on x' = f(x), written out here, vs the kernel with n_substeps=1.
    rng = _rng(13)
    q, v = _random_q(rng, ()), rng.normal(size=3)
    tau, th, h = rng.uniform(-0.3, 0.3, 3), _random_theta(rng, ()), 1e-3
    visc, coul = 5e-4, 0.01

    def f(x):
        return np.concatenate([x[3:], forward_dynamics(x[:3], x[3:], tau, th, visc, coul)])

    x = np.concatenate([q, v])
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    x1 = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q1, v1 = integrator.rk4_period(q, v, tau, th, h, 1, viscous=visc, coulomb=coul)
    np.testing.assert_allclose(np.concatenate([q1, v1]), x1, rtol=1e-13, atol=1e-15)


def test_rk4_period_rejects_bad_step() -> None:
    z = np.zeros(3)
    with pytest.raises(ValueError, match="dt"):
        integrator.rk4_period(z, z, z, NOMINAL_THETA, 0.0)
    with pytest.raises(ValueError, match="n_substeps"):
        integrator.rk4_period(z, z, z, NOMINAL_THETA, 0.005, 0)


# --------------------------------------------------------------------------------------
# θ from physical parameters (docs/model.md §4.2 and §4.5)
# --------------------------------------------------------------------------------------
# fmt: off
CAVUSOGLU = [1.3097e-3, 2.2638e-3, -1.4948e-4, 2.4264e-3, 9.3189e-4, 4.5615e-4,
             -1.6298e-2, -7.3755e-2]
CAV_ROTOR = [1.4919e-3, 2.2638e-3, -2.7869e-4, 2.5556e-3, 1.0611e-3, 4.5615e-4,
             -1.6298e-2, -7.3755e-2]
# fmt: on


def test_theta_matches_reference_note_tables() -> None:
    # The note prints 5 significant digits: half a unit in the last digit is ≤ 4e-4 relative
    # (θ3's −1.4948e-4 has the coarsest relative resolution, 3.3e-5 → rtol 5e-5 is generous).
    bare = PhantomParameters(tip_mass=0.0, rotor_inertia=0.0).theta()
    np.testing.assert_allclose(bare, CAVUSOGLU, rtol=5e-5)
    rotor = PhantomParameters(tip_mass=0.0).theta()
    np.testing.assert_allclose(rotor, CAV_ROTOR, rtol=5e-5)
    # reflected rotor inertia Jm η² = 1.822e-4, 1.292e-4, 1.292e-4 (θ1, θ4, θ5 up; θ3 down)
    d = rotor - bare
    np.testing.assert_allclose(d[[0, 3, 4]], [1.822e-4, 1.292e-4, 1.292e-4], rtol=3e-4)
    assert d[2] == pytest.approx(-1.292e-4, rel=3e-4)
    assert d[1] == d[5] == d[6] == d[7] == 0.0


def test_tip_mass_point_mass_formulas() -> None:
    base = PhantomParameters(tip_mass=0.0)
    l1, l2, g, m = base.l1, base.l2, base.g, 0.05
    tip = PhantomParameters(tip_mass=m).theta()
    expected = base.theta() + np.array(
        [0, m * l1**2, 0, m * l1**2, m * l2**2, m * l1 * l2, g * m * l1, g * m * l2]
    )
    np.testing.assert_allclose(tip, expected, rtol=1e-14, atol=1e-18)
    # the note: with 50 g the gravity parameters change sign to about +0.089 and +0.010 N·m
    assert tip[6] == pytest.approx(0.089, abs=5e-4)
    assert tip[7] == pytest.approx(0.010, abs=5e-4)
    # payload is the same point mass, added to the tip mass
    both = PhantomParameters(tip_mass=0.03, payload=0.02).theta()
    np.testing.assert_allclose(both, tip, rtol=1e-13)
    # and point_mass_theta is that Δθ, batched
    dm = point_mass_theta(np.array([0.0, m, 2 * m]), l1, l2, g)
    assert dm.shape == (3, 8)
    np.testing.assert_allclose(dm[1], expected - base.theta(), rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(dm[2], 2 * dm[1], rtol=1e-15)


def test_nominal_theta_is_default_parameters_and_read_only() -> None:
    np.testing.assert_array_equal(NOMINAL_THETA, PhantomParameters().theta())
    with pytest.raises(ValueError):
        NOMINAL_THETA[0] = 1.0


@pytest.mark.parametrize("field", ["m_a", "m_c", "m_be", "m_df", "tip_mass", "payload", "l1"])
def test_parameters_reject_negative_values_naming_field(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PhantomParameters(**{field: -0.01})


def test_parameters_replace_rejects_unknown_field() -> None:
    with pytest.raises(ValueError, match="bogus"):
        PhantomParameters().replace(bogus=1.0)


# --------------------------------------------------------------------------------------
# validate_theta / min_mass_eigenvalue_bound
# --------------------------------------------------------------------------------------
def test_bound_positive_for_nominal() -> None:
    th = NOMINAL_THETA
    bound = float(min_mass_eigenvalue_bound(th))
    assert bound > 0
    np.testing.assert_array_equal(validate_theta(th), th)
    # the bound is min(min_q M11, θ4, θ5, (θ4θ5 − θ6²)/θ5): check it against a 0.5° grid of M11
    q = np.linspace(-np.pi, np.pi, 721)
    qq = np.stack(np.meshgrid([0.0], q, q, indexing="ij"), axis=-1).reshape(-1, 3)
    m11_min = mass_matrix(qq, th)[:, 0, 0].min()
    schur = (th[3] * th[4] - th[5] ** 2) / th[4]
    assert bound <= m11_min + 1e-15
    assert bound == pytest.approx(min(m11_min, th[3], th[4], schur), rel=1e-6)


def test_min_m11_part_against_dense_grid() -> None:
    rng = _rng(14)
    n_theta = 60
    # mixed signs and magnitudes so the minimum lands at corners, edge vertices or (0, 0)
    t1 = rng.uniform(-1.0, 3.0, n_theta)
    t2 = rng.normal(size=n_theta)
    t35 = rng.normal(size=n_theta)
    t6 = rng.normal(scale=0.7, size=n_theta)
    big = 100.0  # θ4 = θ5 = big, so the θ4, θ5 and Schur pivots never decide the minimum
    theta = np.stack([t1, t2, t35 - big, np.full(n_theta, big), np.full(n_theta, big), t6,
                      np.zeros(n_theta), np.zeros(n_theta)], axis=-1)  # fmt: skip
    bound = min_mass_eigenvalue_bound(theta)
    assert bound.shape == (n_theta,)
    # M11 depends on q only via (c, s) = (cos q2, sin q3); a 0.25° grid over q2 ∈ [0, π],
    # q3 ∈ [−π/2, π/2] covers (c, s) ∈ [−1, 1]² including its edges and corners exactly.
    q2 = np.linspace(0.0, np.pi, 721)
    q3 = np.linspace(-np.pi / 2, np.pi / 2, 721)
    c, s = np.cos(q2)[:, None], np.sin(q3)[None, :]
    grid_min = np.array(
        [
            np.min(theta[i, 0] + t2[i] * c**2 + t35[i] * s**2 + 2 * t6[i] * c * s)
            for i in range(n_theta)
        ]
    )
    # grid min ≥ true min; it exceeds it by at most ½|∂²M11/∂q²|(Δq/2)² per axis, and
    # |∂²M11/∂q²| ≤ 2(|θ2| + |θ3+θ5| + 2|θ6|).
    grid_step = np.pi / 720
    slack = 2 * (np.abs(t2) + np.abs(t35) + 2 * np.abs(t6)) * (grid_step / 2) ** 2
    assert np.all(bound <= grid_min + 1e-12)
    assert np.all(grid_min - bound <= slack + 1e-12)
    # the sample exercises both signs of the bound
    assert (bound > 0).any() and (bound < 0).any()


def test_bound_sign_agrees_with_sampled_definiteness() -> None:
    rng = _rng(15)
    theta = NOMINAL_THETA * rng.uniform(-0.5, 2.0, size=(150, 8))
    bound = min_mass_eigenvalue_bound(theta)
    grid = np.linspace(-np.pi, np.pi, 73)  # 5°, contains q3 − q2 = ±90° and cos q2 = 0
    q = np.stack(np.meshgrid([0.0], grid, grid), axis=-1).reshape(-1, 3)
    eig_min = np.linalg.eigvalsh(mass_matrix(q[None], theta[:, None])).min(axis=(1, 2))
    # bound > 0 ⇒ M > 0 at every sampled q
    assert np.all(eig_min[bound > 0] > 0)
    # bound clearly negative ⇒ some sampled q has an indefinite M (5° grid: small margin)
    clearly = bound < -0.05 * np.abs(theta[:, :6]).max(axis=1)
    assert clearly.sum() > 20
    assert np.all(eig_min[clearly] < 0)


@pytest.mark.parametrize(
    "change",
    [
        {3: -1e-3},  # θ4 < 0: M22 < 0
        {4: -1e-3, 2: 5e-3},  # θ5 < 0: M33 < 0 (θ3 raised so θ3 + θ5 stays as before)
        {5: 0.004},  # θ6² > θ4 θ5 (min M11 stays > 0): 2×2 block indefinite at q3 − q2 = ±π/2
        {0: -0.01},  # min M11 < 0 (M11 = θ1 at q2 = π/2, q3 = 0)
    ],
)
def test_validate_theta_rejects_indefinite_mass(change: dict[int, float]) -> None:
    th = NOMINAL_THETA.copy()
    for i, v in change.items():
        th[i] = v
    assert float(min_mass_eigenvalue_bound(th)) < 0
    # the claim is real: some q gives a non-positive eigenvalue
    grid = np.linspace(-np.pi, np.pi, 91)
    q = np.stack(np.meshgrid([0.0], grid, grid), axis=-1).reshape(-1, 3)
    assert np.linalg.eigvalsh(mass_matrix(q, th)).min() < 0
    with pytest.raises(ValueError, match="positive definite"):
        validate_theta(th)
    with pytest.raises(ValueError, match="my_theta"):
        validate_theta(np.stack([NOMINAL_THETA, th]), name="my_theta")


def test_validate_theta_shape_and_finiteness() -> None:
    with pytest.raises(ValueError, match="shape"):
        validate_theta(np.ones(7))
    th = NOMINAL_THETA.copy()
    th[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        validate_theta(th)
    out = validate_theta(np.tile(NOMINAL_THETA, (2, 3, 1)))
    assert out.shape == (2, 3, 8)


def test_regressor_and_trig_returns_the_regressor_and_its_trigonometry():
    """The sines and cosines handed on with the regressor (reused by Algorithm 2's momentum
    rows) are those of q, for a batch with two leading axes, and Y is ``regressor``'s own."""
    rng = np.random.default_rng(11)
    q, v, w, a = (rng.uniform(-2.0, 2.0, size=(4, 5, 3)) for _ in range(4))
    y, trig = regressor_and_trig(q, v, w, a)
    np.testing.assert_array_equal(y, regressor(q, v, w, a))
    q2, q3 = q[..., 1], q[..., 2]
    expected = np.stack(
        [np.sin(q2), np.cos(q2), np.sin(q3), np.cos(q3), np.sin(q2 - q3), np.cos(q2 - q3)], -1
    )
    np.testing.assert_allclose(trig, expected, rtol=0, atol=5e-16)  # each ≤ 1 ulp of exact
    np.testing.assert_array_equal(regressor_trig(q), trig)
