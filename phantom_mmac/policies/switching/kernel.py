"""Algorithm 2's step as one compiled pass over the envs: rows, regression, gate, solve, grid
search, ΔW, dwell and reset (see :class:`.instantaneous.InstantaneousSupervisor`).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types
from numba.extending import intrinsic

from phantom_mmac._numba import JIT, variant
from phantom_mmac.policies.base import SymmetricGain
from phantom_mmac.policies.candidates import (
    grid_nearest_into,
    grid_nearest_lanes,
)
from phantom_mmac.policies.lane_layout import LANES, THETA_AT
from phantom_mmac.policies.regression import load_rows, regression_lanes, store_theta
from phantom_mmac.policies.switching.prediction import _momentum_rows_env

_P = 8  # parameters θ1 … θ8; a compile-time constant of the fused step (unrolled loops)
_CHUNKS_PER_THREAD = 4  # work split of the parallel kernel
_WORK_SIZE = 135 + (_P + 2) * LANES  # scratch doubles per chunk of the fused step (_instant_range)


@intrinsic
def _address_as_pointer(typingctx, address):
    """The integer ``address`` as a ``void*`` (for :func:`_unmanaged`)."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.voidptr))

    return types.voidptr(address), codegen


@nb.njit(**JIT)
def _unmanaged(a):
    """A view of the C-contiguous array ``a`` that carries no reference count.

    numba passes arrays to (inlined) helper functions with an atomic reference-count update
    on entry and exit; in Algorithm 2's per-env loop those were a third of the step. The fused
    step runs on such views; the caller keeps the arrays themselves alive meanwhile."""
    if not a.flags.c_contiguous:
        raise ValueError("the fused step needs C-contiguous arrays")
    return nb.carray(_address_as_pointer(a.ctypes.data), a.shape, a.dtype)


def delta_w(
    theta_i: np.ndarray, theta_hat: np.ndarray, theta_ls: np.ndarray, gamma: SymmetricGain
) -> np.ndarray:
    """ΔW_i = ½‖θ_i − θ_LS‖²_{Γ⁻¹} − ½‖θ̂ − θ_LS‖²_{Γ⁻¹} [J], broadcast over leading axes.

    ``theta_i``, ``theta_hat``, ``theta_ls``: ``(..., p)``; ``gamma``: Γ."""
    return 0.5 * (
        gamma.inverse_quadratic(theta_i - theta_ls) - gamma.inverse_quadratic(theta_hat - theta_ls)
    )


@nb.njit(inline="always", **JIT)
def _inverse_quadratic(x, gamma_diag, gamma_inv, diagonal, p):
    """xᵀ Γ⁻¹ x over ``x[:p]`` as ``SymmetricGain.inverse_quadratic`` forms it: Σ x_i (x_i / γ_i)
    for a diagonal Γ, else Σ_i x_i (Σ_j x_j (Γ⁻¹)_ji)."""
    s = 0.0
    if diagonal:
        for i in range(p):
            s += x[i] * (x[i] / gamma_diag[i])
    else:
        for i in range(p):
            kx = 0.0
            for j in range(p):
                kx += x[j] * gamma_inv[j, i]
            s += x[i] * kx
    return s


@nb.njit(inline="always", **JIT)
def _delta_w_env(cand, theta_hat, theta_ls, n, gamma_diag, gamma_inv, diagonal, work):
    """ΔW [J] of candidate ``cand (8,)`` for env n (see :func:`delta_w`); ``work (8,)``."""
    for i in range(_P):
        work[i] = cand[i] - theta_ls[n, i]
    w_i = _inverse_quadratic(work, gamma_diag, gamma_inv, diagonal, _P)
    for i in range(_P):
        work[i] = theta_hat[n, i] - theta_ls[n, i]
    return 0.5 * (w_i - _inverse_quadratic(work, gamma_diag, gamma_inv, diagonal, _P))


