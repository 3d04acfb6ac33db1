"""Algorithm 2's step as one compiled pass over the envs: rows, regression, gate, solve, grid
search, ΔW, dwell and reset (see :class:`.instantaneous.InstantaneousSupervisor`).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from phantom_mmac._numba import JIT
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
_WORK_SIZE = 135 + (_P + 2) * LANES  # scratch doubles per chunk of the fused step (instant_range)


# --------------------------------------------------------------------------------------------
# The step's arguments, grouped and named (shapes for n envs; θ_j's unit is the parameter's).
# Python hands them to the compiled code as plain tuples (``tuple(record)``), and the first
# compiled function makes them records again: numba types a plain tuple from a cached
# fingerprint, a namedtuple through a slower path, about 1 µs more per record and call
# (docs/architecture.md, "Kernels take named records").
# --------------------------------------------------------------------------------------------
class StepInputs(NamedTuple):
    """This step's signals, per env."""

    trig: np.ndarray  # (n, 6) sines and cosines of the position estimate (TrackingSignals.trig)
    dq: np.ndarray  # (n, 3) velocity estimate [rad/s]
    y: np.ndarray  # (n, 3, 8) CAC's control regressor Y(q, q̇_r, q̇_d, q̈_d)
    step: np.ndarray  # (n,) int64 step k of each env's episode
    theta_hat: np.ndarray  # (n, 8) CAC's θ̂ [θ_j's unit], reset in place


class EnvState(NamedTuple):
    """What the step keeps per env between steps, and what it reports (out)."""

    reg_state: np.ndarray  # (n_blocks, BLOCK_SIZE) ξ, β lane-major and their scratch
    tau_raw: np.ndarray  # (n, 3) last commanded torque [N·m], before saturation
    has_prev: np.ndarray  # (n,) bool: the episode has a previous step
    mom: np.ndarray  # (n, 4, 3, 8) momentum filters (p_prev, r_prev, f·p, f·r); (1, …) "paper"
    tau_filt: np.ndarray  # (n, 3) filtered torque f·τ [N·m]; (1, 3) under "paper"
    y_prev: np.ndarray  # (n, 3, 8) the previous step's Y ("paper"); (1, 3, 8) under "momentum"
    theta_ls: np.ndarray  # (n, 8) out: θ_LS [θ_j's unit], NaN where the gate is closed
    delta_w: np.ndarray  # (n,) out: ΔW of the nearest candidate [J], NaN without θ_LS
    best: np.ndarray  # (n, 8) out: the nearest candidate [θ_j's unit]
    best_index: np.ndarray  # (n,) int64 out: its flat index, −1 without θ_LS
    ok: np.ndarray  # (n,) bool out: θ_LS is available (the gate is open)


class SwitchState(NamedTuple):
    """The resets per env (the switch log's arrays and this step's flags)."""

    active: np.ndarray  # (n,) int64 flat index of the candidate of the last reset (−1: none)
    last_step: np.ndarray  # (n,) int64 step of the last reset (the dwell counts from it)
    count: np.ndarray  # (n,) int64 switches so far
    switched: np.ndarray  # (n,) bool this step switched


class Settings(NamedTuple):
    """The constants of one supervisor's step."""

    dt: float  # control period [s]
    dwell: float  # t_d [s] between resets
    automatic: bool  # Algorithm 2's own resets (else only requested ones)
    search: bool  # a grid with diagonal Γ: searched in the pass (else between two passes)
    tau_limit: np.ndarray  # (3,) saturation of the commanded torque [N·m]
    momentum: bool  # the "momentum" prediction model (else "paper")
    bandwidth: float  # a [rad/s] of the momentum filters (0 under "paper")
    keep: float  # e^(−a·dt), the filters' pole per step
    half_gain: float  # (1 − keep) / 2
    decay: float  # e^(−f·dt) of the forgetting f [1/s]
    scale: np.ndarray  # (8,) B, the gate's scaling (the grid half-widths) [θ_j's unit]
    threshold: float  # λ_min(ξ_s) / trace(ξ_s) the gate needs
    floor: float  # λ_min(ξ_s) the gate needs [N²·m²·s]


