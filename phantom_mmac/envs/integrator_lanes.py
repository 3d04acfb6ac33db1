"""The plant's RK4 control period as SIMD code over lanes of envs: two kernels.

:func:`rk4_lanes` (``plant_math="simd"``) is :func:`phantom_mmac.envs.integrator.rk4_env`
with :func:`phantom_mmac.envs.dynamics._accel` written out, operation for operation, with one
difference: sin, cos and tanh are :mod:`phantom_mmac.envs.vector_math`'s instead of libm's. A
loop calling libm does not vectorize, and those calls are most of the default plant's time;
with inlined branch-free functions the loop over the lanes of a block becomes packed code
(each vector instruction advances several envs). The results differ from the default plant at
the rounding level of those functions (≤ 1 ulp for sin and cos, ≤ 3 ulp for tanh from glibc's);
``tests/test_plant_simd.py`` bounds the effect on whole episodes. Compiled with libm's
functions, the same source gives the default plant's numbers to the bit (a test): the
transcription is exact, so the two plants differ by the math functions only.

:func:`rk4_lanes_split` is the default plant on lanes (``plant_math="libm"``, batches of
``plant.LIBM_LANES_MIN_BATCH`` envs or more), with the default's numbers to the bit: its tanh
and its sin and cos are :mod:`~phantom_mmac.envs.glibc_math`'s (glibc's bits, packed code);
each RK4 stage is split into a packed loop for the sines and cosines (and a loop that calls
libm for the rare lane with an angle beyond ±2.43 rad) and a packed loop for the rest, the
stage values waiting in the block in between. Both come in two copies, picked per block and
stage by a scan of its lanes: the sin/cos pass computing every branch for q3 − q2, or only the
table branch where every lane's q3 − q2 takes it; the stage loop with glibc's tanh for the
friction, or with ±1 where every lane moves beyond tanh's saturation. The same numbers either
way, as the copies compute the branch the full code would select.

Layout: a block of :data:`LANES` envs is one float64 array of ``N_FIELDS * LANES`` entries,
field f of lane b at ``f * LANES + b`` (state, torque, θ, friction, the split kernel's stage
values). One array per block is what lets the compiler vectorize without runtime aliasing
checks (as in Algorithm 2's regression, :mod:`phantom_mmac.policies.regression`). The loop over
the lanes is the innermost loop (the vectorizer only vectorizes innermost loops) and always
runs all :data:`LANES` lanes, a short last block padded with copies of its first env: so every
env goes through the same vector code whatever the batch size or its lane, and its numbers do
not depend on either (tested).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT, PARALLEL_MIN_BATCH, prefer_no_gather, variant
from phantom_mmac.envs import dynamics, glibc_math, vector_math

LANES = 8  # envs per block: one 8-wide (AVX-512) or two 4-wide (AVX2) vectors per value
# field indices of the block layout: state, torque, θ1 … θ8, viscous, Coulomb
X0, X1, X2, V0, V1, V2, T0, T1, T2 = range(9)
TH = 9
VISC = TH + 8
COUL = VISC + 3
# the default's lane kernel's stage values, kept in the block between its loops: a stage's
# angles q2, q3 and velocities, the sums of the stage accelerations and velocities, and the
# sines and cosines of the stage angles (sin q2, cos q2, sin q3, cos q3, sin(q3 − q2),
# cos(q3 − q2))
Y1 = COUL + 3
Y2 = Y1 + 1
W = Y2 + 1
S = W + 3
P = S + 3
TRIG = P + 3
COVERED = TRIG + 6  # 1.0 where glibc_math covered all three angles, else 0.0
N_FIELDS = COVERED + 1
BLOCK_SIZE = N_FIELDS * LANES  # float64 entries of one block
_LANE_JIT = {**JIT, "error_model": "numpy"}  # no zero-division branch in the lane loop


# The math the simd lane source calls (the default's lane kernel calls glibc_math's)
_sincos, _tanh = vector_math.sincos, vector_math.tanh


def _accel_lanes_py(x1, x2, v0, v1, v2, t0, t1, t2, block, b, v_eps):
    """:func:`phantom_mmac.envs.dynamics._accel` of lane b, θ and friction read from
    ``block``; the same operations in the same order, sin/cos/tanh from ``_sincos``/``_tanh``.
    sin(x2 − x1) and cos(x1 − x2) come from one ``_sincos(x2 − x1)``: both functions are
    exactly symmetric, and x1 − x2 = −(x2 − x1) exactly."""
    s2, c2 = _sincos(x1)
    s3, c3 = _sincos(x2)
    s32, c32 = _sincos(x2 - x1)
    return _accel_trig(s2, c2, s3, c3, s32, c32, v0, v1, v2, t0, t1, t2, block, b, v_eps)


def _accel_trig_py(s2, c2, s3, c3, s32, c32, v0, v1, v2, t0, t1, t2, block, b, v_eps):
    """:func:`_accel_lanes_py` from the sines and cosines of q2, q3 and q3 − q2."""
    th0, th1, th2, th3 = block[TH * LANES + b], block[(TH + 1) * LANES + b], \
        block[(TH + 2) * LANES + b], block[(TH + 3) * LANES + b]  # fmt: skip
    th4, th5, th6, th7 = block[(TH + 4) * LANES + b], block[(TH + 5) * LANES + b], \
        block[(TH + 6) * LANES + b], block[(TH + 7) * LANES + b]  # fmt: skip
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


def _trig_lanes_py(block):
    """glibc's sin and cos of every lane's stage angles (fields Y1, Y2: q2, q3) and of their
    difference into the TRIG fields, as :func:`~phantom_mmac.envs.dynamics._accel`
    computes them: :mod:`.glibc_math` in a packed loop, then libm for a lane where that does
    not cover an angle (|angle| ≥ 2.43 rad; rare, a loop of tests)."""
    prefer_no_gather()  # the table rows lane by lane
    for b in range(LANES):
        x1, x2 = block[Y1 * LANES + b], block[Y2 * LANES + b]
        s2, c2, covered2 = glibc_math.sincos(x1)
        s3, c3, covered3 = glibc_math.sincos(x2)
        s32, c32, covered32 = _difference_sin_cos(x2 - x1)  # noqa: F821 (a variant's)
        block[TRIG * LANES + b], block[(TRIG + 1) * LANES + b] = s2, c2
        block[(TRIG + 2) * LANES + b], block[(TRIG + 3) * LANES + b] = s3, c3
        block[(TRIG + 4) * LANES + b], block[(TRIG + 5) * LANES + b] = s32, c32
        block[COVERED * LANES + b] = 1.0 if covered2 & covered3 & covered32 else 0.0
    for b in range(LANES):
        if block[COVERED * LANES + b] == 0.0:
            x1, x2 = block[Y1 * LANES + b], block[Y2 * LANES + b]
            block[TRIG * LANES + b], block[(TRIG + 1) * LANES + b] = dynamics._sincos(x1)
            block[(TRIG + 2) * LANES + b], block[(TRIG + 3) * LANES + b] = dynamics._sincos(x2)
            block[(TRIG + 4) * LANES + b], block[(TRIG + 5) * LANES + b] = \
                dynamics._sin_and_cos(x2 - x1)  # fmt: skip


def _differences_in_table_py(block):
    """Whether every lane's q3 − q2 of the stage (fields Y2 − Y1, as the pass computes it)
    lies where glibc's sin and cos are its table at x alone (glibc_math.table_sin_cos): in the
    Monte Carlo's episodes and the benchmark's, nearly every block (the coupling limits keep
    q3 − q2 within 0.47–1.11 rad there)."""
    for b in range(LANES):
        d = abs(block[Y2 * LANES + b] - block[Y1 * LANES + b])
        if not (d >= glibc_math.TABLE_FROM and d < glibc_math.TABLE_BELOW):  # NaN: not
            return False
    return True


def _stage_trig_py(block):
    """The stage's sines and cosines (:func:`_trig_lanes_py`), from the pass whose q3 − q2
    computes only the table branch where every lane's difference takes it (the kernel 1.08–1.19×
    on the benchmark's states: ``sin_and_cos`` computes three branches and two table rows)."""
    if _differences_in_table(block):
        _trig_lanes_table(block)
    else:
        _trig_lanes(block)