@nb.njit(**JIT)
def _delta_w_rows(theta_i, theta_hat, theta_ls, gamma_diag, gamma_inv, diagonal, out):
    """ΔW of ``theta_i (m, k, 8)`` against ``theta_hat (m, 8)``, ``theta_ls (m, 8)`` into ``out
    (m, k)``: the same arithmetic as Algorithm 2's own decision."""
    cand, work = np.empty(_P), np.empty(_P)
    for r in range(theta_i.shape[0]):
        for c in range(theta_i.shape[1]):
            for i in range(_P):
                cand[i] = theta_i[r, c, i]
            out[r, c] = _delta_w_env(
                cand, theta_hat, theta_ls, r, gamma_diag, gamma_inv, diagonal, work
            )



# --------------------------------------------------------------------------------------------
# Algorithm 2's step, fused: rows, regression, gate, solve, search, ΔW, dwell, reset.
# --------------------------------------------------------------------------------------------
@nb.njit(inline="always", **JIT)
def _dwell_over(step, last_step, dt, dwell):
    """The dwell since the last reset is over (exact in whole steps; see _SwitchLog)."""
    return (step - last_step) * dt >= dwell * (1.0 - 1e-12)


@nb.njit(inline="always", **JIT)
def _reset_env(n, cand, index, step, theta_hat, active, last_step, count, switched):
    """θ̂ of env n := candidate ``cand (8,)`` of flat ``index``; a change of candidate is a
    switch (counted, flagged in ``switched`` for the time log)."""
    for i in range(_P):
        theta_hat[n, i] = cand[i]
    if index != active[n]:
        count[n] += 1
        switched[n] = True
    active[n] = index
    last_step[n] = step


@nb.njit(inline="always", **JIT)
def _decide_env(
    n, cand, index, dw, automatic, step, dt, dwell, theta_hat, delta_w, best_index, active,
    last_step, count, switched,
):  # fmt: skip
    """Env n's nearest candidate ``cand (8,)`` (flat ``index``) with its ΔW ``dw`` [J] and, in
    automatic mode, Algorithm 2's rule: reset where ΔW < 0 and the dwell is over."""
    delta_w[n] = dw
    best_index[n] = index
    if automatic and dw < 0.0 and _dwell_over(step, last_step[n], dt, dwell):
        _reset_env(n, cand, index, step, theta_hat, active, last_step, count, switched)


@nb.njit(inline="always", **JIT)
def _delta_w_lanes(m, start, cand_lanes, theta_lanes, theta_hat, gamma_diag, out, w_hat):
    """ΔW [J] of lanes 0 … m−1 (envs start …) for a diagonal Γ, as SIMD code over the lanes:
    the arithmetic of :func:`_delta_w_env` in the same order. ``cand_lanes``, ``theta_lanes``
    lane-major (coordinate i of lane b at ``i * width + b``); ``out``, ``w_hat`` (width,)."""
    width = out.shape[0]
    for b in range(m):
        out[b] = 0.0
        w_hat[b] = 0.0
    for i in range(_P):
        g = gamma_diag[i]
        for b in range(m):
            t = theta_lanes[i * width + b]
            x = cand_lanes[i * width + b] - t
            out[b] += x * (x / g)
            h = theta_hat[start + b, i] - t
            w_hat[b] += h * (h / g)
    for b in range(m):
        out[b] = 0.5 * (out[b] - w_hat[b])


