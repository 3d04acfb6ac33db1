"""Rigid-body model of the 3-DOF PHANToM Premium 1.5A in the paper's 8-parameter form.

    M(q) q̈ + C(q, q̇) q̇ + G(q) + τ_friction(q̇) = τ

with θ = (θ1 … θ8) entering linearly (see ``docs/model.md`` §4–5):

    M11 = θ1 + θ2 cos²q2 + (θ3 + θ5) sin²q3 + 2 θ6 cos q2 sin q3,  M22 = θ4,  M33 = θ5,
    M23 = M32 = θ6 sin(q3 − q2),  M12 = M13 = 0,  G = (0, θ7 cos q2, θ8 sin q3).

C is built from the Christoffel symbols, so Ṁ − 2C is skew-symmetric (the published C32 has
the wrong sign; the derivation gives C32 = −θ6 cos(q2 − q3) q̇2).

SI units throughout: rad, rad/s, N·m; θ1–θ6 in kg·m², θ7, θ8 in N·m. Every function takes
leading batch dimensions: ``q`` of shape ``(..., 3)``, ``theta`` of shape ``(..., 8)`` or ``(8,)``.
The equations are written once, as numba kernels over a flat batch; the public functions
broadcast and reshape around them, and the plant integrator (``integrator.py``) calls the same
kernels.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT
from phantom_mmac.envs import glibc_math

THETA_NAMES: tuple[str, ...] = tuple(f"theta{i}" for i in range(1, 9))
THETA_MEANINGS: tuple[str, ...] = (
    "Iy1 + Iy3 + Iz2 [kg m^2]",
    "Iy2 - Iz2 + m2 r2^2 + m3 l1^2 [kg m^2]",
    "Iz3 - Ix3 - Iy3 [kg m^2]",
    "Ix2 + m2 r2^2 + m3 l1^2 [kg m^2]",
    "m3 r3^2 + Ix3 [kg m^2]",
    "m3 r3 l1 [kg m^2]",
    "g (m2 r2 + m3 l1) [N m]",
    "g m3 r3 [N m]",
)
N_THETA = 8
N_JOINTS = 3
GRAVITY = 9.81  # m/s²

# --------------------------------------------------------------------------------------
# Kernels: one env, written into preallocated outputs (no allocation in the hot path).
# --------------------------------------------------------------------------------------
@nb.njit(inline="always", **JIT)
def _mass_into(q, th, out):
    c2 = math.cos(q[1])
    s3 = math.sin(q[2])
    out[0, 0] = th[0] + th[1] * c2 * c2 + (th[2] + th[4]) * s3 * s3 + 2.0 * th[5] * c2 * s3
    out[0, 1] = 0.0
    out[0, 2] = 0.0
    out[1, 0] = 0.0
    out[2, 0] = 0.0
    out[1, 1] = th[3]
    out[2, 2] = th[4]
    m23 = th[5] * math.sin(q[2] - q[1])
    out[1, 2] = m23
    out[2, 1] = m23


@nb.njit(inline="always", **JIT)
def _coriolis_into(q, dq, th, out):
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    a = s2 * (th[1] * c2 + th[5] * s3)  # ∂M11/∂q2 = −2a
    b = c3 * (th[5] * c2 + (th[2] + th[4]) * s3)  # ∂M11/∂q3 = 2b
    c23 = th[5] * math.cos(q[1] - q[2])
    out[0, 0] = -dq[1] * a + dq[2] * b
    out[0, 1] = -dq[0] * a
    out[0, 2] = dq[0] * b
    out[1, 0] = dq[0] * a
    out[1, 1] = 0.0
    out[1, 2] = c23 * dq[2]
    out[2, 0] = -dq[0] * b
    out[2, 1] = -c23 * dq[1]
    out[2, 2] = 0.0


@nb.njit(inline="always", **JIT)
def _regressor_trig(q):
    """The sines and cosines the regressor needs: (sin q2, cos q2, sin q3, cos q3,
    sin(q2 − q3), cos(q2 − q3)); computed once per q by callers assembling several regressors."""
    return (
        math.sin(q[1]),
        math.cos(q[1]),
        math.sin(q[2]),
        math.cos(q[2]),
        math.sin(q[1] - q[2]),
        math.cos(q[1] - q[2]),
    )


@nb.njit(inline="always", **JIT)
def _regressor_from_trig(trig, v, w, a, out):
    """Y with Y θ = M(q) a + C(q, v) w + G(q), ``trig`` = :func:`_regressor_trig` (q)
    (docs/model.md §5.2)."""
    s2, c2, s3, c3, s23, c23 = trig
    p12 = v[0] * w[1] + v[1] * w[0]
    p13 = v[0] * w[2] + v[2] * w[0]
    p11 = v[0] * w[0]
    for i in range(3):
        for j in range(8):
            out[i, j] = 0.0
    out[0, 0] = a[0]
    out[0, 1] = a[0] * c2 * c2 - p12 * s2 * c2
    y02 = a[0] * s3 * s3 + p13 * s3 * c3
    out[0, 2] = y02
    out[0, 4] = y02
    out[0, 5] = 2.0 * a[0] * s3 * c2 - p12 * s2 * s3 + p13 * c2 * c3
    out[1, 1] = p11 * s2 * c2
    out[1, 3] = a[1]
    out[1, 5] = -a[2] * s23 + p11 * s2 * s3 + v[2] * w[2] * c23
    out[1, 6] = c2
    out[2, 2] = -p11 * s3 * c3
    out[2, 4] = a[2] - p11 * s3 * c3
    out[2, 5] = -a[1] * s23 - p11 * c2 * c3 - v[1] * w[1] * c23
    out[2, 7] = s3


@nb.njit(inline="always", **JIT)
def _regressor_into(q, v, w, a, out):
    """Y with Y θ = M(q) a + C(q, v) w + G(q) (docs/model.md §5.2)."""
    _regressor_from_trig(_regressor_trig(q), v, w, a, out)


@nb.njit(inline="always", **JIT)
def _kinetic_gradient_from_trig(trig, v, out, unit, zero, y_c):
    """Y_k with Y_k θ = C(q, v)ᵀ v into ``out (3, 8)``: row k is vᵀ Y_C(q, v, e_k), where
    Y_C w = C(q, v) w is the regressor with a = 0 (its gravity columns dropped), so the equations
    stay written once. ``trig`` = :func:`_regressor_trig` (q); ``unit``, ``zero`` (3,) and
    ``y_c`` (3, 8) are scratch."""
    for j in range(3):
        zero[j] = 0.0
    for k in range(3):
        for j in range(3):
            unit[j] = 0.0
        unit[k] = 1.0
        _regressor_from_trig(trig, v, unit, zero, y_c)
        for p in range(6):
            out[k, p] = v[0] * y_c[0, p] + v[1] * y_c[1, p] + v[2] * y_c[2, p]
        out[k, 6] = 0.0  # no gravity in a kinetic-energy gradient
        out[k, 7] = 0.0


@nb.njit(inline="always", **JIT)
def _kinetic_gradient_into(q, v, out, unit, zero, y_c):
    """:func:`_kinetic_gradient_from_trig` at ``q``."""
    _kinetic_gradient_from_trig(_regressor_trig(q), v, out, unit, zero, y_c)


# The scalar kernels call these three (compiled once each) rather than inlining them: inlined
# into every RK4 stage of every kernel, the branch-free code took numba minutes to compile.
@nb.njit(**JIT)
def _sincos(x):
    """(sin x, cos x) [x in rad] as glibc's ``sincos``: :mod:`.glibc_math`'s code, libm's where
    that does not cover x (|x| ≥ 2.43 rad, inf, NaN)."""
    s, c, covered = glibc_math.sincos(x)
    if not covered:
        s, c = math.sin(x), math.cos(x)
    return s, c


@nb.njit(**JIT)
def _sin_and_cos(x):
    """:func:`_sincos` as glibc's separate ``sin`` and ``cos``."""
    s, c, covered = glibc_math.sin_and_cos(x)
    if not covered:
        s, c = math.sin(x), math.cos(-x)  # two arguments: LLVM does not merge them into sincos
    return s, c


