"""The compiled reductions behind the metrics: exact where every partial sum is exact (integer
traces), within a stated rounding bound of correctly rounded references (``math.fsum``, Python's
``math.sqrt`` and ``math.hypot``) on values over twenty decades, the compensation doing its work
where a running sum loses every small term, an episode's results the same bits alone or at any
position of any batch, and the masks, windows, NaN, inf and overflow as documented."""

from __future__ import annotations

import math

import numpy as np
import pytest

from phantom_mmac.evaluate import reductions

RNG_SEED = 72050
U = 2.0**-53  # unit roundoff of IEEE-754 double precision
LIMIT = np.array([0.3, 0.2, 0.1])  # N·m


def _traces(rng: np.random.Generator, n: int, steps: int, joints: int = 3):
    """Values over twenty decades, some NaN, inf or overflowing when squared, −0.0, and
    ``valid`` with invalid tails (an episode that diverged), episode 0 never valid."""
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


def _finite_traces(rng: np.random.Generator, n: int, steps: int):
    """Finite values over twenty decades (no square overflows) with random gaps in ``valid``."""
    x = rng.normal(size=(n, steps, 3)) * 10.0 ** rng.uniform(-10, 10, (n, steps, 3))
    return x, rng.random((n, steps)) < 0.8


def _sum(terms: np.ndarray) -> float:
    """The correctly rounded sum of non-negative ``terms``: NaN if one is NaN, inf if one is
    inf (math.fsum refuses some of these)."""
    if np.isnan(terms).any():
        return math.nan
    return math.inf if np.isinf(terms).any() else math.fsum(terms.tolist())


def _same_bits(a: np.ndarray, b: np.ndarray) -> None:
    """Equal to the bit (NaN's payload and −0.0 included), not merely equal as numbers."""
    a, b = np.ascontiguousarray(a).reshape(-1), np.ascontiguousarray(b).reshape(-1)
    assert a.shape == b.shape and a.dtype == b.dtype
    np.testing.assert_array_equal(a.view(f"u{a.itemsize}"), b.view(f"u{b.itemsize}"))


