"""Fixed-step RK4 integration of the PHANToM plant over one zero-order-hold control period.

One source, compiled twice: serially (one env, small batches: no thread start-up cost) and
with ``prange`` over the batch (thousands of envs on all cores). Both call the same inlined
acceleration kernel as :func:`phantom_mmac.envs.dynamics.forward_dynamics`.

This kernel steps env by env; the default plant uses it for batches of a few envs, and for
larger ones :func:`~phantom_mmac.envs.integrator_lanes.rk4_lanes_split`, the same operations on
SIMD lanes of envs with the same numbers. 9 of the acceleration's operations are math calls
(sin, cos of q2, q3 and q3 − q2, tanh of the three speeds), 180 per control step, most of its
time (docs/architecture.md, "Where the time goes"): they are
:mod:`~phantom_mmac.envs.glibc_math`'s, glibc's own bits as branch-free code (libm itself for
angles beyond ±2.43 rad). The option ``plant_math="simd"`` uses vectorizable functions of its
own (:mod:`~phantom_mmac.envs.vector_math`), with other numbers at the rounding level.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT, PARALLEL_MIN_BATCH, variant
from phantom_mmac.envs.dynamics import _accel, _flatten


@nb.njit(inline="always", **JIT)
def rk4_env(x0, x1, x2, v0, v1, v2, t0, t1, t2, th, visc, coul, v_eps, dt, n_sub):
    """One env's angles ``x0 … x2`` [rad] and velocities ``v0 … v2`` [rad/s] after ``dt`` [s]
    of ``n_sub`` RK4 steps under the constant torque ``t0 … t2`` [N·m], as a 6-tuple.

    The state lives in scalars (registers) and the stages are written out per joint: no
    scratch array, no allocation. The arithmetic is the array form's, operation for operation
    (k2 and k3 from the half-step states, x advanced by the weighted stage velocities), so the
    numbers are the same to the bit."""
    h = dt / n_sub
    for _ in range(n_sub):
        a0, a1, a2 = _accel(x1, x2, v0, v1, v2, t0, t1, t2, th, visc, coul, v_eps)  # k1
        s0, s1, s2 = a0, a1, a2  # Σ of the stage accelerations, weights 1 2 2 1
        p0, p1, p2 = v0, v1, v2  # Σ of the stage velocities
        y1, y2 = x1 + 0.5 * h * v1, x2 + 0.5 * h * v2  # q̈ needs no q[0]
        w0, w1, w2 = v0 + 0.5 * h * a0, v1 + 0.5 * h * a1, v2 + 0.5 * h * a2
        a0, a1, a2 = _accel(y1, y2, w0, w1, w2, t0, t1, t2, th, visc, coul, v_eps)  # k2
        p0, p1, p2 = p0 + 2.0 * w0, p1 + 2.0 * w1, p2 + 2.0 * w2
        s0, s1, s2 = s0 + 2.0 * a0, s1 + 2.0 * a1, s2 + 2.0 * a2
        y1, y2 = x1 + 0.5 * h * w1, x2 + 0.5 * h * w2
        w0, w1, w2 = v0 + 0.5 * h * a0, v1 + 0.5 * h * a1, v2 + 0.5 * h * a2
        a0, a1, a2 = _accel(y1, y2, w0, w1, w2, t0, t1, t2, th, visc, coul, v_eps)  # k3
        p0, p1, p2 = p0 + 2.0 * w0, p1 + 2.0 * w1, p2 + 2.0 * w2
        s0, s1, s2 = s0 + 2.0 * a0, s1 + 2.0 * a1, s2 + 2.0 * a2
        y1, y2 = x1 + h * w1, x2 + h * w2
        w0, w1, w2 = v0 + h * a0, v1 + h * a1, v2 + h * a2
        a0, a1, a2 = _accel(y1, y2, w0, w1, w2, t0, t1, t2, th, visc, coul, v_eps)  # k4
        x0, x1, x2 = x0 + h / 6.0 * (p0 + w0), x1 + h / 6.0 * (p1 + w1), x2 + h / 6.0 * (p2 + w2)
        v0, v1, v2 = v0 + h / 6.0 * (s0 + a0), v1 + h / 6.0 * (s1 + a1), v2 + h / 6.0 * (s2 + a2)
    return x0, x1, x2, v0, v1, v2


def _rk4_period_py(q, dq, tau, th, visc, coul, v_eps, dt, n_sub, q_out, dq_out):
    for n in nb.prange(q.shape[0]):
        x0, x1, x2, v0, v1, v2 = rk4_env(
            q[n, 0], q[n, 1], q[n, 2], dq[n, 0], dq[n, 1], dq[n, 2],
            tau[n, 0], tau[n, 1], tau[n, 2], th[n], visc[n], coul[n], v_eps, dt, n_sub,
        )  # fmt: skip
        q_out[n, 0], q_out[n, 1], q_out[n, 2] = x0, x1, x2
        dq_out[n, 0], dq_out[n, 1], dq_out[n, 2] = v0, v1, v2


_rk4_period_serial = nb.njit(**JIT)(variant(_rk4_period_py, "_serial"))
_rk4_period_parallel = nb.njit(parallel=True, **JIT)(variant(_rk4_period_py, "_parallel"))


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
    kernel = _rk4_period_parallel if q.shape[0] >= PARALLEL_MIN_BATCH else _rk4_period_serial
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
    visc = np.broadcast_to(np.asarray(viscous, dtype=np.float64), np.shape(dq))
    coul = np.broadcast_to(np.asarray(coulomb, dtype=np.float64), np.shape(dq))
    batch, (qf, vf, tf, thf, vif, cof) = _flatten(
        (q, dq, tau, theta, visc, coul), (3, 3, 3, 8, 3, 3)
    )
    q_out, dq_out = np.empty_like(qf), np.empty_like(vf)
    rk4_period_into(qf, vf, tf, thf, vif, cof, coulomb_velocity, dt, int(n_substeps), q_out, dq_out)
    return q_out.reshape(batch + (3,)), dq_out.reshape(batch + (3,))