def _stage_accel_py(block, b, w0, w1, w2, v_eps):
    """q̈ of lane b at its stage velocities ``w0 … w2``, from the TRIG fields."""
    return _accel_trig(
        block[TRIG * LANES + b], block[(TRIG + 1) * LANES + b], block[(TRIG + 2) * LANES + b],
        block[(TRIG + 3) * LANES + b], block[(TRIG + 4) * LANES + b],
        block[(TRIG + 5) * LANES + b], w0, w1, w2, block[T0 * LANES + b],
        block[T1 * LANES + b], block[T2 * LANES + b], block, b, v_eps,
    )  # fmt: skip


def _k1_lanes_py(block, h, v_eps):
    """RK4 stage k1 of every lane (at the sub-step's start: fields X, V, TRIG): its
    accelerations and velocities start the sums S and P; k2's angles and velocities into Y, W."""
    for b in range(LANES):
        v0, v1, v2 = block[V0 * LANES + b], block[V1 * LANES + b], block[V2 * LANES + b]
        a0, a1, a2 = _stage_accel(block, b, v0, v1, v2, v_eps)  # noqa: F821 (_stage_loops)
        block[S * LANES + b], block[(S + 1) * LANES + b], block[(S + 2) * LANES + b] = \
            a0, a1, a2  # fmt: skip
        block[P * LANES + b], block[(P + 1) * LANES + b], block[(P + 2) * LANES + b] = \
            v0, v1, v2  # fmt: skip
        block[Y1 * LANES + b] = block[X1 * LANES + b] + 0.5 * h * v1
        block[Y2 * LANES + b] = block[X2 * LANES + b] + 0.5 * h * v2
        block[W * LANES + b] = v0 + 0.5 * h * a0
        block[(W + 1) * LANES + b] = v1 + 0.5 * h * a1
        block[(W + 2) * LANES + b] = v2 + 0.5 * h * a2