def _all(x: np.ndarray, valid: np.ndarray, gravity_torque: np.ndarray) -> list[np.ndarray]:
    """Every public reduction over the episodes ``x (n, T, 3)``, in several windows."""
    steps = x.shape[1]
    enorm = reductions.norms(x)
    out = [enorm]
    for window in (slice(None), slice(0, steps // 3 + 1), slice(steps // 2, steps)):
        out += [reductions.rms(x, valid, window), reductions.rms(enorm, valid, window),
                reductions.peak(x, valid, window)]  # fmt: skip
    out += list(reductions.torque_sums(x, gravity_torque, valid, LIMIT))
    params = np.concatenate([x, x[..., ::-1], x[..., :2]], axis=-1)  # (n, T, 8)
    weight = np.arange(64.0).reshape(8, 8) / 64.0 - 0.3
    out += [reductions.quadratic_forms(params, 0.5 * params, weight, tuple(range(8))),
            reductions.quadratic_forms(params, 0.5 * params, weight, (6, 7))]  # fmt: skip
    return out


def test_an_episodes_reductions_are_the_same_bits_in_any_batch():
    """Episodes alone, in a batch of 3 at each position, and in a batch of 64 in two orders:
    the same bits for every reduction (nothing depends on the batch's size or layout)."""
    rng = np.random.default_rng(RNG_SEED)
    x, valid = _traces(rng, 64, 1299)
    gravity_torque = rng.normal(size=x.shape) * 0.1
    batch = _all(x, valid, gravity_torque)
    order = rng.permutation(64)
    for got, expected in zip(_all(x[order], valid[order], gravity_torque[order]), batch,
                             strict=True):  # fmt: skip
        _same_bits(got, expected[order])
    for k in (0, 1, 17, 63):
        alone = _all(x[k : k + 1], valid[k : k + 1], gravity_torque[k : k + 1])
        for got, expected in zip(alone, batch, strict=True):
            _same_bits(got[0], expected[k])
        for position in range(3):
            rows = rng.choice(np.delete(np.arange(64), k), size=3, replace=False)
            rows[position] = k
            three = _all(x[rows], valid[rows], gravity_torque[rows])
            for got, expected in zip(three, batch, strict=True):
                _same_bits(got[position], expected[k])


@pytest.mark.parametrize("steps", [1, 7, 300, 4800])
def test_reductions_of_integer_traces_are_exact(steps):
    """Small integers: every square, product and partial sum is an exact double, so each sum is
    exact whatever its order and the results are exactly the masked NumPy expressions (then one
    rounding of the mean and one of the root): a missed or extra sample would show."""
    rng = np.random.default_rng(RNG_SEED + steps)
    n = 9
    x = rng.integers(-50, 51, size=(n, steps, 3)).astype(float)
    gravity_torque = rng.integers(-5, 6, size=x.shape).astype(float)
    valid = rng.random((n, steps)) < 0.7
    valid[1] = False
    valid[2] = True
    windows = [slice(None), slice(0, steps // 3 + 1), slice(steps // 2, steps), slice(-5, None)]
    for window in windows:
        ok, xs = valid[:, window], x[:, window]
        count = ok.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            squares = np.where(ok[..., None], xs**2, 0.0).sum(axis=1)
            expected = np.where(count[:, None] > 0, np.sqrt(squares / count[:, None]), np.nan)
        _same_bits(reductions.rms(x, valid, window), expected)
        _same_bits(reductions.rms(x[..., 1], valid, window), expected[:, 1])
        peak = np.where(ok[..., None], np.abs(xs), -np.inf).max(axis=1, initial=-np.inf)
        _same_bits(reductions.peak(x, valid, window), np.where(count[:, None] > 0, peak, np.nan))
    _same_bits(reductions.norms(x), np.sqrt((x**2).sum(axis=-1)))
    effort, beyond, jumps, at_limit = reductions.torque_sums(x, gravity_torque, valid, LIMIT * 100)
    _same_bits(effort, np.where(valid, (x**2).sum(axis=-1), 0.0).sum(axis=1))
    _same_bits(beyond, np.where(valid, ((x - gravity_torque) ** 2).sum(axis=-1), 0.0).sum(axis=1))
    both = (valid[:, 1:] & valid[:, :-1])[..., None]
    _same_bits(jumps, np.where(both, np.abs(np.diff(x, axis=1)), 0.0).sum(axis=1))
    _same_bits(at_limit, ((np.abs(x) >= LIMIT * 100) & valid[..., None]).sum(axis=1))
    assert (at_limit > 0).any() and (at_limit < valid.sum(axis=1)[:, None]).any()
    e = rng.integers(-20, 21, size=(n, steps, 8)).astype(float)
    weight = rng.integers(-3, 4, size=(8, 8)).astype(float)
    _same_bits(reductions.quadratic_forms(e, np.zeros_like(e), weight, tuple(range(8))),
               np.einsum("ntp,pq,ntq->nt", e, weight, e))  # fmt: skip
    _same_bits(reductions.quadratic_forms(e, np.zeros_like(e), weight, (6, 7)),
               np.einsum("ntp,pq,ntq->nt", e[..., 6:], weight[6:, 6:], e[..., 6:]))  # fmt: skip


@pytest.mark.parametrize("steps", [1, 9, 300, 4800])
def test_rms_is_within_a_few_roundings_of_the_exact_sum(steps):
    """Against √(fsum / count) from the same squares (x·x is one IEEE rounding either way) on
    traces with NaN, inf, overflowing squares, invalid tails and an episode never valid. Error
    bound 6u: the compensated sum is within u + γ²_{T−1} ≈ u of the exact sum of the squares and
    fsum within ½u; the division adds u and the root halves all that and adds u, on each side
    (under 4u together; with a plain running sum the bound would be T·u/2, 2.7e-13 at 4800)."""
    rng = np.random.default_rng(RNG_SEED + 10 + steps)
    x, valid = _traces(rng, 12, steps)
    windows = [slice(None), slice(0, steps // 3 + 1), slice(steps // 2, steps)]
    for window in windows:
        lo, hi, _ = window.indices(steps)
        for data in (x, x[..., 1:2]):  # (n, T, 3) and, as (n, T), one joint
            got = reductions.rms(data if data.shape[2] == 3 else data[..., 0], valid, window)
            with np.errstate(over="ignore"):
                squares = (data * data)[:, lo:hi]
            keep = valid[:, lo:hi, None] & np.isfinite(squares)
            expected = np.full((len(data), data.shape[2]), np.nan)
            for i, j in np.ndindex(expected.shape):
                kept = squares[i, keep[i, :, j], j]
                if len(kept):
                    expected[i, j] = math.sqrt(_sum(kept) / len(kept))
            expected = expected if data.shape[2] == 3 else expected[:, 0]
            np.testing.assert_array_equal(np.isnan(got), np.isnan(expected))
            np.testing.assert_allclose(got, expected, rtol=6 * U, atol=0.0)
    assert np.isnan(reductions.rms(x, valid, slice(None))[0]).all()  # never valid


def test_torque_sums_are_within_a_few_roundings_of_the_exact_sums():
    """effort, beyond against fsum of all the valid samples' rounded squares: each sample's
    three squares added from 0.0 are within γ₂ ≈ 2u of their exact sum (terms ≥ 0), the
    compensated sum over the steps within u + γ²_{T−1}, fsum within ½u: bound 4u. jumps against
    fsum of the same |Δτ| (one IEEE subtraction either way): bound 2u. On finite traces over
    twenty decades; NaN, inf and overflow separately below."""
    rng = np.random.default_rng(RNG_SEED + 300)
    tau, valid = _finite_traces(rng, 10, 4800)
    gravity_torque = rng.normal(size=tau.shape) * 10.0 ** rng.uniform(-10, 10, tau.shape)
    valid[3] = False
    effort, beyond, jumps, at_limit = reductions.torque_sums(tau, gravity_torque, valid, LIMIT)
    both = valid[:, 1:] & valid[:, :-1]
    for i in range(len(tau)):
        np.testing.assert_allclose(effort[i], _sum((tau[i, valid[i]] ** 2).ravel()), rtol=4 * U)
        d = tau[i, valid[i]] - gravity_torque[i, valid[i]]
        np.testing.assert_allclose(beyond[i], _sum((d * d).ravel()), rtol=4 * U)
        steps = np.abs(tau[i, 1:] - tau[i, :-1])[both[i]]
        np.testing.assert_allclose(jumps[i], [_sum(steps[:, j]) for j in range(3)], rtol=2 * U)
        np.testing.assert_array_equal(at_limit[i], (np.abs(tau[i, valid[i]]) >= LIMIT).sum(0))
    assert effort[3] == beyond[3] == 0.0 and (jumps[3] == 0.0).all() and (at_limit[3] == 0).all()
    assert at_limit.dtype == np.int64


def test_compensated_sums_keep_the_small_terms():
    """1 followed by 2¹⁶ terms of 2⁻⁵⁴ (a quarter of 1's ulp): a running sum rounds every
    addition back to 1; the compensated sums give the exact 1 + 2⁻³⁸."""
    n = 2**16
    tau = np.zeros((1, n + 1, 3))
    tau[0, 0, 0], tau[0, 1:, 0] = 1.0, 2.0**-27  # squares: 1 and 2⁻⁵⁴
    valid = np.ones((1, n + 1), dtype=bool)
    effort, beyond, _, _ = reductions.torque_sums(tau, np.zeros_like(tau), valid, LIMIT)
    assert effort[0] == beyond[0] == 1.0 + 2.0**-38 != 1.0
    assert reductions.rms(tau, valid, slice(None))[0, 0] == math.sqrt((1.0 + 2.0**-38) / (n + 1))
    # total variation: a step of 1 (−1 to 0), then 2¹⁶ steps of 2⁻⁵⁴ (0, 2⁻⁵⁴, 0, ...)
    tau = np.zeros((1, n + 2, 3))
    tau[0, 0, 0], tau[0, 2::2, 0] = -1.0, 2.0**-54
    valid = np.ones((1, n + 2), dtype=bool)
    assert reductions.torque_sums(tau, tau, valid, LIMIT)[2][0, 0] == 1.0 + 2.0**-38


def test_quadratic_forms_are_within_the_bound_of_a_plain_sum():
    """Against fsum of the P² products per sample (the errors e = estimate − truth are one IEEE
    subtraction either way), with a non-symmetric weight (terms of both signs). A running sum of
    m = P² products of two multiplications each is within γ_{m+1}·Σ|terms| of the exact value
    (Higham, Accuracy and Stability, §3.1), fsum of the rounded products within γ₂·Σ|terms| +
    ½u|value|: bound (P² + 5)·u·Σ|terms|. NaN where an estimate is NaN."""
    rng = np.random.default_rng(RNG_SEED + 200)
    estimate = rng.normal(size=(6, 333, 8)) * 10.0 ** rng.uniform(-4, 4, size=(6, 333, 8))
    truth = rng.normal(size=(6, 333, 8))
    estimate[2, 10, 3] = np.nan
    weight = np.linalg.inv(np.diag(rng.uniform(0.1, 10.0, 8)) + 0.05 * rng.normal(size=(8, 8)))
    err = estimate - truth
    for index in (tuple(range(8)), (6, 7)):
        got = reductions.quadratic_forms(estimate, truth, weight, index)
        e = err[..., list(index)]
        terms = e[..., :, None] * weight[np.ix_(index, index)] * e[..., None, :]
        terms = terms.reshape(*e.shape[:2], -1)
        expected = np.array([[math.fsum(s) for s in row] for row in terms.tolist()])
        bound = (len(index) ** 2 + 5) * U * np.abs(terms).sum(axis=-1)
        nan = np.isnan(expected)
        np.testing.assert_array_equal(np.isnan(got), nan)
        assert (np.abs(got - expected)[~nan] <= bound[~nan]).all()
        assert nan.sum() == (len(index) == 8)  # θ̂₄'s NaN counts only where it is summed


def test_norms_are_within_a_few_roundings_of_hypot():
    """‖x‖ of three components against math.hypot (correctly rounded within 1 ulp): three
    rounded squares added from 0.0 are within γ₃ of the exact ‖x‖², the root halves that and
    adds u: bound 5u with hypot's 2u. Where a component is NaN the norm is NaN (hypot's inf if
    another is inf: not here), else where a square overflows it is inf."""
    rng = np.random.default_rng(RNG_SEED + 400)
    x, _ = _traces(rng, 5, 700)
    got = reductions.norms(x)
    expected = np.array([[math.hypot(*s) for s in row] for row in x.tolist()])
    nan = np.isnan(x).any(axis=-1)
    overflow = (np.abs(x) > 1e155).any(axis=-1) & ~nan
    assert nan.any() and overflow.any()
    assert np.isnan(got[nan]).all() and (got[overflow] == np.inf).all()
    rest = ~nan & ~overflow
    np.testing.assert_allclose(got[rest], expected[rest], rtol=5 * U, atol=0.0)


def test_windows_masks_and_non_finite_samples():
    """Empty windows and episodes without valid samples give NaN RMS and peak; a NaN, infinite
    or overflowing sample is left out of the RMS (the rest still counts) but is the peak; an RMS
    whose finite squares overflow when added is NaN; invalid samples add nothing anywhere."""
    x = np.array([[[3.0], [np.nan], [4.0], [np.inf], [1e200], [-0.0]]]).repeat(3, axis=2)
    x[0, :, 1] = [1e154, 1e154, 1e154, 0.0, 0.0, 0.0]  # squares 1e308: finite, their sum not
    x[0, :, 2] = [-2.0, 5.0, 1e300, 7.0, -9.0, 0.0]
    valid = np.ones((1, 6), dtype=bool)
    rms, peak = reductions.rms(x, valid, slice(None))[0], reductions.peak(x, valid, slice(None))[0]
    assert rms[0] == math.sqrt(25.0 / 3.0)  # 3, 4 and −0.0; NaN, inf, 1e200 left out
    assert math.isnan(rms[1])
    assert math.isnan(peak[0]) and peak[1] == 1e154
    assert rms[2] == math.sqrt((4.0 + 25.0 + 49.0 + 81.0) / 5.0) and peak[2] == 1e300
    valid[0, 1:3] = False  # the NaN and the 1e300 invalid
    assert reductions.peak(x, valid, slice(None))[0, 0] == math.inf
    assert reductions.rms(x, valid, slice(None))[0, 2] == math.sqrt((4.0 + 49.0 + 81.0) / 4.0)
    assert reductions.peak(x, valid, slice(None))[0, 2] == 9.0
    for window in (slice(3, 3), slice(5, 2), slice(10, None)):
        assert np.isnan(reductions.rms(x, valid, window)).all()
        assert np.isnan(reductions.rms(x[..., 0], valid, window)).all()
        assert np.isnan(reductions.peak(x, valid, window)).all()
    never = np.zeros_like(valid)
    assert np.isnan(reductions.rms(x, never, slice(None))).all()
    assert np.isnan(reductions.peak(x, never, slice(None))).all()
    effort, beyond, jumps, at_limit = reductions.torque_sums(x, x, never, LIMIT)
    assert effort[0] == beyond[0] == 0.0 and (jumps == 0.0).all() and (at_limit == 0).all()
    # a NaN / infinite / overflowing valid torque makes its sums NaN / inf, never finite
    tau = np.zeros((3, 4, 3))
    tau[0, 2, 0], tau[1, 2, 1], tau[2, 2, 2] = np.nan, np.inf, 1e200
    effort, beyond, jumps, _ = reductions.torque_sums(tau, np.zeros_like(tau), np.ones((3, 4),
                                                      dtype=bool), LIMIT)  # fmt: skip
    assert math.isnan(effort[0]) and math.isinf(effort[1]) and math.isinf(effort[2])
    np.testing.assert_array_equal(beyond, effort)
    assert math.isnan(jumps[0, 0]) and jumps[1, 1] == math.inf and jumps[2, 2] == 2e200
    assert (jumps[0, 1:] == 0.0).all()
