"""Candidate sets: nearest / k-nearest searches against brute force, and argument checks."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from phantom_mmac.policies.candidates import (
    BRUTE_FORCE_LIMIT,
    CandidateGrid,
    CandidateList,
    grid_nearest_into,
    grid_nearest_lanes,
    weighted_sq_distance,
)

PAPER_BOUND = np.array([70.0, 80.0, 60.0, 120.0, 20.0, 20.0, 320.0, 320.0]) * 1e-3


def random_grid(rng: np.random.Generator, max_candidates: int = 20_000) -> CandidateGrid:
    p = int(rng.integers(3, 9))
    counts = rng.integers(2, 6, size=p)
    while np.prod(counts) > max_candidates:
        counts[np.argmax(counts)] -= 1
    # Non-uniform spacing, different scales per parameter.
    return CandidateGrid(
        [
            rng.normal() + np.cumsum(rng.uniform(0.1, 1.0, c)) * 10.0 ** rng.uniform(-3, 1)
            for c in counts
        ]
    )


def random_gammas(rng: np.random.Generator, p: int) -> list[np.ndarray]:
    diag = 10.0 ** rng.uniform(-2, 2, p)
    a = rng.normal(size=(p, p))
    full = a @ a.T + 0.1 * np.eye(p)
    return [diag, np.diag(diag), full]


def all_thetas(cands: CandidateGrid | CandidateList) -> np.ndarray:
    return cands.theta_of(np.arange(cands.n_candidates))


def distances(thetas: np.ndarray, target: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """d of each target ``(n, p)`` to each theta ``(N, p)``, ``(n, N)``, computed in blocks."""
    blocks = np.array_split(target, max(1, len(target) * len(thetas) // 2_000_000))
    return np.concatenate([weighted_sq_distance(thetas[None], t[:, None], gamma) for t in blocks])


def brute_force(cands, target: np.ndarray, gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stable ranking of all candidates ``(n, N)`` and the sorted distances."""
    d = distances(all_thetas(cands), target, gamma)
    order = np.argsort(d, axis=1, kind="stable")
    return order, np.take_along_axis(d, order, axis=1)


def targets_around(rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray, n: int):
    span = upper - lower
    return rng.uniform(lower - 0.2 * span, upper + 0.2 * span, size=(n, len(lower)))


