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

from phantom_mmac._numba import INLINE_JIT, JIT
from phantom_mmac.envs import portable_math
from phantom_mmac.envs.lane_block import (
    BLOCK_SIZE,
    COUL,
    LANE_JIT,
    LANES,
    T0,
    T1,
    T2,
    TH,
    VISC,
    Y1,
    Y2,
    A,
    F,
    W,
    lane_of,
    load_lane,
)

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
    _, c2, s3, _, s23, _ = _regressor_trig(q)
    out[0, 0] = th[0] + th[1] * c2 * c2 + (th[2] + th[4]) * s3 * s3 + 2.0 * th[5] * c2 * s3
    out[0, 1] = 0.0
    out[0, 2] = 0.0
    out[1, 0] = 0.0
    out[2, 0] = 0.0
    out[1, 1] = th[3]
    out[2, 2] = th[4]
    m23 = -th[5] * s23  # θ6 sin(q3 − q2): sin is odd to the bit
    out[1, 2] = m23
    out[2, 1] = m23


@nb.njit(inline="always", **JIT)
def _coriolis_into(q, dq, th, out):
    s2, c2, s3, c3, _, cos23 = _regressor_trig(q)
    a = s2 * (th[1] * c2 + th[5] * s3)  # ∂M11/∂q2 = −2a
    b = c3 * (th[5] * c2 + (th[2] + th[4]) * s3)  # ∂M11/∂q3 = 2b
    c23 = th[5] * cos23
    out[0, 0] = -dq[1] * a + dq[2] * b
    out[0, 1] = -dq[0] * a
    out[0, 2] = dq[0] * b
    out[1, 0] = dq[0] * a
    out[1, 1] = 0.0
    out[1, 2] = c23 * dq[2]
    out[2, 0] = -dq[0] * b
    out[2, 1] = -c23 * dq[1]
    out[2, 2] = 0.0


# Called, not inlined: every kernel of M, C and the regressors would carry three sincos.
@nb.njit(**JIT)
def _regressor_trig(q):
    """The sines and cosines the regressor needs: (sin q2, cos q2, sin q3, cos q3,
    sin(q2 − q3), cos(q2 − q3)) of ``q (3,)`` [rad] (:mod:`.portable_math`); computed once per q
    by callers assembling several regressors."""
    s2, c2 = portable_math.sincos(q[1])
    s3, c3 = portable_math.sincos(q[2])
    s23, c23 = portable_math.sincos(q[1] - q[2])
    return s2, c2, s3, c3, s23, c23


@nb.njit(**INLINE_JIT)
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


