"""The plant's RK4 control period as SIMD code over lanes of envs (``plant_math="simd"``).

The arithmetic is :func:`phantom_mmac.envs.integrator.rk4_env` with
:func:`phantom_mmac.envs.dynamics._accel` written out, operation for operation, with one
difference: sin, cos and tanh are :mod:`phantom_mmac.envs.vector_math`'s instead of libm's. A
loop calling libm does not vectorize, and those calls are most of the default plant's time;
with inlined branch-free functions the loop over the lanes of a block becomes packed code
(each vector instruction advances several envs). The results differ from the default plant at
the rounding level of those functions (≤ 1 ulp for sin and cos, ≤ 3 ulp for tanh from glibc's);
``tests/test_plant_simd.py`` bounds the effect on whole episodes.

Layout: a block of :data:`LANES` envs is one float64 array of ``N_FIELDS * LANES`` entries,
field f of lane b at ``f * LANES + b`` (state, torque, θ, friction). One array per block is what
lets the compiler vectorize without runtime aliasing checks (as in Algorithm 2's regression,
:mod:`phantom_mmac.policies.regression`). The loop over the lanes is the innermost loop (the
vectorizer only vectorizes innermost loops) and always runs all :data:`LANES` lanes, a short
last block padded with copies of its first env: so every env goes through the same vector
code whatever the batch size or its lane, and its numbers do not depend on either (tested).

The same source compiled with libm's functions (:data:`rk4_lanes_libm`) gives the default
plant's numbers to the bit: that test checks that the transcription here is exact, so that the
two plants differ by the math functions only.
"""

from __future__ import annotations

import math
import types

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT, PARALLEL_MIN_BATCH
from phantom_mmac.envs import vector_math

LANES = 8  # envs per block: one 8-wide (AVX-512) or two 4-wide (AVX2) vectors per value
# field indices of the block layout: state, torque, θ1 … θ8, viscous, Coulomb
X0, X1, X2, V0, V1, V2, T0, T1, T2 = range(9)
TH = 9
VISC = TH + 8
COUL = VISC + 3
N_FIELDS = COUL + 3
BLOCK_SIZE = N_FIELDS * LANES  # float64 entries of one block
_LANE_JIT = {**JIT, "error_model": "numpy"}  # no zero-division branch in the lane loop


# The math the lane source calls: vector_math's; the "libm" compilation rebinds these names.
_sincos, _tanh = vector_math.sincos, vector_math.tanh


@nb.njit(inline="always", **JIT)
def _libm_sincos(x):
    """(sin x, cos x) from libm, as the default plant calls them."""
    return math.sin(x), math.cos(x)


def _accel_lanes_py(x1, x2, v0, v1, v2, t0, t1, t2, block, b, v_eps):
    """:func:`phantom_mmac.envs.dynamics._accel` of lane b, θ and friction read from
    ``block``; the same operations in the same order, sin/cos/tanh from ``_sincos``/``_tanh``.
    sin(x2 − x1) and cos(x1 − x2) come from one ``_sincos(x2 − x1)``: both functions are
    exactly symmetric, and x1 − x2 = −(x2 − x1) exactly."""
    th0, th1, th2, th3 = block[TH * LANES + b], block[(TH + 1) * LANES + b], \
        block[(TH + 2) * LANES + b], block[(TH + 3) * LANES + b]  # fmt: skip
    th4, th5, th6, th7 = block[(TH + 4) * LANES + b], block[(TH + 5) * LANES + b], \
        block[(TH + 6) * LANES + b], block[(TH + 7) * LANES + b]  # fmt: skip
    s2, c2 = _sincos(x1)
    s3, c3 = _sincos(x2)
    s32, c32 = _sincos(x2 - x1)
    a = s2 * (th1 * c2 + th5 * s3)
    b_ = c3 * (th5 * c2 + (th2 + th4) * s3)
    c23 = th5 * c32
    m11 = th0 + th1 * c2 * c2 + (th2 + th4) * s3 * s3 + 2.0 * th5 * c2 * s3
    m23 = th5 * s32
    h0 = -2.0 * v0 * v1 * a + 2.0 * v0 * v2 * b_
    h1 = v0 * v0 * a + c23 * v2 * v2
    h2 = -v0 * v0 * b_ - c23 * v1 * v1
    r0 = t0 - h0 - block[VISC * LANES + b] * v0 - block[COUL * LANES + b] * _tanh(v0 / v_eps)
    r1 = t1 - h1 - th6 * c2 - block[(VISC + 1) * LANES + b] * v1 \
        - block[(COUL + 1) * LANES + b] * _tanh(v1 / v_eps)  # fmt: skip
    r2 = t2 - h2 - th7 * s3 - block[(VISC + 2) * LANES + b] * v2 \
        - block[(COUL + 2) * LANES + b] * _tanh(v2 / v_eps)  # fmt: skip
    det = th3 * th4 - m23 * m23
    return r0 / m11, (th4 * r1 - m23 * r2) / det, (th3 * r2 - m23 * r1) / det