@nb.njit(**JIT)
def _tanh(x):
    """glibc's tanh x (:mod:`.glibc_math`)."""
    return glibc_math.tanh(x)


@nb.njit(inline="always", **JIT)
def _accel(x1, x2, v0, v1, v2, t0, t1, t2, th, visc, coul, v_eps):
    """q̈ = M⁻¹(τ − C q̇ − G − friction) as three floats, at the angles ``x1, x2`` = q[1], q[2]
    (q̈ does not depend on q[0]), velocities ``v0 … v2`` and torques ``t0 … t2``; M is block
    diagonal (1) ⊕ (2×2), solved in closed form. Scalars in and out, so an integrator keeps its
    whole state in registers. sin, cos and tanh are glibc's bits from
    :mod:`~phantom_mmac.envs.glibc_math` (compiled once and called; the same functions on the
    default plant's SIMD lanes)."""
    s2, c2 = _sincos(x1)
    s3, c3 = _sincos(x2)
    s32, c32 = _sin_and_cos(x2 - x1)  # cos is even: cos(x1 − x2) = cos(x2 − x1) exactly
    a = s2 * (th[1] * c2 + th[5] * s3)
    b = c3 * (th[5] * c2 + (th[2] + th[4]) * s3)
    c23 = th[5] * c32
    m11 = th[0] + th[1] * c2 * c2 + (th[2] + th[4]) * s3 * s3 + 2.0 * th[5] * c2 * s3
    m23 = th[5] * s32
    # C q̇ with the Christoffel C of _coriolis_into, expanded.
    h0 = -2.0 * v0 * v1 * a + 2.0 * v0 * v2 * b
    h1 = v0 * v0 * a + c23 * v2 * v2
    h2 = -v0 * v0 * b - c23 * v1 * v1
    r0 = t0 - h0 - visc[0] * v0 - coul[0] * _tanh(v0 / v_eps)
    r1 = t1 - h1 - th[6] * c2 - visc[1] * v1 - coul[1] * _tanh(v1 / v_eps)
    r2 = t2 - h2 - th[7] * s3 - visc[2] * v2 - coul[2] * _tanh(v2 / v_eps)
    det = th[3] * th[4] - m23 * m23
    return r0 / m11, (th[4] * r1 - m23 * r2) / det, (th[3] * r2 - m23 * r1) / det


