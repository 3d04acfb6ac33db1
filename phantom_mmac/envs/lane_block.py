"""The SIMD block layout shared by the plant's kernels: :data:`LANES` envs in one float64 array.

Field f of lane b lives at ``f * LANES + b`` (state, torque, θ, friction). One array per block
lets the compiler vectorize a loop over the lanes without run-time aliasing checks, and the
loop over the lanes is the innermost loop (LLVM vectorizes only innermost loops), so every
lane's arithmetic becomes packed code: each vector instruction advances several envs. A block
always computes all its lanes, a short last block padded with copies of its first env, so an
env goes through the same instructions whatever the batch size or its lane: its numbers do not
depend on either (tests/test_reproducibility.py).
"""

from __future__ import annotations

import numba as nb

from phantom_mmac._numba import JIT

LANES = 8  # envs per block: one 8-wide (AVX-512) or two 4-wide (AVX2) vectors per value
# field indices: angles, velocities, torques, θ1 … θ8, viscous, Coulomb
X0, X1, X2, V0, V1, V2, T0, T1, T2 = range(9)
TH = 9
VISC = TH + 8
COUL = VISC + 3
# where an acceleration is evaluated (an RK4 stage): angles q2, q3 [rad], velocities [rad/s];
# the accelerations there [rad/s²]; the RK4's sums of stage accelerations and velocities; the
# stage's Coulomb factors tanh(q̇ / v_eps)
Y1 = COUL + 3
Y2 = Y1 + 1
W = Y2 + 1
A = W + 3
S = A + 3
P = S + 3
F = P + 3
N_FIELDS = F + 3
BLOCK_SIZE = N_FIELDS * LANES  # float64 entries of one block
# no zero-division branch in a lane loop (a branch per lane would keep it scalar)
LANE_JIT = {**JIT, "error_model": "numpy"}


@nb.njit(inline="always", **LANE_JIT)
def load_lane(block, b, q, dq, t0, t1, t2, th, visc, coul):
    """Lane b of ``block`` := one env's ``q, dq (3,)`` [rad, rad/s], torque ``t0 … t2``
    [N·m], ``th (8,)`` (SI), ``visc (3,)`` [N·m·s/rad], ``coul (3,)`` [N·m]."""
    for j in range(3):
        block[(X0 + j) * LANES + b] = q[j]
        block[(V0 + j) * LANES + b] = dq[j]
        block[(VISC + j) * LANES + b] = visc[j]
        block[(COUL + j) * LANES + b] = coul[j]
    block[T0 * LANES + b], block[T1 * LANES + b], block[T2 * LANES + b] = t0, t1, t2
    for j in range(8):
        block[(TH + j) * LANES + b] = th[j]


@nb.njit(inline="always", **LANE_JIT)
def lane_state(block, b):
    """Lane b's angles and velocities ``(x0, x1, x2, v0, v1, v2)`` [rad, rad/s]."""
    return (
        block[X0 * LANES + b], block[X1 * LANES + b], block[X2 * LANES + b],
        block[V0 * LANES + b], block[V1 * LANES + b], block[V2 * LANES + b],
    )  # fmt: skip


@nb.njit(inline="always", **LANE_JIT)
def lane_of(start, b, n_envs):
    """The env lane b of the block starting at env ``start`` holds: its own, or the block's
    first env where the batch ends before the block does (padding)."""
    return start + b if start + b < n_envs else start