@nb.njit(inline="always", **LANE_JIT)
def _accel_lane(block, b, x1, x2, v0, v1, v2):
    """q̈ = M⁻¹(τ − C q̇ − G − friction) of lane b of ``block`` (θ, torque, friction and the
    Coulomb factors F read from it) as three floats [rad/s²], at the angles ``x1, x2`` = q[1],
    q[2] [rad] (q̈ does not depend on q[0]) and velocities ``v0 … v2`` [rad/s]. M is block
    diagonal (1) ⊕ (2×2), solved in closed form. Branch-free (sin and cos from
    :mod:`.portable_math`), so a loop over the lanes is packed code."""
    th0, th1, th2, th3 = block[TH * LANES + b], block[(TH + 1) * LANES + b], \
        block[(TH + 2) * LANES + b], block[(TH + 3) * LANES + b]  # fmt: skip
    th4, th5, th6, th7 = block[(TH + 4) * LANES + b], block[(TH + 5) * LANES + b], \
        block[(TH + 6) * LANES + b], block[(TH + 7) * LANES + b]  # fmt: skip
    s2, c2 = portable_math.sincos(x1)
    s3, c3 = portable_math.sincos(x2)
    # sin and cos of q3 − q2 by the difference identities: a third of the trigonometry saved,
    # at an absolute error of a few ulp (the coupling limits keep q3 − q2 away from 0)
    s32 = s3 * c2 - c3 * s2
    c32 = c3 * c2 + s3 * s2
    a = s2 * (th1 * c2 + th5 * s3)
    b_ = c3 * (th5 * c2 + (th2 + th4) * s3)
    c23 = th5 * c32
    m11 = th0 + th1 * c2 * c2 + (th2 + th4) * s3 * s3 + 2.0 * th5 * c2 * s3
    m23 = th5 * s32
    # C q̇ with the Christoffel C of _coriolis_into, expanded
    h0 = -2.0 * v0 * v1 * a + 2.0 * v0 * v2 * b_
    h1 = v0 * v0 * a + c23 * v2 * v2
    h2 = -v0 * v0 * b_ - c23 * v1 * v1
    r0 = block[T0 * LANES + b] - h0 - block[VISC * LANES + b] * v0 \
        - block[COUL * LANES + b] * block[F * LANES + b]  # fmt: skip
    r1 = block[T1 * LANES + b] - h1 - th6 * c2 - block[(VISC + 1) * LANES + b] * v1 \
        - block[(COUL + 1) * LANES + b] * block[(F + 1) * LANES + b]  # fmt: skip
    r2 = block[T2 * LANES + b] - h2 - th7 * s3 - block[(VISC + 2) * LANES + b] * v2 \
        - block[(COUL + 2) * LANES + b] * block[(F + 2) * LANES + b]  # fmt: skip
    inv_det = 1.0 / (th3 * th4 - m23 * m23)
    return r0 / m11, (th4 * r1 - m23 * r2) * inv_det, (th3 * r2 - m23 * r1) * inv_det


# Called, not inlined: numba inlining it added half a second to accel_lanes' cold compile.
@nb.njit(**LANE_JIT)
def _coulomb_factors(block, inv_v_eps):
    """The Coulomb factors tanh(q̇ / v_eps) of every joint and lane: the velocities W
    [rad/s] in, the factors F out. A joint whose every lane is at or beyond
    :data:`~.portable_math.TANH_SATURATION` · v_eps (fast: a falling arm) or at zero (at rest)
    takes ±1 or ±0 without the polynomial: tanh is exactly those there, so the bits are the
    same, and up to half a stage's arithmetic (tanh's) is saved."""
    first, last = 3, 0  # the joints from first to last - 1 need the polynomial
    for j in range(3):
        saturated, at_rest = True, True
        for b in range(LANES):  # left at the first lane that needs the polynomial
            v = block[(W + j) * LANES + b]
            saturated = saturated and abs(v * inv_v_eps) >= portable_math.TANH_SATURATION
            at_rest = at_rest and v == 0.0
            if not (saturated or at_rest):
                break
        if saturated or at_rest:
            for b in range(LANES):
                v = block[(W + j) * LANES + b]
                block[(F + j) * LANES + b] = math.copysign(1.0 if saturated else 0.0, v)
        else:
            first, last = min(first, j), j + 1
    # one loop over those joints' lanes, bounds known only at run time and unsigned indices (no
    # negative-index wrap-around): LLVM vectorizes it (a loop of at most LANES iterations, or
    # of a constant count, it would unroll into scalar code instead)
    velocity_at, factor_at = np.uint64(W * LANES), np.uint64(F * LANES)
    for i in range(first * LANES, last * LANES):
        k = np.uint64(i)
        block[factor_at + k] = portable_math.tanh(block[velocity_at + k] * inv_v_eps)