@nb.njit(inline="always", **JIT)
def _accel_into(q, dq, tau, th, visc, coul, v_eps, out):
    """:func:`_accel` of one env's arrays ``q, dq, tau (3,)`` into ``out (3,)``."""
    out[0], out[1], out[2] = _accel(
        q[1], q[2], dq[0], dq[1], dq[2], tau[0], tau[1], tau[2], th, visc, coul, v_eps
    )


# --------------------------------------------------------------------------------------
# Flat-batch kernels behind the public functions.
# --------------------------------------------------------------------------------------
@nb.njit(**JIT)
def _mass_batch(q, th, out):
    for n in range(q.shape[0]):
        _mass_into(q[n], th[n], out[n])


@nb.njit(**JIT)
def _coriolis_batch(q, dq, th, out):
    for n in range(q.shape[0]):
        _coriolis_into(q[n], dq[n], th[n], out[n])


@nb.njit(**JIT)
def _trig_batch(q, trig_out):
    for n in range(q.shape[0]):
        trig = _regressor_trig(q[n])
        for k in range(6):
            trig_out[n, k] = trig[k]


@nb.njit(**JIT)
def _regressor_batch(q, v, w, a, out, trig_out):
    for n in range(q.shape[0]):
        trig = _regressor_trig(q[n])
        for k in range(6):
            trig_out[n, k] = trig[k]
        _regressor_from_trig(trig, v[n], w[n], a[n], out[n])


@nb.njit(**JIT)
def _kinetic_gradient_batch(q, v, out):
    unit, zero, y_c = np.empty(3), np.empty(3), np.empty((3, 8))
    for n in range(q.shape[0]):
        _kinetic_gradient_into(q[n], v[n], out[n], unit, zero, y_c)


@nb.njit(**JIT)
def _accel_batch(q, dq, tau, th, visc, coul, v_eps, out):
    for n in range(q.shape[0]):
        _accel_into(q[n], dq[n], tau[n], th[n], visc[n], coul[n], v_eps, out[n])


