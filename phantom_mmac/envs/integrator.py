"""Fixed-step RK4 integration of the PHANToM plant over one zero-order-hold control period.

One source, compiled twice: serially (one env, small batches: no thread start-up cost) and
with ``prange`` over the batch (thousands of envs on all cores). Both call the same inlined
acceleration kernel as :func:`phantom_mmac.envs.dynamics.forward_dynamics`.
"""

from __future__ import annotations

import types

import numba as nb
import numpy as np

from phantom_mmac.envs.dynamics import _JIT, _accel_into, _flatten

PARALLEL_MIN_BATCH = 256  # below this, thread hand-off costs more than it saves


@nb.njit(inline="always", **_JIT)
def rk4_env_inplace(x, v, tau, th, visc, coul, v_eps, dt, n_sub, buf):
    """Advance one env's ``x`` (angles) and ``v`` (velocities), both (3,), by ``dt`` with
    ``n_sub`` RK4 steps under constant ``tau``; ``buf`` is (4, 3) scratch space."""
    h = dt / n_sub
    xs, vs, acc, acc_sum = buf[0], buf[1], buf[2], buf[3]
    for _ in range(n_sub):
        _accel_into(x, v, tau, th, visc, coul, v_eps, acc)  # k1
        for j in range(3):
            acc_sum[j] = acc[j]
            xs[j] = x[j] + 0.5 * h * v[j]
            vs[j] = v[j] + 0.5 * h * acc[j]
        p0, p1, p2 = v[0], v[1], v[2]
        _accel_into(xs, vs, tau, th, visc, coul, v_eps, acc)  # k2
        p0 += 2.0 * vs[0]
        p1 += 2.0 * vs[1]
        p2 += 2.0 * vs[2]
        for j in range(3):
            acc_sum[j] += 2.0 * acc[j]
            xs[j] = x[j] + 0.5 * h * vs[j]
            vs[j] = v[j] + 0.5 * h * acc[j]
        _accel_into(xs, vs, tau, th, visc, coul, v_eps, acc)  # k3
        p0 += 2.0 * vs[0]
        p1 += 2.0 * vs[1]
        p2 += 2.0 * vs[2]
        for j in range(3):
            acc_sum[j] += 2.0 * acc[j]
            xs[j] = x[j] + h * vs[j]
            vs[j] = v[j] + h * acc[j]
        _accel_into(xs, vs, tau, th, visc, coul, v_eps, acc)  # k4
        x[0] += h / 6.0 * (p0 + vs[0])
        x[1] += h / 6.0 * (p1 + vs[1])
        x[2] += h / 6.0 * (p2 + vs[2])
        for j in range(3):
            v[j] += h / 6.0 * (acc_sum[j] + acc[j])


def _rk4_period_py(q, qd, tau, th, visc, coul, v_eps, dt, n_sub, q_out, qd_out):
    for n in nb.prange(q.shape[0]):
        buf = np.empty((6, 3))
        x, v = buf[4], buf[5]
        for j in range(3):
            x[j] = q[n, j]
            v[j] = qd[n, j]
        rk4_env_inplace(x, v, tau[n], th[n], visc[n], coul[n], v_eps, dt, n_sub, buf[:4])
        for j in range(3):
            q_out[n, j] = x[j]
            qd_out[n, j] = v[j]


def variant(func, suffix: str):
    """A copy of ``func`` under another name: numba's on-disk cache is keyed by the function's
    qualified name, so the serial and the parallel compilation of one source need two names
    (otherwise one loads the other's machine code)."""
    clone = types.FunctionType(func.__code__, func.__globals__, func.__name__ + suffix)
    clone.__qualname__ = func.__qualname__ + suffix
    return clone


_rk4_period_serial = nb.njit(**_JIT)(variant(_rk4_period_py, "_serial"))
_rk4_period_parallel = nb.njit(parallel=True, **_JIT)(variant(_rk4_period_py, "_parallel"))


def rk4_period_into(
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    theta: np.ndarray,
    viscous: np.ndarray,
    coulomb: np.ndarray,
    coulomb_velocity: float,
    dt: float,
    n_substeps: int,
    q_out: np.ndarray,
    qd_out: np.ndarray,
) -> None:
    """Advance a flat batch by one control period ``dt`` [s] with torque held constant.

    All arrays C-contiguous float64: ``q, qd, tau, viscous, coulomb, q_out, qd_out (N, 3)``,
    ``theta (N, 8)``. ``n_substeps`` RK4 steps of ``dt / n_substeps``. Writes the results into
    ``q_out, qd_out`` (which may alias ``q, qd``)."""
    kernel = _rk4_period_parallel if q.shape[0] >= PARALLEL_MIN_BATCH else _rk4_period_serial
    kernel(q, qd, tau, theta, viscous, coulomb, coulomb_velocity, dt, n_substeps, q_out, qd_out)


def rk4_period(
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    theta: np.ndarray,
    dt: float,
    n_substeps: int = 5,
    viscous: np.ndarray | float = 0.0,
    coulomb: np.ndarray | float = 0.0,
    coulomb_velocity: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """Broadcasting front end of :func:`rk4_period_into`: returns ``(q, qd)`` after ``dt``,
    each ``(..., 3)``. ``tau`` [N·m] is held constant over the period (zero-order hold)."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    if int(n_substeps) < 1:
        raise ValueError(f"n_substeps must be >= 1, got {n_substeps}")
    visc = np.broadcast_to(np.asarray(viscous, dtype=np.float64), np.shape(qd))
    coul = np.broadcast_to(np.asarray(coulomb, dtype=np.float64), np.shape(qd))
    batch, (qf, vf, tf, thf, vif, cof) = _flatten(
        (q, qd, tau, theta, visc, coul), (3, 3, 3, 8, 3, 3)
    )
    q_out, qd_out = np.empty_like(qf), np.empty_like(vf)
    rk4_period_into(qf, vf, tf, thf, vif, cof, coulomb_velocity, dt, int(n_substeps), q_out, qd_out)
    return q_out.reshape(batch + (3,)), qd_out.reshape(batch + (3,))