# Compiled once and called (four times per RK4 sub-step): inlined into each stage, the four
# copies of the branch-free math made the RK4 a single loop that took LLVM 20 s to compile.
@nb.njit(**LANE_JIT)
def accel_lanes(block, v_eps):
    """The accelerations of every lane of ``block`` (:mod:`.lane_block`) at its stage angles
    ``Y1, Y2`` and velocities ``W`` into the fields ``A`` [rad/s²]; ``v_eps`` [rad/s] is the
    width of the smooth Coulomb term. The one formula of the forward dynamics: the plant's RK4
    evaluates its stages with it and :func:`forward_dynamics` calls it too."""
    inv_v_eps = 1.0 / v_eps  # multiplications in the lane loops, not divisions
    _coulomb_factors(block, inv_v_eps)
    for b in range(LANES):
        a0, a1, a2 = _accel_lane(
            block, b, block[Y1 * LANES + b], block[Y2 * LANES + b], block[W * LANES + b],
            block[(W + 1) * LANES + b], block[(W + 2) * LANES + b],
        )  # fmt: skip
        block[A * LANES + b], block[(A + 1) * LANES + b], block[(A + 2) * LANES + b] = \
            a0, a1, a2  # fmt: skip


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


@nb.njit(**LANE_JIT)
def _accel_batch(q, dq, tau, th, visc, coul, v_eps, out):
    n_envs = q.shape[0]
    block = np.empty(BLOCK_SIZE)
    for start in range(0, n_envs, LANES):
        for b in range(LANES):
            n = lane_of(start, b, n_envs)
            load_lane(block, b, q[n], dq[n], tau[n, 0], tau[n, 1], tau[n, 2], th[n], visc[n],
                      coul[n])  # fmt: skip
            block[Y1 * LANES + b], block[Y2 * LANES + b] = q[n, 1], q[n, 2]
            for j in range(3):
                block[(W + j) * LANES + b] = dq[n, j]
        accel_lanes(block, v_eps)
        for b in range(min(LANES, n_envs - start)):
            for j in range(3):
                out[start + b, j] = block[(A + j) * LANES + b]


# --------------------------------------------------------------------------------------
# Broadcasting front end.
# --------------------------------------------------------------------------------------
def _flatten(arrays: Sequence[np.ndarray], widths: Sequence[int]) -> tuple[tuple, list]:
    """Broadcast the batch dimensions of ``arrays`` (last axis of width ``widths[i]``)."""
    first = arrays[0]
    if type(first) is np.ndarray and first.ndim == 2:
        # a policy's step: (n, w) float64 arrays of one n, passed on as they are (contiguous)
        n = first.shape[0]
        if all(
            type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n, w)
            for a, w in zip(arrays, widths, strict=True)
        ):
            return (n,), [np.ascontiguousarray(a) for a in arrays]
    arrs = [np.asarray(a, dtype=np.float64) for a in arrays]
    for a, w in zip(arrs, widths, strict=True):
        if a.ndim == 0 or a.shape[-1] != w:
            raise ValueError(f"expected an array with last dimension {w}, got shape {a.shape}")
    # one batch shape for all skips numpy's broadcasting (broadcast_shapes and broadcast_to
    # were about a tenth of CAC's step at n = 128)
    batch = arrs[0].shape[:-1]
    if any(a.shape[:-1] != batch for a in arrs):
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrs))
    n = math.prod(batch)
    # a broadcast is copied, also where it is contiguous (one row): a view of it is read-only,
    # another numba type, and the kernels would be compiled for both
    flat = [
        np.ascontiguousarray(a.reshape(n, w))
        if a.shape[:-1] == batch
        else np.broadcast_to(a, batch + (w,)).reshape(n, w).copy()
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
    if len(batch) == 1:  # already of its shape
        return out, trig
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


COULOMB_WIDTH_RANGE = "a finite number >= 1e-300 rad/s (its inverse must be finite)"


def coulomb_width_ok(coulomb_velocity: float) -> bool:
    """Whether ``coulomb_velocity`` [rad/s] is a width the kernels take: the stages multiply by
    its inverse, which must be finite and > 0 (an inf inverse would make 0 · inf = NaN)."""
    v = float(coulomb_velocity)
    return math.isfinite(v) and v >= 1e-300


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
    if not coulomb_width_ok(coulomb_velocity):
        raise ValueError(f"coulomb_velocity must be {COULOMB_WIDTH_RANGE}, got {coulomb_velocity}")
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