# --------------------------------------------------------------------------------------
# Broadcasting front end.
# --------------------------------------------------------------------------------------
def _flatten(arrays: Sequence[np.ndarray], widths: Sequence[int]) -> tuple[tuple, list]:
    """Broadcast the batch dimensions of ``arrays`` (last axis of width ``widths[i]``)."""
    arrs = [np.asarray(a, dtype=np.float64) for a in arrays]
    for a, w in zip(arrs, widths, strict=True):
        if a.ndim == 0 or a.shape[-1] != w:
            raise ValueError(f"expected an array with last dimension {w}, got shape {a.shape}")
    # the common case, one batch shape for all (a policy's step), skips numpy's broadcasting
    # (broadcast_shapes and broadcast_to were about a tenth of CAC's step at n = 128)
    batch = arrs[0].shape[:-1]
    if any(a.shape[:-1] != batch for a in arrs):
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrs))
    n = math.prod(batch)
    flat = [
        np.ascontiguousarray(
            (a if a.shape[:-1] == batch else np.broadcast_to(a, batch + (w,))).reshape(n, w)
        )
        for a, w in zip(arrs, widths, strict=True)
    ]
    return batch, flat


def mass_matrix(q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Inertia matrix M(q) [kg·m²], shape ``(..., 3, 3)``; symmetric, positive definite for
    physical θ. ``q (..., 3)`` [rad], ``theta (..., 8)`` or ``(8,)``."""
    batch, (qf, tf) = _flatten((q, theta), (3, 8))
    out = np.empty((qf.shape[0], 3, 3))
    _mass_batch(qf, tf, out)
    return out.reshape(batch + (3, 3))


def coriolis_matrix(q: np.ndarray, dq: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, q̇) [N·m·s/rad] from Christoffel symbols, ``(..., 3, 3)``.

    Ṁ − 2C is skew-symmetric and C(q, q̇)ᵀ q̇ = ∂/∂q (½ q̇ᵀ M q̇)."""
    batch, (qf, vf, tf) = _flatten((q, dq, theta), (3, 3, 8))
    out = np.empty((qf.shape[0], 3, 3))
    _coriolis_batch(qf, vf, tf, out)
    return out.reshape(batch + (3, 3))


def gravity(q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Gravity torque G(q) = (0, θ7 cos q2, θ8 sin q3) [N·m], shape ``(..., 3)``."""
    q = np.asarray(q, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    batch = np.broadcast_shapes(q.shape[:-1], theta.shape[:-1])
    out = np.zeros(batch + (3,))
    out[..., 1] = theta[..., 6] * np.cos(q[..., 1])
    out[..., 2] = theta[..., 7] * np.sin(q[..., 2])
    return out


def regressor(q: np.ndarray, v: np.ndarray, w: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Regressor Y, shape ``(..., 3, 8)``, with ``Y θ = M(q) a + C(q, v) w + G(q)`` for any v, w, a.

    CAC feed-forward M q̈_d + C(q, q̇_r) q̇_d + G is ``regressor(q, dq_r, dq_des, ddq_des)``;
    Slotine–Li is ``regressor(q, dq, dq_r, ddq_r)``; inverse dynamics ``regressor(q, dq, dq, ddq)``.
    """
    return regressor_and_trig(q, v, w, a)[0]


def regressor_and_trig(
    q: np.ndarray, v: np.ndarray, w: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`regressor` ``(..., 3, 8)`` and the trigonometric functions of q it used,
    ``(..., 6)``: sin q2, cos q2, sin q3, cos q3, sin(q2 − q3), cos(q2 − q3) — for callers that
    assemble more regressors at the same q (Algorithm 2's momentum rows) without computing them
    again."""
    batch, (qf, vf, wf, af) = _flatten((q, v, w, a), (3, 3, 3, 3))
    out = np.empty((qf.shape[0], 3, 8))
    trig = np.empty((qf.shape[0], 6))
    _regressor_batch(qf, vf, wf, af, out, trig)
    return out.reshape(batch + (3, 8)), trig.reshape(batch + (6,))


def regressor_trig(q: np.ndarray) -> np.ndarray:
    """The trigonometric functions of q ``(..., 3)`` the regressor needs, ``(..., 6)``, as
    :func:`regressor_and_trig` returns them (the same compiled arithmetic)."""
    batch, (qf,) = _flatten((q,), (3,))
    trig = np.empty((qf.shape[0], 6))
    _trig_batch(qf, trig)
    return trig.reshape(batch + (6,))


def momentum_regressor(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``Y_p (..., 3, 8)`` with ``Y_p θ = M(q) v`` (the generalized momentum for v = q̇)."""
    zeros = np.zeros_like(np.asarray(v, dtype=np.float64))
    y = regressor(q, zeros, zeros, v)
    y[..., 6:] = 0.0  # drop the gravity columns: only the inertial part is wanted
    return y


def kinetic_gradient_regressor(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``Y_k (..., 3, 8)`` with ``Y_k θ = C(q, v)ᵀ v = ∂/∂q (½ vᵀ M(q) v)``.

    Row k is ``vᵀ Y_C(q, v, e_k)``, where ``Y_C w = C(q, v) w``: built from the one regressor
    (one compiled pass, :func:`_kinetic_gradient_into`).
    """
    batch, (qf, vf) = _flatten((q, v), (3, 3))
    out = np.empty((qf.shape[0], 3, 8))
    _kinetic_gradient_batch(qf, vf, out)
    return out.reshape(batch + (3, 8))


def friction_torque(
    dq: np.ndarray,
    viscous: np.ndarray | float = 0.0,
    coulomb: np.ndarray | float = 0.0,
    coulomb_velocity: float = 0.01,
) -> np.ndarray:
    """Joint friction [N·m]: ``viscous·q̇ + coulomb·tanh(q̇ / coulomb_velocity)``, ``(..., 3)``.

    The tanh keeps the Coulomb term smooth (a sign function would make the right-hand side
    discontinuous at q̇ = 0); fixed-step RK4 is accurate when a sub-step is small against the
    friction time constant M·coulomb_velocity/coulomb."""
    dq = np.asarray(dq, dtype=np.float64)
    return np.asarray(viscous) * dq + np.asarray(coulomb) * np.tanh(dq / coulomb_velocity)


def forward_dynamics(
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    theta: np.ndarray,
    viscous: np.ndarray | float = 0.0,
    coulomb: np.ndarray | float = 0.0,
    coulomb_velocity: float = 0.01,
) -> np.ndarray:
    """Joint acceleration q̈ [rad/s²], ``(..., 3)``, from M q̈ + C q̇ + G + friction = τ.

    ``tau (..., 3)`` [N·m]; ``viscous`` [N·m·s/rad], ``coulomb`` [N·m]: scalars or ``(..., 3)``."""
    if coulomb_velocity <= 0:
        raise ValueError(f"coulomb_velocity must be > 0 rad/s, got {coulomb_velocity}")
    visc = np.broadcast_to(np.asarray(viscous, dtype=np.float64), np.shape(dq))
    coul = np.broadcast_to(np.asarray(coulomb, dtype=np.float64), np.shape(dq))
    batch, (qf, vf, tf, thf, vif, cof) = _flatten(
        (q, dq, tau, theta, visc, coul), (3, 3, 3, 8, 3, 3)
    )
    out = np.empty((qf.shape[0], 3))
    _accel_batch(qf, vf, tf, thf, vif, cof, float(coulomb_velocity), out)
    return out.reshape(batch + (3,))


def potential_energy(q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """U(q) = θ7 sin q2 − θ8 cos q3 [J], so that ∂U/∂q = G(q); shape ``(...)``."""
    q = np.asarray(q, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    return theta[..., 6] * np.sin(q[..., 1]) - theta[..., 7] * np.cos(q[..., 2])


def total_energy(q: np.ndarray, dq: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Kinetic plus potential energy ½ q̇ᵀ M q̇ + U(q) [J], shape ``(...)``."""
    dq = np.asarray(dq, dtype=np.float64)
    m = mass_matrix(q, theta)
    return 0.5 * np.einsum("...i,...ij,...j->...", dq, m, dq) + potential_energy(q, theta)


def min_mass_eigenvalue_bound(theta: np.ndarray) -> np.ndarray:
    """Exact minimum over all q of the two pivots that decide M(q) > 0, shape ``(...)``.

    M is positive definite for every q iff min_q M11 > 0 and θ4 > 0, θ5 > 0, θ4 θ5 > θ6²
    (the 2×2 block's determinant is θ4 θ5 − θ6² sin²(q3 − q2)). M11 is a quadratic form in
    (c, s) = (cos q2, sin q3) over the box [−1, 1]², minimised exactly on its interior critical
    point and edges. Returns min(min M11, θ4, θ5, (θ4 θ5 − θ6²)/θ5); positive iff M(q) > 0 ∀q.
    """
    th = np.asarray(theta, dtype=np.float64)
    t1, t2, t5, t6 = th[..., 0], th[..., 1], th[..., 4], th[..., 5]
    t35 = th[..., 2] + th[..., 4]
    ones = np.ones_like(t1)

    def m11(c, s):
        return t1 + t2 * c * c + t35 * s * s + 2.0 * t6 * c * s

    def edge_minimisers(quad, lin):
        """Points of [−1, 1] that may minimise quad·x² + 2·lin·x: the vertex and both ends."""
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(quad > 0, np.clip(-lin / np.where(quad > 0, quad, 1.0), -1, 1), 1)
        return (vertex, -ones, ones)

    values = [t1]  # (c, s) = (0, 0), the only interior critical point
    for sign in (-1.0, 1.0):
        values += [m11(sign * ones, s) for s in edge_minimisers(t35, sign * t6)]  # c = ±1
        values += [m11(c, sign * ones) for c in edge_minimisers(t2, sign * t6)]  # s = ±1
    min_m11 = np.min(np.stack(values), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        schur = np.where(t5 > 0, (th[..., 3] * t5 - t6 * t6) / t5, -np.inf)
    return np.minimum.reduce([min_m11, th[..., 3], t5, schur])


def validate_theta(theta: np.ndarray, name: str = "theta") -> np.ndarray:
    """Return ``theta`` as a float64 ``(..., 8)`` array, or raise ``ValueError`` naming ``name``
    if it has the wrong shape, is not finite, or gives an M(q) that is not positive definite."""
    th = np.asarray(theta, dtype=np.float64)
    if th.ndim == 0 or th.shape[-1] != N_THETA:
        raise ValueError(f"{name} must have shape (8,) or (..., 8), got {th.shape}")
    if not np.all(np.isfinite(th)):
        raise ValueError(f"{name} must be finite, got {th}")
    if np.any(min_mass_eigenvalue_bound(th) <= 0):
        raise ValueError(
            f"{name} gives an inertia matrix M(q) that is not positive definite for every q "
            "(need min M11 > 0, theta4 > 0, theta5 > 0, theta4*theta5 > theta6**2)"
        )
    return th


# --------------------------------------------------------------------------------------
# Physical parameters.
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class PhantomParameters:
    """Physical parameters of Cavusoglu's five-body PHANToM 1.5 model (SI).

    Defaults: the published values (docs/model.md §3.3, sources S1/S2), plus the reflected
    rotor inertia ``rotor_inertia · gear_ratio²`` (Maxon RE 25, 1.03e-6 kg·m²; cable ratios
    13.3 / 11.2 / 11.2), plus a point mass ``tip_mass`` at the end of the forearm standing for
    the standard gimbal and stylus. The tip mass is an assumption: the paper's robot carried the
    gimbal, and with less than 33 g there, joint 3 is not stable at 200 Hz with the paper's K_D
    (docs/model.md §7.4). ``payload`` is extra mass at the same point (a carried load).
    """

    l1: float = 0.215  # upper-arm length [m]
    l2: float = 0.170  # forearm length [m]
    l3: float = 0.0325  # crank length [m]
    l5: float = -0.0368  # upper arm + drum COM offset along the arm [m] (counterweight)
    l6: float = 0.0527  # crank + drum COM offset along −w [m]
    m_a: float = 0.0202  # forearm [kg]
    m_c: float = 0.0249  # coupler rod [kg]
    m_be: float = 0.2359  # upper arm + joint-2 drum [kg]
    m_df: float = 0.1906  # crank + joint-3 drum [kg]
    I_a: tuple[float, float, float] = (0.4864e-4, 0.001843e-4, 0.4864e-4)  # xx, yy, zz at COM
    I_c: tuple[float, float, float] = (0.959e-4, 0.959e-4, 0.0051e-4)  # at COM
    I_be: tuple[float, float, float] = (11.09e-4, 10.06e-4, 0.591e-4)  # about the pivot
    I_df: tuple[float, float, float] = (7.11e-4, 0.629e-4, 6.246e-4)  # about the pivot
    I_base_yy: float = 11.87e-4  # [kg m²]
    rotor_inertia: float = 1.03e-6  # Maxon RE 25 rotor [kg m²]
    gear_ratios: tuple[float, float, float] = (13.3, 11.2, 11.2)
    tip_mass: float = 0.05  # gimbal + stylus point mass at the forearm end [kg] (assumption)
    payload: float = 0.0  # extra point mass at the same place [kg]
    g: float = GRAVITY

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = np.asarray(getattr(self, field.name), dtype=np.float64)
            if not np.all(np.isfinite(value)):
                raise ValueError(f"PhantomParameters.{field.name} must be finite, got {value}")
        positive = ("l1", "l2", "l3", "m_a", "m_c", "m_be", "m_df", "g")
        nonneg = ("tip_mass", "payload", "rotor_inertia", "I_base_yy")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"PhantomParameters.{name} must be > 0, got {getattr(self, name)}")
        for name in nonneg:
            if getattr(self, name) < 0:
                raise ValueError(
                    f"PhantomParameters.{name} must be >= 0, got {getattr(self, name)}"
                )
        for name in ("I_a", "I_c", "I_be", "I_df", "gear_ratios"):
            if len(getattr(self, name)) != 3 or min(getattr(self, name)) < 0:
                raise ValueError(f"PhantomParameters.{name} must be 3 non-negative numbers")

    def theta(self) -> np.ndarray:
        """The 8 parameters θ1…θ8 (SI) by the exact mapping of docs/model.md §4.2."""
        l1, l2, l3 = self.l1, self.l2, self.l3
        ra, rc = l2 / 2.0, l1 / 2.0  # Cavusoglu's COM positions of forearm and coupler rod
        iax, iay, iaz = self.I_a
        icx, icy, icz = self.I_c
        ibx, iby, ibz = self.I_be
        idx, idy, idz = self.I_df
        jm = self.rotor_inertia * np.asarray(self.gear_ratios) ** 2
        theta = np.array(
            [
                self.I_base_yy + ibz + icz + iay + idy + jm[0],
                iby - ibz + icy - icz + self.m_a * l1**2 + self.m_c * rc**2,
                (iaz - iax - iay) + (idz - idx - idy) - jm[2],
                ibx + icx + self.m_a * l1**2 + self.m_c * rc**2 + jm[1],
                iax + idx + self.m_a * ra**2 + self.m_c * l3**2 + jm[2],
                self.m_a * l1 * ra + self.m_c * l3 * rc,
                self.g * (self.m_a * l1 + self.m_c * rc + self.m_be * self.l5),
                self.g * (self.m_a * ra + self.m_c * l3 - self.m_df * self.l6),
            ]
        )
        return theta + point_mass_theta(self.tip_mass + self.payload, l1, l2, self.g)

    def replace(self, **changes: float) -> PhantomParameters:
        """A copy with some fields changed (validated)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(
                f"unknown PhantomParameters field(s) {unknown}; known: {sorted(names)}"
            )
        return dataclasses.replace(self, **changes)


def point_mass_theta(
    mass: np.ndarray | float, l1: float = 0.215, l2: float = 0.170, g: float = GRAVITY
) -> np.ndarray:
    """Change of θ caused by a point mass [kg] at the forearm end, shape ``mass.shape + (8,)``.

    θ2, θ4 += m l1²; θ5 += m l2²; θ6 += m l1 l2; θ7 += g m l1; θ8 += g m l2 (θ1, θ3 unchanged)."""
    m = np.asarray(mass, dtype=np.float64)[..., None]
    unit = np.array([0.0, l1**2, 0.0, l1**2, l2**2, l1 * l2, g * l1, g * l2])
    return m * unit


NOMINAL_PARAMETERS = PhantomParameters()
NOMINAL_THETA: np.ndarray = NOMINAL_PARAMETERS.theta()
NOMINAL_THETA.setflags(write=False)