def _rk4_lanes_py(block, v_eps, dt, n_sub):
    """All :data:`LANES` lanes of ``block`` through ``n_sub`` RK4 steps of ``dt / n_sub`` [s]
    under their constant torques: :func:`~phantom_mmac.envs.integrator.rk4_env` per lane, the
    lane loop inside the sub-step loop, the state stored back after each sub-step."""
    h = dt / n_sub
    for _ in range(n_sub):
        for b in range(LANES):
            x0, x1, x2 = block[X0 * LANES + b], block[X1 * LANES + b], block[X2 * LANES + b]
            v0, v1, v2 = block[V0 * LANES + b], block[V1 * LANES + b], block[V2 * LANES + b]
            t0, t1, t2 = block[T0 * LANES + b], block[T1 * LANES + b], block[T2 * LANES + b]
            a0, a1, a2 = _accel_lanes(x1, x2, v0, v1, v2, t0, t1, t2, block, b, v_eps)  # k1
            s0, s1, s2 = a0, a1, a2  # Σ of the stage accelerations, weights 1 2 2 1
            p0, p1, p2 = v0, v1, v2  # Σ of the stage velocities
            y1, y2 = x1 + 0.5 * h * v1, x2 + 0.5 * h * v2
            w0, w1, w2 = v0 + 0.5 * h * a0, v1 + 0.5 * h * a1, v2 + 0.5 * h * a2
            a0, a1, a2 = _accel_lanes(y1, y2, w0, w1, w2, t0, t1, t2, block, b, v_eps)  # k2
            p0, p1, p2 = p0 + 2.0 * w0, p1 + 2.0 * w1, p2 + 2.0 * w2
            s0, s1, s2 = s0 + 2.0 * a0, s1 + 2.0 * a1, s2 + 2.0 * a2
            y1, y2 = x1 + 0.5 * h * w1, x2 + 0.5 * h * w2
            w0, w1, w2 = v0 + 0.5 * h * a0, v1 + 0.5 * h * a1, v2 + 0.5 * h * a2
            a0, a1, a2 = _accel_lanes(y1, y2, w0, w1, w2, t0, t1, t2, block, b, v_eps)  # k3
            p0, p1, p2 = p0 + 2.0 * w0, p1 + 2.0 * w1, p2 + 2.0 * w2
            s0, s1, s2 = s0 + 2.0 * a0, s1 + 2.0 * a1, s2 + 2.0 * a2
            y1, y2 = x1 + h * w1, x2 + h * w2
            w0, w1, w2 = v0 + h * a0, v1 + h * a1, v2 + h * a2
            a0, a1, a2 = _accel_lanes(y1, y2, w0, w1, w2, t0, t1, t2, block, b, v_eps)  # k4
            block[X0 * LANES + b] = x0 + h / 6.0 * (p0 + w0)
            block[X1 * LANES + b] = x1 + h / 6.0 * (p1 + w1)
            block[X2 * LANES + b] = x2 + h / 6.0 * (p2 + w2)
            block[V0 * LANES + b] = v0 + h / 6.0 * (s0 + a0)
            block[V1 * LANES + b] = v1 + h / 6.0 * (s1 + a1)
            block[V2 * LANES + b] = v2 + h / 6.0 * (s2 + a2)


def _rename(func, suffix: str, **names):
    """A copy of ``func`` named ``func.__name__ + suffix`` (numba's cache key) whose global
    ``names`` are rebound: one source compiled with either set of math functions."""
    clone = types.FunctionType(func.__code__, {**func.__globals__, **names}, func.__name__ + suffix)
    clone.__qualname__ = func.__qualname__ + suffix
    return clone


