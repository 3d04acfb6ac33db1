"""Compiled reductions over the samples of recorded traces, for :mod:`.metrics`.

Each one computes what a NumPy expression over a whole trace batch computed before it, in the
same order of operations, so the metrics are the same numbers to the bit (tests compare them
with the NumPy expressions, NaN, inf and empty windows included). The orders are NumPy 2's: a
sum over axis 1 of an ``(n, T, 3)`` array adds the samples one after the other, from 0.0; a sum
over the last axis of an ``(n, T)`` array is NumPy's pairwise summation (:func:`_pairwise_sum`);
``einsum("ntp,pq,ntq->nt")`` adds ``(e_p W_pq) e_q`` with p outer and q inner, from 0.0. Taking
these from a compiled loop instead of NumPy's machinery makes a batch's metrics about 5× faster
(they were a fifth of a Monte-Carlo run) and fixes these sums' order whatever NumPy's version.

Samples are selected by a window of steps ``[lo, hi)`` (the metrics' windows are contiguous)
and by ``valid (n, T)``; an invalid sample adds nothing, and neither does a square that is not
finite (as ``np.ma.power`` masked it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT

_PAIRWISE_BLOCK = 128  # NumPy's PW_BLOCKSIZE: below it, eight running sums; above, halves


@nb.njit(inline="always", **JIT)
def _pairwise_block(a, lo, n):
    """NumPy's pairwise sum of ``a[lo:lo + n]`` for n ≤ 128 (``pairwise_sum`` in its
    loops_utils): eight running sums, combined as a tree, then the rest one by one."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@nb.njit(**JIT)
def _pairwise_sum(a, n):
    """NumPy's pairwise sum of ``a[:n]``: above 128 values, the sum of the two halves (the
    first rounded down to a multiple of 8), recursively. The recursion runs on explicit stacks
    (numba's cache does not reload recursive functions: a crash)."""
    los, ns, stages = np.empty(64, np.int64), np.empty(64, np.int64), np.empty(64, np.int64)
    values = np.empty(64)
    top, n_values = 0, 0
    los[0], ns[0], stages[0] = 0, n, 0
    while top >= 0:
        lo, m = los[top], ns[top]
        half = m // 2 - (m // 2) % 8
        if m <= _PAIRWISE_BLOCK:
            values[n_values] = _pairwise_block(a, lo, m)
            n_values += 1
            top -= 1
        elif stages[top] == 0:  # the first half next
            stages[top] = 1
            top += 1
            los[top], ns[top], stages[top] = lo, half, 0
        elif stages[top] == 1:  # then the second
            stages[top] = 2
            top += 1
            los[top], ns[top], stages[top] = lo + half, m - half, 0
        else:  # both summed: their sum replaces them
            n_values -= 1
            values[n_values - 1] = values[n_values - 1] + values[n_values]
            top -= 1
    return values[0]


@nb.njit(inline="always", **JIT)
def _root_mean(total, count):
    """√(total / count) as np.ma's mean and sqrt gave it: NaN without samples or if not finite."""
    root = math.sqrt(total * 1.0 / count) if count else math.nan
    return root if math.isfinite(root) else math.nan


@nb.njit(**JIT)
def _rms_joints(x, valid, lo, hi, out):
    """``out (n, 3)`` := the RMS over the valid samples of steps [lo, hi) of ``x (n, T, 3)``;
    NaN where none, or where the result is not finite (as ``np.ma.sqrt`` masked it)."""
    for i in range(x.shape[0]):
        for j in range(x.shape[2]):
            total, count = 0.0, 0
            for t in range(lo, hi):
                square = x[i, t, j] * x[i, t, j]
                if valid[i, t] and math.isfinite(square):
                    total += square
                    count += 1
            out[i, j] = _root_mean(total, count)


@nb.njit(**JIT)
def _rms_scalar(x, valid, lo, hi, out):
    """``out (n,)`` := :func:`_rms_joints` for ``x (n, T)``, summed pairwise."""
    squares = np.empty(hi - lo)
    for i in range(x.shape[0]):
        count = 0
        for t in range(lo, hi):
            square = x[i, t] * x[i, t]
            keep = valid[i, t] and math.isfinite(square)
            squares[t - lo] = square if keep else 0.0
            count += keep
        total = _pairwise_sum(squares, hi - lo)
        out[i] = _root_mean(total, count)


@nb.njit(**JIT)
def _peak_joints(x, valid, lo, hi, out):
    """``out (n, 3)`` := max |x| over the valid samples of steps [lo, hi) of ``x (n, T, 3)``
    (NaN if one is NaN, or if there is none). A maximum does not depend on the order."""
    for i in range(x.shape[0]):
        for j in range(x.shape[2]):
            peak, any_valid = -math.inf, False
            for t in range(lo, hi):
                if valid[i, t]:
                    any_valid = True
                    a = abs(x[i, t, j])
                    if a > peak or a != a:
                        peak = a
                        if a != a:
                            break
            out[i, j] = peak if any_valid else math.nan


@nb.njit(**JIT)
def _quadratic_forms(estimate, truth, weight, index, out):
    """``out (n, T)`` := eᵀ W e per sample with e = ``estimate − truth`` (both ``(n, T, P)``),
    over the parameters ``index`` and ``weight (P, P)``, in einsum's order; each sample's sum
    runs on its own, so the loop over the samples is the inner one (packed code)."""
    parameters = np.empty((estimate.shape[2], estimate.shape[1]))
    for i in range(estimate.shape[0]):
        for t in range(estimate.shape[1]):
            for p in index:
                parameters[p, t] = estimate[i, t, p] - truth[i, t, p]
        acc = out[i]
        acc[:] = 0.0
        for p in index:
            for q in index:
                w = weight[p, q]
                for t in range(estimate.shape[1]):
                    acc[t] += parameters[p, t] * w * parameters[q, t]