@nb.njit(error_model="numpy", **JIT)  # every divisor is > 0: no zero checks needed
def _instant_range(
    lo, hi, trig, dq, y_ctrl, tau_raw, tau_limit, has_prev, step, momentum, bandwidth, keep,
    half_gain, mom, tau_filt, y_prev, reg_state, decay, dt, scale, threshold, floor, search,
    values, offsets, inv_step, gamma_diag, gamma_inv, diagonal, automatic, dwell, theta_hat,
    theta_ls, delta_w, best, best_index, ok, active, last_step, count, switched, ws,
):  # fmt: skip
    """Envs ``lo … hi − 1`` of one Algorithm 2 step (see ``InstantaneousSupervisor.update``),
    ``lo`` a multiple of LANES; returns the number of switches. ``reg_state (n_blocks,
    BLOCK_SIZE)``: the blocks of :mod:`.regression` (ξ, β and their scratch); ``ws
    (_WORK_SIZE,)``: per-env scratch space."""
    p = _P
    dq_n, tau, tau_data = ws[0:3], ws[3:6], ws[6:9]
    unit, zero = ws[9:12], ws[12:15]
    target, cand, work = ws[15:23], ws[23:31], ws[31:39]
    y_data = ws[39:63].reshape((3, p))
    mg, yk, y_c = ws[63:87].reshape((3, 8)), ws[87:111].reshape((3, 8)), ws[111:135].reshape((3, 8))
    cand_lanes = ws[135 : 135 + p * LANES]  # lane-major, as θ_LS in the block
    dw_lanes, w_hat = ws[135 + p * LANES : 135 + (p + 1) * LANES], ws[135 + (p + 1) * LANES :]
    flat, exact = np.empty(LANES, np.int64), np.empty(LANES, np.bool_)
    total = 0
    for start in range(lo, hi, LANES):
        m = min(LANES, hi - start)
        lanes = reg_state[start // LANES]  # this block's ξ, β and scratch, lane-major
        for b in range(m):  # this block's regression rows, into the lanes
            n = start + b
            switched[n] = False
            for j in range(3):  # the torque that acted: the command, saturated at the limits
                tau[j] = min(max(tau_raw[n, j], -tau_limit[j]), tau_limit[j])
            if momentum:
                for j in range(3):
                    dq_n[j] = dq[n, j]
                _momentum_rows_env(
                    trig, dq_n, tau, not has_prev[n], bandwidth, keep, half_gain, mom, tau_filt,
                    n, y_data, mg, yk, unit, zero, y_c,
                )  # fmt: skip
                for j in range(3):
                    tau_data[j] = tau_filt[n, j]
            else:  # "paper": the previous step's control regressor against the previous torque
                for i in range(3):
                    tau_data[i] = tau[i]
                    for j in range(p):
                        y_data[i, j] = y_prev[n, i, j]
                        y_prev[n, i, j] = y_ctrl[n, i, j]
            load_rows(lanes, b, has_prev[n], y_data, tau_data)
        regression_lanes(m, lanes, decay, dt, scale, threshold, floor)  # SIMD over the block
        theta_lanes = lanes[THETA_AT : THETA_AT + p * LANES]  # θ_LS of the block
        if search:  # a grid with diagonal Γ: the nearest point per coordinate, SIMD too
            grid_nearest_lanes(
                m, theta_lanes, values, offsets, inv_step, cand_lanes, flat, exact, p
            )  # fmt: skip
            if diagonal:
                _delta_w_lanes(
                    m, start, cand_lanes, theta_lanes, theta_hat, gamma_diag, dw_lanes, w_hat
                )  # fmt: skip
        for b in range(m):  # back to the env: θ_LS, then ΔW of the nearest candidate, reset
            n = start + b
            ok[n] = store_theta(lanes, b, n, theta_ls)
            if not ok[n]:
                delta_w[n] = np.nan
                best_index[n] = -1
                continue
            if not search:  # a list or a non-diagonal Γ: searched between two passes
                continue
            index = flat[b]
            if exact[b]:
                for i in range(p):
                    cand[i] = cand_lanes[i * LANES + b]
            else:  # uneven values, where the lane search's guess missed: binary search
                for i in range(p):
                    target[i] = theta_ls[n, i]
                index = grid_nearest_into(values, offsets, inv_step, target, cand, p)
            for i in range(p):
                best[n, i] = cand[i]
            if exact[b] and diagonal:
                dw = dw_lanes[b]
            else:
                dw = _delta_w_env(
                    cand, theta_hat, theta_ls, n, gamma_diag, gamma_inv, diagonal, work
                )  # fmt: skip
            _decide_env(
                n, cand, index, dw, automatic, step[n], dt, dwell, theta_hat, delta_w,
                best_index, active, last_step, count, switched,
            )  # fmt: skip
            total += switched[n]
    return total


def _instant_kernel_py(
    n_chunks, trig, dq, y_ctrl, tau_raw, tau_limit, has_prev, step, momentum, bandwidth, keep,
    half_gain, mom, tau_filt, y_prev, reg_state, decay, dt, scale, threshold, floor, search,
    values, offsets, inv_step, gamma_diag, gamma_inv, diagonal, automatic, dwell, theta_hat,
    theta_ls, delta_w, best, best_index, ok, active, last_step, count, switched, work,
):  # fmt: skip
    n = dq.shape[0]
    blocks = reg_state.shape[0]
    total = 0
    for c in nb.prange(n_chunks):  # whole blocks of LANES envs per chunk
        u = _unmanaged  # every array as a view without reference counting (see there)
        lo = c * blocks // n_chunks * LANES
        hi = min((c + 1) * blocks // n_chunks * LANES, n)
        total += _instant_range(
            lo, hi, u(trig), u(dq), u(y_ctrl), u(tau_raw),
            u(tau_limit), u(has_prev), u(step), momentum, bandwidth, keep, half_gain, u(mom),
            u(tau_filt), u(y_prev), u(reg_state), decay, dt, u(scale), threshold, floor,
            search, u(values), u(offsets), u(inv_step), u(gamma_diag), u(gamma_inv), diagonal,
            automatic, dwell, u(theta_hat), u(theta_ls), u(delta_w), u(best), u(best_index),
            u(ok), u(active), u(last_step), u(count), u(switched), u(work[c]),
        )  # fmt: skip
    return total


_instant_kernel_serial = nb.njit(**JIT)(variant(_instant_kernel_py, "_serial"))
_instant_kernel_parallel = nb.njit(parallel=True, **JIT)(variant(_instant_kernel_py, "_parallel"))


@nb.njit(**JIT)
def _decide_kernel(
    rows, cands, index, automatic, step, dt, dwell, gamma_diag, gamma_inv, diagonal, theta_hat,
    theta_ls, delta_w, best_index, active, last_step, count, switched,
):  # fmt: skip
    """:func:`_decide_env` for envs ``rows`` with their nearest candidates ``cands (m, 8)``,
    ``index (m,)`` found outside (a list, or a non-diagonal Γ); returns the switch count."""
    cand, work = np.empty(_P), np.empty(_P)
    total = 0
    for r in range(rows.shape[0]):
        n = rows[r]
        for i in range(_P):
            cand[i] = cands[r, i]
        dw = _delta_w_env(cand, theta_hat, theta_ls, n, gamma_diag, gamma_inv, diagonal, work)
        _decide_env(
            n, cand, index[r], dw, automatic, step[n], dt, dwell, theta_hat, delta_w,
            best_index, active, last_step, count, switched,
        )  # fmt: skip
        total += switched[n]
    return total


@nb.njit(**JIT)
def _request_kernel(
    req_index, req_theta, ok, step, dt, dwell, theta_hat, active, last_step, count, switched
):
    """Requested resets (external-decision mode): env n to candidate ``req_index[n]`` (≥ 0)
    where θ_LS is available and the dwell is over; returns the switch count."""
    cand = np.empty(_P)
    total = 0
    for n in range(req_index.shape[0]):
        switched[n] = False
        if req_index[n] >= 0 and ok[n] and _dwell_over(step[n], last_step[n], dt, dwell):
            for i in range(_P):
                cand[i] = req_theta[n, i]
            _reset_env(
                n, cand, req_index[n], step[n], theta_hat, active, last_step, count, switched
            )
            total += switched[n]
    return total