class Gain(NamedTuple):
    """Γ as ΔW reads it (:func:`gain_record`): by name, so γ_i and Γ⁻¹ cannot be swapped."""

    diagonal: bool  # Γ is diagonal: ΔW divides by ``diag``, else multiplies by ``inverse``
    diag: np.ndarray  # (8,) γ_i of a diagonal Γ; ones otherwise (unread)
    inverse: np.ndarray  # (8, 8) Γ⁻¹ of a non-diagonal Γ; the identity otherwise (unread)


class GridTables(NamedTuple):
    """A :class:`~phantom_mmac.policies.candidates.CandidateGrid`'s search tables
    (``search_tables``); placeholders when the candidates are not searched in the pass."""

    values: np.ndarray  # (Σ_j K_j,) parameter j's grid values at offsets[j]:offsets[j + 1]
    offsets: np.ndarray  # (9,) int64
    inv_step: np.ndarray  # (8,) 1 / the mean spacing of parameter j's values [1/θ_j's unit]


def gain_record(gamma: SymmetricGain) -> Gain:
    """The :class:`Gain` of ``gamma``."""
    if gamma.diagonal is not None:
        return Gain(diagonal=True, diag=np.array(gamma.diagonal), inverse=np.eye(_P))
    return Gain(diagonal=False, diag=np.ones(_P), inverse=np.array(gamma._inverse))


@intrinsic
def _unmanaged(typingctx, value):
    """``value``, an array or a record of arrays and scalars, with every array a view that
    carries no reference count (its meminfo and parent pointers null).

    numba passes arrays to helper functions (inlined too) with an atomic reference-count
    update on entry and exit; in Algorithm 2's per-env loop those were a third of the step. The
    fused step runs on such views; the caller keeps the arrays themselves alive meanwhile."""
    fields = [value] if isinstance(value, types.Array) else list(getattr(value, "types", ()))
    if not isinstance(value, types.Array | types.BaseTuple) or not all(
        isinstance(t, types.Array | types.Number | types.Boolean) for t in fields
    ):
        return None

    def strip(context, builder, ty, val):
        array = context.make_array(ty)(context, builder, value=val)
        array.meminfo = cgutils.get_null_value(array.meminfo.type)
        array.parent = cgutils.get_null_value(array.parent.type)
        return array._getvalue()

    def codegen(context, builder, signature, args):
        ty, val = signature.args[0], args[0]
        if isinstance(ty, types.Array):
            return strip(context, builder, ty, val)
        for i, t in enumerate(ty.types):
            if isinstance(t, types.Array):
                field = strip(context, builder, t, builder.extract_value(val, i))
                val = builder.insert_value(val, field, i)
        return val

    return value(value), codegen


def delta_w(
    theta_i: np.ndarray, theta_hat: np.ndarray, theta_ls: np.ndarray, gamma: SymmetricGain
) -> np.ndarray:
    """ΔW_i = ½‖θ_i − θ_LS‖²_{Γ⁻¹} − ½‖θ̂ − θ_LS‖²_{Γ⁻¹} [J], broadcast over leading axes.

    ``theta_i``, ``theta_hat``, ``theta_ls``: ``(..., p)``; ``gamma``: Γ."""
    return 0.5 * (
        gamma.inverse_quadratic(theta_i - theta_ls) - gamma.inverse_quadratic(theta_hat - theta_ls)
    )


@nb.njit(inline="always", **JIT)
def _inverse_quadratic(x, gain, p):
    """xᵀ Γ⁻¹ x over ``x[:p]`` as ``SymmetricGain.inverse_quadratic`` forms it: Σ x_i (x_i / γ_i)
    for a diagonal Γ, else Σ_i x_i (Σ_j x_j (Γ⁻¹)_ji); ``gain``: a :class:`Gain`."""
    s = 0.0
    if gain.diagonal:
        for i in range(p):
            s += x[i] * (x[i] / gain.diag[i])
    else:
        for i in range(p):
            kx = 0.0
            for j in range(p):
                kx += x[j] * gain.inverse[j, i]
            s += x[i] * kx
    return s