_accel_lanes = nb.njit(inline="always", **_LANE_JIT)(_accel_lanes_py)
# The RK4 over lanes is compiled once, as a function of its own, and called by the kernels that
# use it (the period kernels, the plant's simd step; serial and parallel): inlined into each,
# it was compiled six times, minutes each on a fresh machine. One call per block of lanes.
rk4_lanes = nb.njit(**_LANE_JIT)(_rk4_lanes_py)
_accel_lanes_libm = nb.njit(inline="always", **_LANE_JIT)(
    _rename(_accel_lanes_py, "_libm", _sincos=_libm_sincos, _tanh=math.tanh)
)
rk4_lanes_libm = nb.njit(**_LANE_JIT)(
    _rename(_rk4_lanes_py, "_libm", _accel_lanes=_accel_lanes_libm)
)


@nb.njit(inline="always", **_LANE_JIT)
def load_lane(block, b, q, dq, t0, t1, t2, th, visc, coul):
    """Lane b of ``block`` := one env's ``q, dq (3,)``, torque ``t0 … t2`` [N·m], ``th (8,)``,
    ``visc, coul (3,)``."""
    for j in range(3):
        block[(X0 + j) * LANES + b] = q[j]
        block[(V0 + j) * LANES + b] = dq[j]
        block[(VISC + j) * LANES + b] = visc[j]
        block[(COUL + j) * LANES + b] = coul[j]
    block[T0 * LANES + b], block[T1 * LANES + b], block[T2 * LANES + b] = t0, t1, t2
    for j in range(8):
        block[(TH + j) * LANES + b] = th[j]


@nb.njit(inline="always", **_LANE_JIT)
def lane_state(block, b):
    """Lane b's angles and velocities ``(x0, x1, x2, v0, v1, v2)`` [rad, rad/s]."""
    return (
        block[X0 * LANES + b], block[X1 * LANES + b], block[X2 * LANES + b],
        block[V0 * LANES + b], block[V1 * LANES + b], block[V2 * LANES + b],
    )  # fmt: skip


def _period_py(q, dq, tau, th, visc, coul, v_eps, dt, n_sub, q_out, dq_out):
    """The batch block by block: into a block's lanes, through ``rk4_lanes``, back out."""
    n_envs = q.shape[0]
    for k in nb.prange((n_envs + LANES - 1) // LANES):
        block = np.empty(BLOCK_SIZE)
        start = k * LANES
        for b in range(LANES):
            n = start + b if start + b < n_envs else start  # pad with the block's first env
            load_lane(block, b, q[n], dq[n], tau[n, 0], tau[n, 1], tau[n, 2], th[n], visc[n],
                      coul[n])  # fmt: skip
        rk4_lanes(block, v_eps, dt, n_sub)
        for b in range(min(LANES, n_envs - start)):
            x0, x1, x2, v0, v1, v2 = lane_state(block, b)
            q_out[start + b, 0], q_out[start + b, 1], q_out[start + b, 2] = x0, x1, x2
            dq_out[start + b, 0], dq_out[start + b, 1], dq_out[start + b, 2] = v0, v1, v2


def _compile_period(suffix: str, lanes, parallel: bool):
    """``_period_py`` over the lane kernel ``lanes``, serial or over blocks on all cores."""
    return nb.njit(parallel=parallel, **_LANE_JIT)(_rename(_period_py, suffix, rk4_lanes=lanes))


_KERNELS = {
    (math_name, parallel): _compile_period(f"_{math_name}_{'parallel' if parallel else 'serial'}",
                                           lanes, parallel)
    for math_name, lanes in (("simd", rk4_lanes), ("libm", rk4_lanes_libm))
    for parallel in (False, True)
}  # fmt: skip


def rk4_lanes_period_into(
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    theta: np.ndarray,
    viscous: np.ndarray,
    coulomb: np.ndarray,
    coulomb_velocity: float,
    dt: float,
    n_substeps: int,
    q_out: np.ndarray,
    dq_out: np.ndarray,
    math_name: str = "simd",
) -> None:
    """:func:`phantom_mmac.envs.integrator.rk4_period_into` (same arguments, shapes and
    units) on lanes of envs, with ``math_name`` "simd" (:mod:`.vector_math`) or "libm" (the
    default plant's functions: the same numbers as ``rk4_period_into``)."""
    if math_name not in ("simd", "libm"):
        raise ValueError(f"math_name must be one of ['simd', 'libm'], got {math_name!r}")
    parallel = q.shape[0] >= PARALLEL_MIN_BATCH
    _KERNELS[math_name, parallel](
        q, dq, tau, theta, viscous, coulomb, coulomb_velocity, dt, n_substeps, q_out, dq_out
    )