def _k23_lanes_py(block, step, v_eps):
    """RK4 stage k2 (``step`` = h / 2) or k3 (``step`` = h) of every lane (fields Y, W, TRIG):
    added to the sums S and P with weight 2; the next stage's angles and velocities, ``step``
    on from the sub-step's start, into Y, W."""
    for b in range(LANES):
        w0, w1, w2 = block[W * LANES + b], block[(W + 1) * LANES + b], \
            block[(W + 2) * LANES + b]  # fmt: skip
        a0, a1, a2 = _stage_accel(block, b, w0, w1, w2, v_eps)  # noqa: F821 (_stage_loops)
        block[P * LANES + b] = block[P * LANES + b] + 2.0 * w0
        block[(P + 1) * LANES + b] = block[(P + 1) * LANES + b] + 2.0 * w1
        block[(P + 2) * LANES + b] = block[(P + 2) * LANES + b] + 2.0 * w2
        block[S * LANES + b] = block[S * LANES + b] + 2.0 * a0
        block[(S + 1) * LANES + b] = block[(S + 1) * LANES + b] + 2.0 * a1
        block[(S + 2) * LANES + b] = block[(S + 2) * LANES + b] + 2.0 * a2
        block[Y1 * LANES + b] = block[X1 * LANES + b] + step * w1
        block[Y2 * LANES + b] = block[X2 * LANES + b] + step * w2
        block[W * LANES + b] = block[V0 * LANES + b] + step * a0
        block[(W + 1) * LANES + b] = block[V1 * LANES + b] + step * a1
        block[(W + 2) * LANES + b] = block[V2 * LANES + b] + step * a2


def _k4_lanes_py(block, h, v_eps):
    """RK4 stage k4 of every lane (fields Y, W, TRIG), and the sub-step's result into X, V."""
    for b in range(LANES):
        w0, w1, w2 = block[W * LANES + b], block[(W + 1) * LANES + b], \
            block[(W + 2) * LANES + b]  # fmt: skip
        a0, a1, a2 = _stage_accel(block, b, w0, w1, w2, v_eps)  # noqa: F821 (_stage_loops)
        block[X0 * LANES + b] = block[X0 * LANES + b] + h / 6.0 * (block[P * LANES + b] + w0)
        block[X1 * LANES + b] = block[X1 * LANES + b] + h / 6.0 * (
            block[(P + 1) * LANES + b] + w1)  # fmt: skip
        block[X2 * LANES + b] = block[X2 * LANES + b] + h / 6.0 * (
            block[(P + 2) * LANES + b] + w2)  # fmt: skip
        block[V0 * LANES + b] = block[V0 * LANES + b] + h / 6.0 * (block[S * LANES + b] + a0)
        block[V1 * LANES + b] = block[V1 * LANES + b] + h / 6.0 * (
            block[(S + 1) * LANES + b] + a1)  # fmt: skip
        block[V2 * LANES + b] = block[V2 * LANES + b] + h / 6.0 * (
            block[(S + 2) * LANES + b] + a2)  # fmt: skip


def _unit_py(x):
    """glibc's tanh x where |x| ≥ 22: ±1, the sign of x."""
    return math.copysign(1.0, x)


def _tanh_saturated_from_py(v_eps):
    """A speed [rad/s] from which tanh(v / v_eps) is ±1 (the sign of v) for certain: glibc's
    tanh is ±1 from 22 on, and T = fl(fl(22 v_eps)(1 + 2⁻⁴⁰)) > 22 v_eps (each rounding
    loses less than a factor 1 − 2⁻⁵³), so |v| ≥ T gives |v| / v_eps > 22 exactly, and the
    rounded quotient is ≥ 22 too (rounding is monotone and 22 a double)."""
    return glibc_math.TANH_ONE * v_eps * (1.0 + 2.0**-40)


def _saturated_py(block, first, saturated_from):
    """Whether the velocities of all lanes in the three fields from ``first`` on are at
    |v| ≥ ``saturated_from`` (False for NaN): an early-exit scan, cheap either way."""
    for f in range(3 * LANES):
        if not abs(block[first * LANES + f]) >= saturated_from:
            return False
    return True


