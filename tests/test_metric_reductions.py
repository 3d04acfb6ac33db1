"""The compiled reductions behind the metrics give the numbers of the NumPy expressions they
replaced, to the bit: masked means and maxima (np.ma), einsum's quadratic forms, np.linalg.norm,
and the sums over the torque trace; on traces with NaN, inf, overflowing squares, invalid tails,
episodes without a valid sample and empty windows."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from phantom_mmac.evaluate import reductions

RNG_SEED = 72050


def _numpy_rms(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The metrics' RMS before: a masked mean of the squares, NaN where masked."""
    mask = ~valid if x.ndim == 2 else np.broadcast_to(~valid[..., None], x.shape)
    with np.errstate(over="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an empty window's mean
        out = np.sqrt(np.ma.mean(np.ma.masked_array(x, mask=mask) ** 2, axis=1))
    return np.ma.filled(out.astype(float), np.nan)


def _numpy_peak(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    mask = np.broadcast_to(~valid[..., None], x.shape)
    peak = np.ma.max(np.abs(np.ma.masked_array(x, mask=mask)), axis=1)
    return np.ma.filled(peak.astype(float), np.nan)


def _traces(rng: np.random.Generator, n: int, steps: int, joints: int = 3):
    """Values over twenty decades, some NaN, inf or overflowing when squared, and ``valid``
    with invalid tails (an episode that diverged), one episode never valid."""
    x = rng.normal(size=(n, steps, joints)) * 10.0 ** rng.uniform(-10, 10, (n, steps, joints))
    u = rng.random(x.shape)
    x[u < 0.01] = np.nan
    x[(u >= 0.01) & (u < 0.02)] = np.inf
    x[(u >= 0.02) & (u < 0.03)] = 1e200
    x[(u >= 0.03) & (u < 0.04)] = -0.0
    valid = np.ones((n, steps), dtype=bool)
    for i in range(n):
        valid[i, rng.integers(0, steps + 1) :] = False
    valid[0] = False
    return x, valid


@pytest.mark.parametrize("steps", [1, 7, 8, 9, 129, 300, 1700])
def test_rms_and_peak_are_the_masked_array_numbers(steps):
    rng = np.random.default_rng(RNG_SEED + steps)
    x, valid = _traces(rng, 12, steps)
    norm = x[..., 0]
    windows = [slice(None), slice(0, steps // 3 + 1), slice(steps // 2, steps), slice(3, 3)]
    for window in windows:
        for data in (x, norm):
            expected = _numpy_rms(np.ascontiguousarray(data[:, window]),
                                  np.ascontiguousarray(valid[:, window]))  # fmt: skip
            got = reductions.rms(data, valid, window)
            np.testing.assert_array_equal(got, expected)
        if window.start != window.stop:
            expected = _numpy_peak(np.ascontiguousarray(x[:, window]),
                                   np.ascontiguousarray(valid[:, window]))  # fmt: skip
            np.testing.assert_array_equal(reductions.peak(x, valid, window), expected)
    assert np.isnan(reductions.rms(x, valid, slice(3, 3))).all()  # an empty window


@pytest.mark.parametrize("n", [0, 1, 5, 8, 9, 127, 128, 129, 136, 257, 1000, 4800, 9601])
def test_pairwise_sum_is_numpys(n):
    rng = np.random.default_rng(RNG_SEED + 100 + n)
    a = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8, size=n)
    assert reductions._pairwise_sum(a, n) == np.sum(a) or (n == 0 and np.sum(a) == 0.0)


def test_quadratic_forms_are_einsums():
    rng = np.random.default_rng(RNG_SEED + 200)
    estimate = rng.normal(size=(6, 333, 8)) * 10.0 ** rng.uniform(-4, 4, size=(6, 333, 8))
    truth = rng.normal(size=(6, 333, 8))
    estimate[2, 10, 3] = np.nan
    weight = np.linalg.inv(np.diag(rng.uniform(0.1, 10.0, 8)) + 0.05 * rng.normal(size=(8, 8)))
    err = estimate - truth
    expected = np.einsum("ntp,pq,ntq->nt", err, weight, err)
    got = reductions.quadratic_forms(estimate, truth, weight, tuple(range(8)))
    np.testing.assert_array_equal(got, expected)
    idx = [6, 7]
    sub = err[..., idx]
    expected = np.einsum("ntp,pq,ntq->nt", sub, weight[np.ix_(idx, idx)], sub)
    np.testing.assert_array_equal(reductions.quadratic_forms(estimate, truth, weight, (6, 7)),
                                  expected)  # fmt: skip


def test_norms_and_torque_sums_are_the_numpy_expressions():
    rng = np.random.default_rng(RNG_SEED + 300)
    tau, valid = _traces(rng, 10, 517)
    gravity_torque = rng.normal(size=tau.shape) * 0.1
    limit = np.array([0.3, 0.2, 0.1])
    tau[1, :, 0] = np.where(rng.random(517) < 0.5, 0.3, -0.3)  # at the limit, either sign
    with np.errstate(over="ignore", invalid="ignore"):
        np.testing.assert_array_equal(reductions.norms(tau), np.linalg.norm(tau, axis=-1))
        effort = np.sum(np.where(valid, np.sum(tau**2, axis=-1), 0.0), axis=1)
        beyond = np.sum(np.where(valid, np.sum((tau - gravity_torque) ** 2, axis=-1), 0.0), axis=1)
        both = (valid[:, 1:] & valid[:, :-1])[..., None]
        jumps = np.where(both, np.abs(np.diff(tau, axis=1)), 0.0).sum(axis=1)
        at_limit = ((np.abs(tau) >= limit) & valid[..., None]).sum(axis=1)
        got = reductions.torque_sums(tau, gravity_torque, valid, limit)
    for value, expected in zip(got, (effort, beyond, jumps, at_limit), strict=True):
        np.testing.assert_array_equal(value, expected)
    assert got[3][1, 0] == np.count_nonzero(valid[1])
