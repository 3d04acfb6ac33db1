"""Compiled reductions over the samples of recorded traces, for :mod:`.metrics`.

Every result of an episode depends only on that episode's own samples, added in the order of
its steps by plain IEEE-754 operations (no fastmath, no FMA contraction): an episode's results
are the same bits alone or at any position of any batch, and on any IEEE-754 machine.

The sums over the steps of an episode (the RMS's squares, the efforts and energies, the total
variation) are compensated (:func:`_two_sum`): each addition's rounding error is computed
exactly and the errors are added apart, then to the sum at the end (Neumaier's scheme, with
Knuth's TwoSum for the errors: Sum2 in Ogita, Rump and Oishi, "Accurate sum and dot product",
SIAM J. Sci. Comput. 26, 2005). The result is as accurate as if summed in twice the working
precision and then rounded: for N terms of sum s, |error| ≤ u·|s| + γ²_{N−1}·Σ|xᵢ| with u =
2⁻⁵³ and γ_k = k·u / (1 − k·u). These sums' terms are never negative, so that is about one
rounding for any trace length (a plain running sum's bound grows as N·u). The few-term sums
within one sample (‖e‖² over 3 joints, eᵀWe over 8 × 8 parameters) are plain running sums from
0.0 in index order.

Samples are selected by a window of steps ``[lo, hi)`` (the metrics' windows are contiguous)
and by ``valid (n, T)``; an invalid sample adds nothing, and in an RMS neither does a square
that is not finite (a NaN, infinite or overflowing sample is an outlier the RMS leaves out;
the peak reports it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT


@nb.njit(inline="always", **JIT)
def _two_sum(total, error, x):
    """``(total + x rounded, error + that addition's exact rounding error)``: one step of the
    compensated sum (Knuth's TwoSum: exact for operands of any magnitude, no branch). Exact
    only if the operations run as written: the JIT options allow no fastmath reassociation."""
    s = total + x
    z = s - total
    return s, error + ((total - (s - z)) + (x - z))


@nb.njit(inline="always", **JIT)
def _finish(total, error):
    """The compensated sum's value: ``total`` corrected by the summed errors. Once the running
    total is infinite or NaN the errors are NaN (inf − inf) and the total alone is the result
    (an infinite or NaN sum, as a plain sum gives it)."""
    return total + error if math.isfinite(total) else total


@nb.njit(inline="always", **JIT)
def _root_mean(total, count):
    """√(total / count): NaN without samples, or if the sum of squares overflowed."""
    root = math.sqrt(total / count) if count else math.nan
    return root if math.isfinite(root) else math.nan


@nb.njit(**JIT)
def _rms_joints(x, valid, lo, hi, out):
    """``out (n, J)`` := per joint, the RMS over the valid samples of steps [lo, hi) of
    ``x (n, T, J)`` whose square is finite; NaN where there are none (:func:`_root_mean`)."""
    for i in range(x.shape[0]):
        for j in range(x.shape[2]):
            total, error, count = 0.0, 0.0, 0
            for t in range(lo, hi):
                square = x[i, t, j] * x[i, t, j]
                if valid[i, t] and math.isfinite(square):
                    total, error = _two_sum(total, error, square)
                    count += 1
            out[i, j] = _root_mean(_finish(total, error), count)


@nb.njit(**JIT)
def _peak_joints(x, valid, lo, hi, out):
    """``out (n, J)`` := max |x| over the valid samples of steps [lo, hi) of ``x (n, T, J)``;
    NaN if one of them is NaN, or if there is none."""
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
    """``out (n, T)`` := eᵀ W e per sample with e = ``estimate − truth`` (both ``(n, T, P)``)
    over the parameters ``index`` and ``weight (P, P)``: per sample, the terms (e_p W_pq) e_q
    added from 0.0, p outer and q inner in the order of ``index``. The samples' sums are
    independent, so the loop over the samples is the inner one (the compiler packs it into
    vector instructions without reordering any one sum)."""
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
    """``out (n, T)`` := ‖x‖ per sample of ``x (n, T, J)``: √ of the squares added from 0.0
    (infinite where a square overflows)."""
    for i in range(x.shape[0]):
        for t in range(x.shape[1]):
            total = 0.0
            for j in range(x.shape[2]):
                total += x[i, t, j] * x[i, t, j]
            out[i, t] = math.sqrt(total)


@nb.njit(**JIT)
def _square_sums(x, offset, weight, valid, lo, hi, out):
    """``out (n,)`` := per episode, the compensated sum over the valid samples of steps
    [lo, hi) of Σ_j (x − offset)² · weight_j, with ``x``, ``offset`` ``(n, T, J)`` and
    ``weight (J,)``; the J terms of a sample are added from 0.0 in joint order. A NaN or
    infinite sample makes the sum NaN or infinite."""
    for i in range(x.shape[0]):
        total, error = 0.0, 0.0
        for t in range(lo, hi):
            if valid[i, t]:
                square = 0.0
                for j in range(x.shape[2]):
                    d = x[i, t, j] - offset[i, t, j]
                    square += d * d * weight[j]
                total, error = _two_sum(total, error, square)
        out[i] = _finish(total, error)


@nb.njit(**JIT)
def _variation_and_saturation(tau, valid, limit, jumps, at_limit):
    """Per episode of ``tau (n, T, J)``: ``jumps (n, J)`` := the compensated Σ |Δτ| over the
    steps between two valid samples; ``at_limit (n, J)`` := the number of valid samples with
    |τ| ≥ ``limit (J,)``."""
    n_steps = tau.shape[1]
    for i in range(tau.shape[0]):
        for j in range(tau.shape[2]):
            total, error, count = 0.0, 0.0, 0
            for t in range(n_steps - 1):
                if valid[i, t] and valid[i, t + 1]:
                    total, error = _two_sum(total, error, abs(tau[i, t + 1, j] - tau[i, t, j]))
            for t in range(n_steps):
                count += valid[i, t] and abs(tau[i, t, j]) >= limit[j]
            jumps[i, j], at_limit[i, j] = _finish(total, error), count


@nb.njit(**JIT)
def _positive_work(tau, q, q_start, valid, lo, hi, out):
    """``out (n,)`` := per episode, the compensated sum over the valid samples of steps
    [lo, hi) of Σ_j max(τ_j · Δq_j, 0), Δq = q[t] − q[t − 1] and q[−1] = ``q_start (n, J)``:
    the work each joint's torque, held over the step, does on the arm, counted where it is
    positive (added from 0.0 in joint order)."""
    for i in range(tau.shape[0]):
        total, error = 0.0, 0.0
        for t in range(lo, hi):
            if valid[i, t]:
                work = 0.0
                for j in range(tau.shape[2]):
                    before = q[i, t - 1, j] if t > 0 else q_start[i, j]
                    work += max(tau[i, t, j] * (q[i, t, j] - before), 0.0)
                total, error = _two_sum(total, error, work)
        out[i] = _finish(total, error)


@nb.njit(**JIT)
def _reversals(x, valid, out):
    """``out (n, J)`` := per joint, how often the increment x[t] − x[t − 1] between two valid
    samples changes sign; increments of 0 carry the previous sign."""
    for i in range(x.shape[0]):
        for j in range(x.shape[2]):
            count, sign = 0, 0.0
            for t in range(1, x.shape[1]):
                if valid[i, t] and valid[i, t - 1]:
                    step = x[i, t, j] - x[i, t - 1, j]
                    if step != 0.0:
                        current = 1.0 if step > 0.0 else -1.0
                        count += sign != 0.0 and current != sign
                        sign = current
            out[i, j] = count


def norms(x: np.ndarray) -> np.ndarray:
    """‖x‖ per sample of ``x (n, T, 3)`` (any unit), ``(n, T)`` in that unit; infinite where a
    component's square overflows."""
    out = np.empty(x.shape[:2])
    _norms(np.ascontiguousarray(x, dtype=float), out)
    return out


def _floats(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def square_sums(
    x: np.ndarray, offset: np.ndarray, weight: np.ndarray, valid: np.ndarray, window: slice
) -> np.ndarray:
    """Σ over the valid samples in ``window`` (of axis 1, the steps) of Σ_j weight_j ·
    (x − offset)², ``(n,)``, for ``x``, ``offset`` ``(n, T, J)``, ``weight (J,)`` and
    ``valid (n, T)``; the unit is weight's × x's squared (see :func:`_square_sums`). An
    episode without valid samples in the window gives 0."""
    lo, hi, _ = window.indices(x.shape[1])
    out = np.empty(x.shape[0])
    _square_sums(_floats(x), _floats(offset), _floats(weight),
                 np.ascontiguousarray(valid, dtype=bool), lo, max(lo, hi), out)  # fmt: skip
    return out


def torque_sums(
    tau: np.ndarray, gravity_torque: np.ndarray, valid: np.ndarray, limit: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Σ‖τ‖² (n,) [N²·m²], Σ‖τ − G‖² (n,) [N²·m²], Σ|Δτ| (n, 3) [N·m], samples at the limit
    (n, 3) int)`` over the valid samples of ``tau (n, T, 3)`` [N·m], with ``gravity_torque``
    G ``(n, T, 3)`` [N·m], ``valid (n, T)`` and ``limit (3,)`` [N·m] (see
    :func:`square_sums` and :func:`_variation_and_saturation`). An episode without valid
    samples gives 0 everywhere."""
    n, joints = tau.shape[0], tau.shape[2]
    ones, whole = np.ones(joints), slice(None)
    effort = square_sums(tau, np.zeros_like(tau, dtype=float), ones, valid, whole)
    beyond = square_sums(tau, gravity_torque, ones, valid, whole)
    jumps, at_limit = np.empty((n, joints)), np.empty((n, joints), dtype=np.int64)
    _variation_and_saturation(_floats(tau), np.ascontiguousarray(valid, dtype=bool),
                              np.asarray(limit, dtype=float), jumps, at_limit)  # fmt: skip
    return effort, beyond, jumps, at_limit


def positive_work(
    tau: np.ndarray, q: np.ndarray, q_start: np.ndarray, valid: np.ndarray, window: slice
) -> np.ndarray:
    """Σ over the valid samples in ``window`` of Σ_j max(τ_j Δq_j, 0) [J], ``(n,)``, for the
    torque ``tau (n, T, 3)`` [N·m] held over each step, the joint angles ``q (n, T, 3)`` [rad]
    after each step and ``q_start (n, 3)`` [rad] before the first (see
    :func:`_positive_work`)."""
    lo, hi, _ = window.indices(tau.shape[1])
    out = np.empty(tau.shape[0])
    _positive_work(_floats(tau), _floats(q), _floats(q_start),
                   np.ascontiguousarray(valid, dtype=bool), lo, max(lo, hi), out)  # fmt: skip
    return out


def reversals(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """How often the increment of ``x (n, T, J)`` between two valid samples changes sign, per
    joint, ``(n, J)`` (float counts); increments of 0 carry the sign before them."""
    out = np.empty((x.shape[0], x.shape[2]))
    _reversals(_floats(x), np.ascontiguousarray(valid, dtype=bool), out)
    return out


def rms(x: np.ndarray, valid: np.ndarray, window: slice) -> np.ndarray:
    """RMS over the valid samples in ``window`` (of axis 1, the steps) of ``x (n, T, 3)`` or
    ``(n, T)``, ``(n, 3)`` or ``(n,)`` in the unit of ``x``, with ``valid (n, T)``. Samples whose
    square is not finite are left out; NaN where no sample is left (an empty window, an episode
    without valid samples there) or where the sum of squares overflows."""
    lo, hi, _ = window.indices(x.shape[1])
    x, valid = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(valid, dtype=bool)
    joints = x.reshape(x.shape[0], x.shape[1], -1)  # (n, T) as one joint: a view
    out = np.empty((x.shape[0], joints.shape[2]))
    _rms_joints(joints, valid, lo, max(lo, hi), out)
    return out if x.ndim == 3 else out[:, 0]


def peak(x: np.ndarray, valid: np.ndarray, window: slice) -> np.ndarray:
    """max |x| over the valid samples in ``window`` (of axis 1) of ``x (n, T, 3)``, ``(n, 3)``
    in the unit of ``x``, with ``valid (n, T)``; NaN where one of them is NaN or there is
    none."""
    lo, hi, _ = window.indices(x.shape[1])
    out = np.empty((x.shape[0], x.shape[2]))
    _peak_joints(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(valid, dtype=bool),
          lo, max(lo, hi), out)  # fmt: skip
    return out


def quadratic_forms(
    estimate: np.ndarray, truth: np.ndarray, weight: np.ndarray, index: tuple[int, ...]
) -> np.ndarray:
    """eᵀ W e per sample, ``(n, T)``, with e = ``estimate − truth`` (both ``(n, T, P)``) over
    the parameters ``index`` and the rows and columns ``index`` of ``weight (P, P)`` (units:
    those of eᵀWe, e.g. J for θ̃ in SI and W = Γ⁻¹). See :func:`_quadratic_forms` for the order."""
    out = np.empty(estimate.shape[:2])
    _quadratic_forms(
        np.ascontiguousarray(estimate, dtype=float), np.ascontiguousarray(truth, dtype=float),
        np.ascontiguousarray(weight, dtype=float), np.asarray(index, np.int64), out,
    )  # fmt: skip
    return out