def _rk4_lanes_split_py(block, v_eps, dt, n_sub):
    """:func:`_rk4_lanes_py` for the default plant: the same operations in the same order,
    with glibc's sin, cos and tanh (:mod:`.glibc_math`), so the same numbers as
    :func:`~phantom_mmac.envs.integrator.rk4_env`. Each RK4 stage is two passes over the
    lanes: :func:`_stage_trig_py` for the stage's sines and cosines, then a packed loop for the
    rest of the stage; the stage values wait in the block between them. A stage whose
    velocities are all beyond :func:`_tanh_saturated_from_py` (every joint of every lane, a moving
    arm: 31 % of the stages of the Monte Carlo's CAC episodes) takes a copy of its loop in which
    the friction's tanh is ±1 (:func:`_unit_py`, the same numbers): the packed tanh computes every
    branch of glibc's algorithm for every lane, 40 % of the kernel's time."""
    h = dt / n_sub
    saturated_from = _tanh_saturated_from(v_eps)
    for _ in range(n_sub):
        for b in range(LANES):  # the angles where k1 is evaluated, the sub-step's start
            block[Y1 * LANES + b], block[Y2 * LANES + b] = block[X1 * LANES + b], \
                block[X2 * LANES + b]  # fmt: skip
        _stage_trig(block)
        if _saturated(block, V0, saturated_from):
            _k1_lanes_unit(block, h, v_eps)
        else:
            _k1_lanes(block, h, v_eps)
        for step in (0.5 * h, h):  # k2 (its angles half a step on), k3 (a whole step on)
            _stage_trig(block)
            if _saturated(block, W, saturated_from):
                _k23_lanes_unit(block, step, v_eps)
            else:
                _k23_lanes(block, step, v_eps)
        _stage_trig(block)
        if _saturated(block, W, saturated_from):
            _k4_lanes_unit(block, h, v_eps)
        else:
            _k4_lanes(block, h, v_eps)


_accel_trig = nb.njit(inline="always", **_LANE_JIT)(_accel_trig_py)
_accel_lanes = nb.njit(inline="always", **_LANE_JIT)(_accel_lanes_py)
# The RK4 over lanes is compiled once, as a function of its own, and called by the kernels that
# use it (the period kernels, the plant's step; serial and parallel): inlined into each, it was
# compiled six times, minutes each on a fresh machine. One call per block of lanes.
rk4_lanes = nb.njit(**_LANE_JIT)(_rk4_lanes_py)
# the sin/cos passes: called, not inlined (compiled once each)
_trig_lanes = nb.njit(**_LANE_JIT)(
    variant(_trig_lanes_py, "_any", _difference_sin_cos=glibc_math.sin_and_cos)
)
_trig_lanes_table = nb.njit(**_LANE_JIT)(
    variant(_trig_lanes_py, "_table", _difference_sin_cos=glibc_math.table_sin_cos)
)
_differences_in_table = nb.njit(inline="always", **_LANE_JIT)(_differences_in_table_py)
_stage_trig = nb.njit(inline="always", **_LANE_JIT)(_stage_trig_py)
_tanh_saturated_from = nb.njit(inline="always", **_LANE_JIT)(_tanh_saturated_from_py)
_saturated = nb.njit(inline="always", **_LANE_JIT)(_saturated_py)


def _stage_loops(suffix: str, tanh) -> tuple:
    """The three stage loops of the default's lane kernel with the friction's ``tanh``."""
    accel = nb.njit(inline="always", **_LANE_JIT)(
        variant(
            _stage_accel_py, suffix,
            _accel_trig=nb.njit(inline="always", **_LANE_JIT)(
                variant(_accel_trig_py, suffix, _tanh=tanh)
            ),
        )
    )  # fmt: skip
    return tuple(
        nb.njit(inline="always", **_LANE_JIT)(variant(loop, suffix, _stage_accel=accel))
        for loop in (_k1_lanes_py, _k23_lanes_py, _k4_lanes_py)
    )


_k1_lanes, _k23_lanes, _k4_lanes = _stage_loops("_libm", glibc_math.tanh)
_k1_lanes_unit, _k23_lanes_unit, _k4_lanes_unit = _stage_loops(
    "_unit", nb.njit(inline="always", **_LANE_JIT)(_unit_py)
)
rk4_lanes_split = nb.njit(**_LANE_JIT)(_rk4_lanes_split_py)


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
    return nb.njit(parallel=parallel, **_LANE_JIT)(variant(_period_py, suffix, rk4_lanes=lanes))


_KERNELS = {
    (math_name, parallel): _compile_period(f"_{math_name}_{'parallel' if parallel else 'serial'}",
                                           lanes, parallel)
    for math_name, lanes in (("simd", rk4_lanes), ("libm", rk4_lanes_split))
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