@nb.njit(**JIT)
def _norms(x, out):
    """``out (n, T)`` := ‖x‖ per sample of ``x (n, T, 3)``, as ``np.linalg.norm(x, axis=-1)``."""
    for i in range(x.shape[0]):
        for t in range(x.shape[1]):
            total = 0.0
            for j in range(x.shape[2]):
                total += x[i, t, j] * x[i, t, j]
            out[i, t] = math.sqrt(total)


@nb.njit(**JIT)
def _torque_sums(tau, gravity_torque, valid, limit, effort, beyond, jumps, at_limit):
    """Per episode of ``tau (n, T, 3)`` [N·m]: ``effort (n,)`` := Σ ‖τ‖² and ``beyond (n,)`` :=
    Σ ‖τ − gravity_torque‖² over the valid samples; ``jumps (n, 3)`` := Σ |Δτ| over the steps
    between two valid samples; ``at_limit (n, 3)`` := the valid samples with
    |τ| ≥ ``limit (3,)``."""
    n_steps = tau.shape[1]
    squares, beyond_squares = np.empty(n_steps), np.empty(n_steps)
    for i in range(tau.shape[0]):
        for t in range(n_steps):
            total, total_beyond = 0.0, 0.0
            for j in range(3):
                total += tau[i, t, j] * tau[i, t, j]
                d = tau[i, t, j] - gravity_torque[i, t, j]
                total_beyond += d * d
            squares[t] = total if valid[i, t] else 0.0
            beyond_squares[t] = total_beyond if valid[i, t] else 0.0
        effort[i] = _pairwise_sum(squares, n_steps)
        beyond[i] = _pairwise_sum(beyond_squares, n_steps)
        for j in range(3):
            total, count = 0.0, 0
            for t in range(n_steps - 1):
                total += abs(tau[i, t + 1, j] - tau[i, t, j]) if valid[i, t] and valid[i, t + 1] \
                    else 0.0  # fmt: skip
            for t in range(n_steps):
                count += valid[i, t] and abs(tau[i, t, j]) >= limit[j]
            jumps[i, j], at_limit[i, j] = total, count


def norms(x: np.ndarray) -> np.ndarray:
    """‖x‖ per sample of ``x (n, T, 3)``, ``(n, T)``."""
    out = np.empty(x.shape[:2])
    _norms(np.ascontiguousarray(x, dtype=float), out)
    return out


def torque_sums(
    tau: np.ndarray, gravity_torque: np.ndarray, valid: np.ndarray, limit: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Σ‖τ‖² (n,), Σ‖τ − G‖² (n,), Σ|Δτ| (n, 3), samples at the limit (n, 3))`` over the
    valid samples of ``tau (n, T, 3)`` (see :func:`_torque_sums`)."""
    n = tau.shape[0]
    effort, beyond = np.empty(n), np.empty(n)
    jumps, at_limit = np.empty((n, 3)), np.empty((n, 3), dtype=np.int64)
    _torque_sums(np.ascontiguousarray(tau, dtype=float),
                 np.ascontiguousarray(gravity_torque, dtype=float),
                 np.ascontiguousarray(valid, dtype=bool), np.asarray(limit, dtype=float), effort,
                 beyond, jumps, at_limit)  # fmt: skip
    return effort, beyond, jumps, at_limit


def rms(x: np.ndarray, valid: np.ndarray, window: slice) -> np.ndarray:
    """RMS over the valid samples in ``window`` (of axis 1) of ``x (n, T, 3)`` or ``(n, T)``,
    ``(n, 3)`` or ``(n,)``; NaN where there are none."""
    lo, hi, _ = window.indices(x.shape[1])
    x, valid = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(valid, dtype=bool)
    if x.ndim == 3:
        out = np.empty((x.shape[0], x.shape[2]))
        _rms_joints(x, valid, lo, max(lo, hi), out)
    else:
        out = np.empty(x.shape[0])
        _rms_scalar(x, valid, lo, max(lo, hi), out)
    return out


def peak(x: np.ndarray, valid: np.ndarray, window: slice) -> np.ndarray:
    """max |x| over the valid samples in ``window`` of ``x (n, T, 3)``, ``(n, 3)``; NaN where
    there are none."""
    lo, hi, _ = window.indices(x.shape[1])
    out = np.empty((x.shape[0], x.shape[2]))
    _peak_joints(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(valid, dtype=bool),
                 lo, max(lo, hi), out)  # fmt: skip
    return out


def quadratic_forms(
    estimate: np.ndarray, truth: np.ndarray, weight: np.ndarray, index: tuple[int, ...]
) -> np.ndarray:
    """eᵀ W e per sample, ``(n, T)``, with e = ``estimate − truth`` (both ``(n, T, P)``) over
    the parameters ``index`` and the rows and columns ``index`` of ``weight (P, P)``."""
    out = np.empty(estimate.shape[:2])
    _quadratic_forms(
        np.ascontiguousarray(estimate, dtype=float), np.ascontiguousarray(truth, dtype=float),
        np.ascontiguousarray(weight, dtype=float), np.asarray(index, np.int64), out,
    )  # fmt: skip
    return out