@nb.njit(inline="always", **JIT)
def _delta_w_env(cand, theta_hat, theta_ls, n, gain, work):
    """ΔW [J] of candidate ``cand (8,)`` for env n (see :func:`delta_w`); ``work (8,)``."""
    for i in range(_P):
        work[i] = cand[i] - theta_ls[n, i]
    w_i = _inverse_quadratic(work, gain, _P)
    for i in range(_P):
        work[i] = theta_hat[n, i] - theta_ls[n, i]
    return 0.5 * (w_i - _inverse_quadratic(work, gain, _P))


@nb.njit(**JIT)
def _delta_w_rows(theta_i, theta_hat, theta_ls, gain, out):
    """ΔW of ``theta_i (m, k, 8)`` against ``theta_hat (m, 8)``, ``theta_ls (m, 8)`` into ``out
    (m, k)``: the same arithmetic as Algorithm 2's own decision. ``gain``: a :class:`Gain` as
    a plain tuple."""
    gain = Gain(*gain)
    cand, work = np.empty(_P), np.empty(_P)
    for r in range(theta_i.shape[0]):
        for c in range(theta_i.shape[1]):
            for i in range(_P):
                cand[i] = theta_i[r, c, i]
            out[r, c] = _delta_w_env(cand, theta_hat, theta_ls, r, gain, work)


# --------------------------------------------------------------------------------------------
# Algorithm 2's step, fused: rows, regression, gate, solve, search, ΔW, dwell, reset.
# --------------------------------------------------------------------------------------------
@nb.njit(inline="always", **JIT)
def _dwell_over(step, last_step, dt, dwell):
    """The dwell since the last reset is over (exact in whole steps; see _SwitchLog)."""
    return (step - last_step) * dt >= dwell * (1.0 - 1e-12)


@nb.njit(inline="always", **JIT)
def _reset_env(n, cand, index, step, theta_hat, log):
    """θ̂ of env n := candidate ``cand (8,)`` of flat ``index`` at ``step``; a change of
    candidate is a switch (counted in the :class:`SwitchState` ``log``, flagged for the time
    log)."""
    for i in range(_P):
        theta_hat[n, i] = cand[i]
    if index != log.active[n]:
        log.count[n] += 1
        log.switched[n] = True
    log.active[n] = index
    log.last_step[n] = step


@nb.njit(inline="always", **JIT)
def _decide_env(n, cand, index, dw, step, theta_hat, state, log, settings):
    """Env n's nearest candidate ``cand (8,)`` (flat ``index``) with its ΔW ``dw`` [J] into
    ``state`` and, in automatic mode, Algorithm 2's rule: reset where ΔW < 0 and the dwell is
    over (at ``step``, env n's)."""
    state.delta_w[n] = dw
    state.best_index[n] = index
    if (
        settings.automatic
        and dw < 0.0
        and _dwell_over(step, log.last_step[n], settings.dt, settings.dwell)
    ):
        _reset_env(n, cand, index, step, theta_hat, log)