def check_against_brute_force(cands, target, gamma, k) -> None:
    order, dist = brute_force(cands, target, gamma)
    theta, index = cands.nearest(target, gamma)
    assert index.dtype == np.int64 and theta.dtype == np.float64
    np.testing.assert_array_equal(index, order[:, 0])
    np.testing.assert_array_equal(theta, cands.theta_of(index))
    theta_k, index_k, dist_k = cands.k_nearest(target, gamma, k)
    assert theta_k.shape == (len(target), k, cands.n_params)
    np.testing.assert_array_equal(index_k, order[:, :k])
    np.testing.assert_allclose(dist_k, dist[:, :k], rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(theta_k, cands.theta_of(index_k))
    assert np.all(np.diff(dist_k, axis=1) >= 0.0)


@pytest.mark.parametrize("seed", range(12))
def test_grid_search_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = random_grid(rng)
    target = targets_around(rng, grid.lower, grid.upper, 40)
    for gamma in random_gammas(rng, grid.n_params):
        k = int(rng.integers(1, min(grid.n_candidates, 40) + 1))
        check_against_brute_force(grid, target, gamma, k)


@pytest.mark.parametrize("seed", range(8))
def test_list_search_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    p = int(rng.integers(1, 9))
    cands = CandidateList(rng.normal(size=(int(rng.integers(1, 400)), p)) * rng.uniform(0.1, 3, p))
    target = rng.normal(size=(30, p)) * 2.0
    for gamma in random_gammas(rng, p):
        k = int(rng.integers(1, min(cands.n_candidates, 25) + 1))
        check_against_brute_force(cands, target, gamma, k)


def test_brute_force_spans_several_chunks() -> None:
    # Big enough that the non-diagonal search runs over many candidate chunks and target blocks.
    rng = np.random.default_rng(7)
    grid = CandidateGrid([np.sort(rng.normal(size=c)) for c in (7, 6, 5, 5, 4, 4)])
    target = targets_around(rng, grid.lower, grid.upper, 300)
    check_against_brute_force(grid, target, random_gammas(rng, 6)[2], 12)


def test_k_equals_all_candidates_ranks_the_whole_set() -> None:
    rng = np.random.default_rng(3)
    grid = CandidateGrid([[0.0, 1.0, 3.0], [-1.0, 2.0], [0.5, 0.7, 0.9, 2.0]])
    target = targets_around(rng, grid.lower, grid.upper, 10)
    for gamma in random_gammas(rng, 3):
        check_against_brute_force(grid, target, gamma, grid.n_candidates)


def test_single_target_has_no_batch_axis() -> None:
    grid = CandidateGrid([[0.0, 1.0], [0.0, 2.0, 4.0]])
    theta, index = grid.nearest([0.9, 2.9], [1.0, 1.0])
    assert theta.shape == (2,) and index.shape == ()
    np.testing.assert_array_equal(theta, [1.0, 2.0])
    assert index == 4
    theta, index, dist = grid.k_nearest(np.array([0.9, 2.9]), np.eye(2), 3)
    assert theta.shape == (3, 2) and index.shape == (3,) and dist.shape == (3,)


def test_equidistant_values_resolve_to_the_lower_index() -> None:
    grid = CandidateGrid([[-1.0, 1.0], [-2.0, 0.0, 2.0]])
    _, index = grid.nearest([0.0, 1.0], [1.0, 1.0])
    assert index == 1  # (−1, 0): the lower value in both tied coordinates
    _, index_k, dist_k = grid.k_nearest([0.0, 1.0], [1.0, 1.0], 4)
    np.testing.assert_array_equal(index_k, [1, 2, 4, 5])
    np.testing.assert_array_equal(dist_k, [2.0, 2.0, 2.0, 2.0])


def test_paper_size_grid_without_enumeration() -> None:
    grid = CandidateGrid.uniform(-PAPER_BOUND, PAPER_BOUND, 11)
    assert grid.n_candidates == 11**8
    rng = np.random.default_rng(11)
    target = targets_around(rng, grid.lower, grid.upper, 1024)
    for gamma in (np.full(8, 0.5), np.diag(10.0 ** rng.uniform(-3, 0, 8))):
        theta, index = grid.nearest(target, gamma)
        d_found = weighted_sq_distance(theta, target, gamma)
        sample = grid.theta_of(rng.integers(0, grid.n_candidates, 10_000))
        d_sample = distances(sample, target, gamma)
        assert np.all(d_found[:, None] <= d_sample)
        # Independent per-coordinate nearest value.
        multi = [
            np.argmin(np.abs(v[None] - target[:, j, None]), axis=1)
            for j, v in enumerate(grid.values)
        ]
        np.testing.assert_array_equal(index, np.ravel_multi_index(multi, grid.counts))

        theta_k, index_k, dist_k = grid.k_nearest(target, gamma, 16)
        np.testing.assert_array_equal(index_k[:, 0], index)
        np.testing.assert_allclose(dist_k[:, 0], d_found, rtol=1e-12)
        assert np.all(np.diff(dist_k, axis=1) >= 0.0)
        # The 16 found are at least as close as the 16 nearest of the sample.
        assert np.all(dist_k <= np.sort(d_sample, axis=1)[:, :16] * (1 + 1e-12))


def test_non_diagonal_gamma_on_huge_grid_is_refused() -> None:
    grid = CandidateGrid.uniform(-PAPER_BOUND, PAPER_BOUND, 11)
    assert grid.n_candidates > BRUTE_FORCE_LIMIT
    gamma = np.eye(8) + 0.1 * np.ones((8, 8))
    with pytest.raises(ValueError, match="gamma.*brute-force"):
        grid.nearest(np.zeros(8), gamma)
    with pytest.raises(ValueError, match="gamma.*brute-force"):
        grid.k_nearest(np.zeros(8), gamma, 3)


def test_index_theta_round_trip() -> None:
    grid = CandidateGrid.uniform(-PAPER_BOUND, PAPER_BOUND, [11, 3, 5, 7, 2, 4, 9, 6])
    rng = np.random.default_rng(5)
    index = rng.integers(0, grid.n_candidates, (50, 3))
    theta = grid.theta_of(index)
    assert theta.shape == (50, 3, 8)
    multi = np.unravel_index(index, grid.counts)
    for j, v in enumerate(grid.values):
        np.testing.assert_array_equal(theta[..., j], v[multi[j]])
    # A grid point is its own nearest candidate.
    _, back = grid.nearest(theta.reshape(-1, 8), np.ones(8))
    np.testing.assert_array_equal(back, index.ravel())
    assert grid.theta_of(0).shape == (8,)
    np.testing.assert_array_equal(grid.theta_of(grid.n_candidates - 1), grid.upper)


def test_uniform_and_diagonal() -> None:
    grid = CandidateGrid.uniform([-1.0, 0.0, 2.0], [1.0, 3.0, 2.5], 5)
    np.testing.assert_array_equal(grid.lower, [-1.0, 0.0, 2.0])
    np.testing.assert_array_equal(grid.upper, [1.0, 3.0, 2.5])
    np.testing.assert_array_equal(grid.values[0], [-1.0, -0.5, 0.0, 0.5, 1.0])
    for v in grid.values:
        np.testing.assert_allclose(np.diff(v), np.diff(v)[0], rtol=1e-12)
    diag = grid.diagonal()
    assert isinstance(diag, CandidateList) and diag.n_candidates == 5
    np.testing.assert_array_equal(diag.thetas, np.stack(grid.values, axis=1))
    assert CandidateGrid.uniform([0.0, 0.0], [1.0, 1.0], [2, 4]).counts == (2, 4)


def test_weighted_sq_distance_matches_explicit_inverse() -> None:
    rng = np.random.default_rng(2)
    for gamma in random_gammas(rng, 5):
        a, b = rng.normal(size=(4, 1, 5)), rng.normal(size=(3, 5))
        d = weighted_sq_distance(a, b, gamma)
        assert d.shape == (4, 3)
        g = np.diag(gamma) if gamma.ndim == 1 else gamma
        diff = a - b
        expected = np.einsum("...i,ij,...j->...", diff, np.linalg.inv(g), diff)
        np.testing.assert_allclose(d, expected, rtol=1e-10)


def test_arrays_are_copied_and_read_only() -> None:
    thetas = np.zeros((2, 3))
    cands = CandidateList(thetas)
    thetas[0, 0] = 5.0
    assert cands.thetas[0, 0] == 0.0
    with pytest.raises(ValueError):
        cands.thetas[0, 0] = 1.0
    grid = CandidateGrid([[0.0, 1.0]])
    with pytest.raises(ValueError):
        grid.values[0][0] = 3.0


GRID = CandidateGrid([[0.0, 1.0], [0.0, 1.0, 2.0]])
LIST = CandidateList([[0.0, 1.0], [2.0, 3.0]])


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: CandidateGrid([]), "values"),
        (lambda: CandidateGrid([[0.0, 1.0], [1.0, 1.0]]), r"values\[1\]"),
        (lambda: CandidateGrid([[0.0, np.nan]]), r"values\[0\]"),
        (lambda: CandidateGrid([[]]), r"values\[0\]"),
        (lambda: CandidateGrid([[[0.0, 1.0]]]), r"values\[0\]"),
        (lambda: CandidateGrid([["a", "b"]]), r"values\[0\]"),
        (lambda: CandidateGrid.uniform([[0.0]], [[1.0]], 3), "lower"),
        (lambda: CandidateGrid.uniform([0.0, 0.0], [1.0], 3), "upper"),
        (lambda: CandidateGrid.uniform([0.0, 1.0], [1.0, 1.0], 3), "upper"),
        (lambda: CandidateGrid.uniform([0.0], [np.inf], 3), "lower and upper"),
        (lambda: CandidateGrid.uniform([0.0], [1.0], 1), "count"),
        (lambda: CandidateGrid.uniform([0.0], [1.0], 3.0), "count"),
        (lambda: CandidateGrid.uniform([0.0], [1.0], True), "count"),
        (lambda: CandidateGrid.uniform([0.0, 0.0], [1.0, 1.0], [3, 3, 3]), "count"),
        (lambda: CandidateList([]), "thetas"),
        (lambda: CandidateList([1.0, 2.0]), "thetas"),
        (lambda: CandidateList([[1.0, np.nan]]), "thetas"),
        (lambda: GRID.nearest([0.0, 0.0, 0.0], [1.0, 1.0]), "target"),
        (lambda: GRID.nearest(np.zeros((1, 1, 2)), [1.0, 1.0]), "target"),
        (lambda: GRID.nearest([0.0, np.nan], [1.0, 1.0]), "target"),
        (lambda: LIST.nearest([0.0, 0.0], [1.0, 1.0, 1.0]), "gamma"),
        (lambda: LIST.nearest([0.0, 0.0], [1.0, 0.0]), "gamma"),
        (lambda: GRID.nearest([0.0, 0.0], [1.0, -1.0]), "gamma"),
        (lambda: GRID.nearest([0.0, 0.0], [[1.0, 0.5], [0.4, 1.0]]), "gamma"),
        (lambda: GRID.nearest([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]]), "gamma"),
        (lambda: GRID.nearest([0.0, 0.0], [[1.0, 0.0], [0.0, np.nan]]), "gamma"),
        (lambda: GRID.k_nearest([0.0, 0.0], [1.0, 1.0], 0), "k"),
        (lambda: GRID.k_nearest([0.0, 0.0], [1.0, 1.0], 7), "k"),
        (lambda: GRID.k_nearest([0.0, 0.0], [1.0, 1.0], 1.0), "k"),
        (lambda: LIST.k_nearest([0.0, 0.0], [1.0, 1.0], True), "k"),
        (lambda: GRID.theta_of(-1), "index"),
        (lambda: GRID.theta_of(6), "index"),
        (lambda: LIST.theta_of([0.0]), "index"),
        (lambda: LIST.theta_of(2), "index"),
        (lambda: GRID.diagonal(), "counts"),
        (lambda: weighted_sq_distance(1.0, 2.0, [1.0]), "a and b"),
        (lambda: weighted_sq_distance([1.0, 2.0], [0.0, 0.0], [1.0]), "gamma"),
    ],
)
def test_invalid_arguments_raise_value_error_naming_them(call, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        call()


def test_a_metric_built_once_searches_like_gamma() -> None:
    """A validated Metric can stand for Γ in every search (built once per policy); it gives the
    same results, and one of another size is refused."""
    from phantom_mmac.policies.candidates import Metric

    rng = np.random.default_rng(3)
    grid = CandidateGrid.uniform(-PAPER_BOUND, PAPER_BOUND, 11)
    target = targets_around(rng, grid.lower, grid.upper, 50)
    for gamma in (np.full(8, 0.5), np.diag(rng.uniform(0.1, 1.0, 8))):
        metric = Metric(gamma, 8)
        for a, b in zip(grid.nearest(target, metric), grid.nearest(target, gamma), strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(
            grid.k_nearest(target, metric, 5), grid.k_nearest(target, gamma, 5), strict=True
        ):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(
            weighted_sq_distance(target, grid.lower, metric),
            weighted_sq_distance(target, grid.lower, gamma),
        )
    with pytest.raises(ValueError, match="metric of 3 parameters"):
        grid.nearest(target, Metric(np.ones(3), 3))


def test_grid_search_guesses_and_falls_back_exactly() -> None:
    """The compiled search guesses each coordinate's position from the mean spacing: right on
    even grids, often wrong on uneven ones (then a binary search). Either way each coordinate
    takes its nearest value, the lower one at an exact tie — checked on targets on, next to,
    between (midpoints: exact or rounding ties) and beyond the values, where brute force
    cannot judge (its sums round the per-coordinate differences away)."""
    grid = CandidateGrid([np.linspace(-1.0, 1.0, 11), [0.0, 0.1, 0.15, 3.0], [2.0]])
    v0, v1 = grid.values[0], grid.values[1]
    t0 = np.r_[v0, 0.5 * (v0[1:] + v0[:-1]), -5.0, 5.0, np.nextafter(v0, np.inf)]
    t1 = np.resize(np.r_[v1, 0.5 * (v1[1:] + v1[:-1]), -1.0, 9.0, 1.0, 2.9], len(t0))
    target = np.stack([t0, t1, np.full(len(t0), 7.0)], axis=1)
    expected = [[np.argmin(np.abs(v - t)) for v, t in zip(grid.values, row, strict=True)]
                for row in target]  # fmt: skip
    index = grid.nearest(target, np.ones(3))[1]
    np.testing.assert_array_equal(np.stack(np.unravel_index(index, grid.counts), 1), expected)


@nb.njit
def _lanes_search(values, offsets, inv_step, targets, width):
    """Targets (n, p) through grid_nearest_lanes in blocks of ``width`` lanes (the last block
    partial), and through grid_nearest_into, as (theta_lanes, index_lanes, exact, index_env)."""
    n, p = targets.shape
    lanes_t, lanes_c = np.empty(p * width), np.empty(p * width)
    flat, exact_b = np.empty(width, np.int64), np.empty(width, np.bool_)
    theta, index, exact = np.empty((n, p)), np.empty(n, np.int64), np.empty(n, np.bool_)
    index_env, t, c = np.empty(n, np.int64), np.empty(p), np.empty(p)
    for start in range(0, n, width):
        m = min(width, n - start)
        for b in range(m):
            for j in range(p):
                lanes_t[j * width + b] = targets[start + b, j]
        grid_nearest_lanes(m, lanes_t, values, offsets, inv_step, lanes_c, flat, exact_b, p)
        for b in range(m):
            index[start + b], exact[start + b] = flat[b], exact_b[b]
            for j in range(p):
                theta[start + b, j] = lanes_c[j * width + b]
    for k in range(n):
        for j in range(p):
            t[j] = targets[k, j]
        index_env[k] = grid_nearest_into(values, offsets, inv_step, t, c, p)
    return theta, index, exact, index_env


@pytest.mark.parametrize("even", [True, False])
def test_lane_search_equals_the_per_env_search_where_exact(even: bool) -> None:
    """The SIMD search over lanes gives the per-env search's point and index wherever it says
    ``exact`` — on every target of an evenly spaced grid (the paper's case) off the values
    themselves, where rounding can defeat the guess — and flags the guess's misses on an
    uneven grid; a NaN target stays in range."""
    rng = np.random.default_rng(7)
    if even:
        grid = CandidateGrid([np.linspace(-b, b, 11) for b in PAPER_BOUND])
    else:
        grid = CandidateGrid([np.cumsum(rng.uniform(0.1, 1.0, 6)) * b for b in PAPER_BOUND])
    values, offsets, inv_step = grid.search_tables
    targets = rng.uniform(grid.lower * 1.3 - 0.01, grid.upper * 1.3 + 0.01, size=(45, 8))
    targets[3] = grid.theta_of(12345 % grid.n_candidates)  # exactly on grid values
    theta, index, exact, index_env = _lanes_search(values, offsets, inv_step, targets, 16)
    off_values = np.arange(len(targets)) != 3
    assert exact[off_values].all() if even else 0 < exact.sum() < len(exact)
    np.testing.assert_array_equal(index[exact], index_env[exact])
    np.testing.assert_array_equal(theta[exact], grid.theta_of(index_env[exact]))
    targets[0, 2] = np.nan
    theta, index, *_ = _lanes_search(values, offsets, inv_step, targets, 16)
    assert 0 <= index[0] < grid.n_candidates and np.isfinite(theta[0]).all()
