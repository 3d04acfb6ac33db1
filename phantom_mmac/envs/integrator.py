"""Fixed-step RK4 integration of the PHANToM plant over one zero-order-hold control period.

One RK4, written once (:func:`rk4_lanes`), on SIMD lanes of envs (:mod:`.lane_block`): the
plant step (``plant.py``) and :func:`rk4_period` call the same compiled function for one env
and for thousands, so an env's numbers depend neither on the batch size nor on its lane. Its
stages are :func:`~phantom_mmac.envs.dynamics.accel_lanes`, the forward dynamics, whose sin, cos
and tanh are :mod:`~phantom_mmac.envs.portable_math`'s: plain float64 arithmetic without
contraction, so every IEEE-754 machine computes the same bits (docs/model.md §6.5).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from phantom_mmac._numba import PARALLEL_MIN_BATCH, variant
from phantom_mmac.envs.dynamics import (
    COULOMB_WIDTH_RANGE,
    _flatten,
    accel_lanes,
    coulomb_width_ok,
)
from phantom_mmac.envs.lane_block import (
    BLOCK_SIZE,
    LANE_JIT,
    LANES,
    V0,
    V1,
    V2,
    X0,
    X1,
    X2,
    Y1,
    Y2,
    A,
    P,
    S,
    W,
    lane_of,
    lane_state,
    load_lane,
)


# Compiled once, as a function of its own, and called by every kernel that integrates (one call
# per block): inlined into each of them, it would be compiled once per caller.
@nb.njit(**LANE_JIT)
def rk4_lanes(block, v_eps, dt, n_sub):
    """All :data:`~.lane_block.LANES` lanes of ``block`` through ``n_sub`` RK4 steps of
    ``dt / n_sub`` [s] under their constant torques; ``v_eps`` [rad/s] is the width of the
    smooth Coulomb term. Classical RK4: k2 and k3 from the half-step states, k4 from the whole
    step, the angles advanced by the weighted stage velocities. Each stage is one call of
    :func:`~phantom_mmac.envs.dynamics.accel_lanes` on the stage's angles and velocities (fields
    Y, W) and a packed loop over the lanes that adds its result to the sums S (accelerations)
    and P (velocities), weights 1 2 2 1, and sets the next stage's Y and W."""
    h = dt / n_sub
    # each field's row of the block (field f of lane b is block[f * LANES + b]), indexed
    # directly: a small accessor function per read and write cost more to compile than the rest
    x1, x2, y1, y2 = X1 * LANES, X2 * LANES, Y1 * LANES, Y2 * LANES
    for _ in range(n_sub):
        for b in range(LANES):  # k1 at the sub-step's start
            block[y1 + b] = block[x1 + b]
            block[y2 + b] = block[x2 + b]
            for j in range(3):
                block[(W + j) * LANES + b] = block[(V0 + j) * LANES + b]
        accel_lanes(block, v_eps)
        for b in range(LANES):  # k2's point: half a step on with k1
            for j in range(3):
                v, acc = block[(V0 + j) * LANES + b], block[(A + j) * LANES + b]
                block[(S + j) * LANES + b] = acc
                block[(P + j) * LANES + b] = v
                block[(W + j) * LANES + b] = v + 0.5 * h * acc
            block[y1 + b] = block[x1 + b] + 0.5 * h * block[V1 * LANES + b]
            block[y2 + b] = block[x2 + b] + 0.5 * h * block[V2 * LANES + b]
        for step in (0.5 * h, h):  # k2, then k3; the next point half a step, then a step on
            accel_lanes(block, v_eps)
            for b in range(LANES):
                block[y1 + b] = block[x1 + b] + step * block[(W + 1) * LANES + b]
                block[y2 + b] = block[x2 + b] + step * block[(W + 2) * LANES + b]
                for j in range(3):
                    w, acc = block[(W + j) * LANES + b], block[(A + j) * LANES + b]
                    block[(P + j) * LANES + b] += 2.0 * w
                    block[(S + j) * LANES + b] += 2.0 * acc
                    block[(W + j) * LANES + b] = block[(V0 + j) * LANES + b] + step * acc
        accel_lanes(block, v_eps)  # k4
        for b in range(LANES):
            for j in range(3):
                p, w = block[(P + j) * LANES + b], block[(W + j) * LANES + b]
                s, acc = block[(S + j) * LANES + b], block[(A + j) * LANES + b]
                block[(X0 + j) * LANES + b] += h / 6.0 * (p + w)
                block[(V0 + j) * LANES + b] += h / 6.0 * (s + acc)