@nb.njit(inline="always", **JIT)
def _delta_w_lanes(m, start, cand_lanes, theta_lanes, theta_hat, gamma_diag, out, w_hat):
    """ΔW [J] of lanes 0 … m−1 (envs start …) for a diagonal Γ (γ_i ``gamma_diag (8,)``), as
    SIMD code over the lanes: the arithmetic of :func:`_delta_w_env` in the same order.
    ``cand_lanes``, ``theta_lanes`` lane-major (coordinate i of lane b at ``i * width + b``);
    ``out``, ``w_hat`` (width,)."""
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
def instant_range(lo, hi, trig, dq, y, step, theta_hat, state, log, settings, gain, grid, ws):
    """Envs ``lo … hi − 1`` of one Algorithm 2 step (see ``InstantaneousSupervisor.update``),
    ``lo`` a multiple of LANES; returns the number of switches. The signals are the fields of
    :class:`StepInputs`; ``state``, ``log``, ``settings``, ``gain`` and ``grid`` an
    :class:`EnvState`, :class:`SwitchState`, :class:`Settings`, :class:`Gain` and
    :class:`GridTables` as plain tuples, made records here (not in the parallel kernel that
    calls this per chunk: numba's parallel pass can drop stores into the arrays of a record
    made inside it). ``ws (_WORK_SIZE,)``: per-env scratch space. Serial callers call this
    directly, over all envs: no entry function between, whose compilation would have LLVM
    optimize all of this once more (a second and a half of a first prediction)."""
    u = _unmanaged  # every array as a view without reference counting (see there)
    sig = u(StepInputs(trig=trig, dq=dq, y=y, step=step, theta_hat=theta_hat))
    state, log, settings = u(EnvState(*state)), u(SwitchState(*log)), u(Settings(*settings))
    gain, grid, ws = u(Gain(*gain)), u(GridTables(*grid)), u(ws)
    p = _P
    dq_n, tau, tau_data = ws[0:3], ws[3:6], ws[6:9]
    unit, zero = ws[9:12], ws[12:15]
    target, cand, work = ws[15:23], ws[23:31], ws[31:39]
    y_data = ws[39:63].reshape((3, p))
    mg, yk, y_c = ws[63:87].reshape((3, 8)), ws[87:111].reshape((3, 8)), ws[111:135].reshape((3, 8))
    cand_lanes = ws[135 : 135 + p * LANES]  # lane-major, as θ_LS in the block
    dw_lanes, w_hat = ws[135 + p * LANES : 135 + (p + 1) * LANES], ws[135 + (p + 1) * LANES :]
    flat, exact = np.empty(LANES, np.int64), np.empty(LANES, np.bool_)
    values, offsets, inv_step = grid.values, grid.offsets, grid.inv_step
    theta_hat, theta_ls, has_prev = sig.theta_hat, state.theta_ls, state.has_prev
    decay, scale = settings.decay, settings.scale
    threshold, floor = settings.threshold, settings.floor
    total = 0
    for start in range(lo, hi, LANES):
        m = min(LANES, hi - start)
        lanes = state.reg_state[start // LANES]  # this block's ξ, β and scratch, lane-major
        for b in range(m):  # this block's regression rows, into the lanes
            n = start + b
            log.switched[n] = False
            for j in range(3):  # the torque that acted: the command, saturated at the limits
                limit = settings.tau_limit[j]
                tau[j] = min(max(state.tau_raw[n, j], -limit), limit)
            if settings.momentum:
                for j in range(3):
                    dq_n[j] = sig.dq[n, j]
                _momentum_rows_env(
                    sig.trig, dq_n, tau, not has_prev[n], settings.bandwidth, settings.keep,
                    settings.half_gain, state.mom, state.tau_filt, n, y_data, mg, yk, unit,
                    zero, y_c,
                )  # fmt: skip
                for j in range(3):
                    tau_data[j] = state.tau_filt[n, j]
            else:  # "paper": the previous step's control regressor against the previous torque
                for i in range(3):
                    tau_data[i] = tau[i]
                    for j in range(p):
                        y_data[i, j] = state.y_prev[n, i, j]
                        state.y_prev[n, i, j] = sig.y[n, i, j]
            load_rows(lanes, b, has_prev[n], y_data, tau_data)
        regression_lanes(m, lanes, decay, settings.dt, scale, threshold, floor)  # SIMD, the block
        theta_lanes = lanes[THETA_AT : THETA_AT + p * LANES]  # θ_LS of the block
        if settings.search:  # a grid with diagonal Γ: the nearest point per coordinate, SIMD
            grid_nearest_lanes(
                m, theta_lanes, values, offsets, inv_step, cand_lanes, flat, exact, p
            )  # fmt: skip
            if gain.diagonal:
                _delta_w_lanes(
                    m, start, cand_lanes, theta_lanes, theta_hat, gain.diag, dw_lanes, w_hat
                )  # fmt: skip
        for b in range(m):  # back to the env: θ_LS, then ΔW of the nearest candidate, reset
            n = start + b
            state.ok[n] = store_theta(lanes, b, n, theta_ls)
            if not state.ok[n]:
                state.delta_w[n] = np.nan
                state.best_index[n] = -1
                continue
            if not settings.search:  # a list or a non-diagonal Γ: searched between two passes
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
                state.best[n, i] = cand[i]
            if exact[b] and gain.diagonal:
                dw = dw_lanes[b]
            else:
                dw = _delta_w_env(cand, theta_hat, theta_ls, n, gain, work)
            _decide_env(n, cand, index, dw, sig.step[n], theta_hat, state, log, settings)
            total += log.switched[n]
    return total


def _instant_chunks_py(n_chunks, trig, dq, y, step, theta_hat, state, log, settings, gain, grid,
                       work):  # fmt: skip
    """:func:`instant_range` over ``n_chunks`` chunks of whole blocks on numba's threads (its
    arguments, ``work (n_chunks, _WORK_SIZE)``: a chunk's scratch); returns the number of
    switches. Records stay plain tuples here (see :func:`instant_range`)."""
    n = dq.shape[0]
    blocks = (n + LANES - 1) // LANES
    total = 0
    for c in nb.prange(n_chunks):  # whole blocks of LANES envs per chunk
        lo = c * blocks // n_chunks * LANES
        hi = min((c + 1) * blocks // n_chunks * LANES, n)
        total += instant_range(
            lo, hi, trig, dq, y, step, theta_hat, state, log, settings, gain, grid, work[c]
        )  # fmt: skip
    return total


instant_chunks = nb.njit(parallel=True, **JIT)(_instant_chunks_py)


@nb.njit(**JIT)
def decide_rows(rows, cands, index, step, theta_hat, state, log, settings, gain):
    """:func:`_decide_env` for envs ``rows`` with their nearest candidates ``cands (m, 8)``,
    ``index (m,)`` found outside (a list, or a non-diagonal Γ), at ``step (n,)``, resetting
    ``theta_hat (n, 8)``; returns the switch count. The records as plain tuples, as for
    :func:`instant_range`."""
    state, log = EnvState(*state), SwitchState(*log)
    settings, gain = Settings(*settings), Gain(*gain)
    cand, work = np.empty(_P), np.empty(_P)
    total = 0
    for r in range(rows.shape[0]):
        n = rows[r]
        for i in range(_P):
            cand[i] = cands[r, i]
        dw = _delta_w_env(cand, theta_hat, state.theta_ls, n, gain, work)
        _decide_env(n, cand, index[r], dw, step[n], theta_hat, state, log, settings)
        total += log.switched[n]
    return total


@nb.njit(**JIT)
def request_resets(req_index, req_theta, step, theta_hat, state, log, settings):
    """Requested resets (external-decision mode): env n to candidate ``req_index[n]`` (≥ 0),
    θ ``req_theta[n] (8,)``, where θ_LS is available and the dwell is over at ``step[n]``, in
    ``theta_hat (n, 8)``; returns the switch count. The records as plain tuples, as for
    :func:`instant_range`."""
    state, log, settings = EnvState(*state), SwitchState(*log), Settings(*settings)
    cand = np.empty(_P)
    total = 0
    for n in range(req_index.shape[0]):
        log.switched[n] = False
        if (
            req_index[n] >= 0
            and state.ok[n]
            and _dwell_over(step[n], log.last_step[n], settings.dt, settings.dwell)
        ):
            for i in range(_P):
                cand[i] = req_theta[n, i]
            _reset_env(n, cand, req_index[n], step[n], theta_hat, log)
            total += log.switched[n]
    return total