def _period_py(q, dq, tau, th, visc, coul, v_eps, dt, n_sub, q_out, dq_out):
    """The batch block by block: into a block's lanes, through :func:`rk4_lanes`, back out."""
    n_envs = q.shape[0]
    for k in nb.prange((n_envs + LANES - 1) // LANES):
        block = np.empty(BLOCK_SIZE)
        start = k * LANES
        for b in range(LANES):
            n = lane_of(start, b, n_envs)
            load_lane(block, b, q[n], dq[n], tau[n, 0], tau[n, 1], tau[n, 2], th[n], visc[n],
                      coul[n])  # fmt: skip
        rk4_lanes(block, v_eps, dt, n_sub)
        for b in range(min(LANES, n_envs - start)):
            x0, x1, x2, v0, v1, v2 = lane_state(block, b)
            q_out[start + b, 0], q_out[start + b, 1], q_out[start + b, 2] = x0, x1, x2
            dq_out[start + b, 0], dq_out[start + b, 1], dq_out[start + b, 2] = v0, v1, v2


_period_serial = nb.njit(**LANE_JIT)(variant(_period_py, "_serial"))
_period_parallel = nb.njit(parallel=True, **LANE_JIT)(variant(_period_py, "_parallel"))


def rk4_period_into(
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
) -> None:
    """Advance a flat batch by one control period ``dt`` [s] with torque held constant.

    All arrays C-contiguous float64: ``q, dq, tau, viscous, coulomb, q_out, dq_out (N, 3)``,
    ``theta (N, 8)``. ``n_substeps`` RK4 steps of ``dt / n_substeps``. Writes the results into
    ``q_out, dq_out`` (which may alias ``q, dq``)."""
    kernel = _period_parallel if q.shape[0] >= PARALLEL_MIN_BATCH else _period_serial
    kernel(q, dq, tau, theta, viscous, coulomb, coulomb_velocity, dt, n_substeps, q_out, dq_out)


def rk4_period(
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    theta: np.ndarray,
    dt: float,
    n_substeps: int = 5,
    viscous: np.ndarray | float = 0.0,
    coulomb: np.ndarray | float = 0.0,
    coulomb_velocity: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """Broadcasting front end of :func:`rk4_period_into`: returns ``(q, dq)`` after ``dt``,
    each ``(..., 3)``. ``tau`` [N·m] is held constant over the period (zero-order hold)."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    if int(n_substeps) < 1:
        raise ValueError(f"n_substeps must be >= 1, got {n_substeps}")
    if not coulomb_width_ok(coulomb_velocity):
        raise ValueError(f"coulomb_velocity must be {COULOMB_WIDTH_RANGE}, got {coulomb_velocity}")
    visc = np.broadcast_to(np.asarray(viscous, dtype=np.float64), np.shape(dq))
    coul = np.broadcast_to(np.asarray(coulomb, dtype=np.float64), np.shape(dq))
    batch, (qf, vf, tf, thf, vif, cof) = _flatten(
        (q, dq, tau, theta, visc, coul), (3, 3, 3, 8, 3, 3)
    )
    q_out, dq_out = np.empty_like(qf), np.empty_like(vf)
    rk4_period_into(qf, vf, tf, thf, vif, cof, coulomb_velocity, dt, int(n_substeps), q_out, dq_out)
    return q_out.reshape(batch + (3,)), dq_out.reshape(batch + (3,))
