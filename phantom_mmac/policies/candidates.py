"""Candidate parameter models θ_i of Algorithm 2 and the search for the one nearest a target θ*.

A candidate set is a Cartesian grid (:class:`CandidateGrid`, e.g. the paper's Ω1 × … × Ω8 with
11⁸ ≈ 2.1·10⁸ points) or an explicit list (:class:`CandidateList`). Closeness is measured in the
metric of the parameter term of the Lyapunov functions V_i,

    d(θ_i, θ*) = (θ_i − θ*)ᵀ Γ⁻¹ (θ_i − θ*),

with Γ the adaptation gain (``gamma``: its ``(p,)`` diagonal or a ``(p, p)`` symmetric positive
definite matrix). In SI (θ1–θ6 in kg·m², θ7, θ8 in N·m, Γ in the matching units) ½·d is in J,
like V. For a diagonal Γ the metric is separable, so a grid is searched per coordinate and never
enumerated; a non-diagonal Γ needs a brute-force search, allowed on a grid of at most
:data:`BRUTE_FORCE_LIMIT` candidates.

Candidates are numbered by a flat index: the row of a :class:`CandidateList`, or the C-order
index of the grid multi-index (as ``np.ravel_multi_index``). Searches are batched: a target of
shape ``(n, p)`` gives outputs with a leading ``n``; a target ``(p,)`` gives them without it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence

import numba as nb
import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_triangular

from phantom_mmac._numba import JIT
from phantom_mmac._validate import integer

BRUTE_FORCE_LIMIT = 2_000_000
"""Largest grid searched by brute force (needed only for a non-diagonal Γ)."""

# Work arrays of the batched searches hold about this many elements (2 MB of float64): small
# enough to stay in cache, which makes the memory-bound brute-force scoring about 2× faster.
_WORK_ELEMENTS = 1 << 18
# Targets per block of the brute-force search.
_TARGET_BLOCK = 256
_SYMMETRY_RTOL = 1e-12


class Metric:
    """The Γ⁻¹-weighted metric as a whitening map W with WᵀW = Γ⁻¹, so d(a, b) = ‖W(a − b)‖².

    ``Metric(gamma, p)`` validates Γ (its ``(p,)`` diagonal or a ``(p, p)`` symmetric positive
    definite matrix) once; every search takes either Γ or a ``Metric``, so a caller searching
    every step (Algorithm 2) builds it once instead of re-validating Γ per call.

    ``diagonal`` holds Γ's diagonal when Γ is diagonal, else ``None``; then W = L⁻¹ with the
    Cholesky factor Γ = L Lᵀ, obtained by one triangular solve (Γ itself is never inverted).
    W is applied as a product: a triangular solve per call costs as much as the product for
    p = 8 but is multithreaded by BLAS even for small batches, which is up to 100× slower when
    the cores are busy.
    """

    def __init__(self, gamma: ArrayLike, p: int) -> None:
        self.p = int(p)
        g = np.asarray(gamma)
        if g.dtype.kind not in "iuf":
            raise ValueError(f"gamma must be a real ({p},) or ({p}, {p}) array, got {gamma!r}")
        g = g.astype(np.float64)
        if g.shape not in ((p,), (p, p)):
            raise ValueError(f"gamma must have shape ({p},) or ({p}, {p}), got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise ValueError("gamma must be finite")
        self._whitening: np.ndarray | None = None
        self.diagonal: np.ndarray | None = None
        if g.ndim == 2 and np.any(g - np.diag(np.diagonal(g))):
            if np.max(np.abs(g - g.T)) > _SYMMETRY_RTOL * np.max(np.abs(g)):
                raise ValueError("gamma must be a symmetric matrix")
            try:
                chol = np.linalg.cholesky(0.5 * (g + g.T))
            except np.linalg.LinAlgError:
                raise ValueError("gamma must be positive definite") from None
            self._whitening = solve_triangular(chol, np.eye(p), lower=True)
            return
        diagonal = np.diagonal(g) if g.ndim == 2 else g
        if not np.all(diagonal > 0.0):
            raise ValueError("gamma must be positive definite: its diagonal entries must be > 0")
        self.diagonal = diagonal.copy()
        self.diagonal.flags.writeable = False
        self._sqrt_diagonal = np.sqrt(diagonal)

    @classmethod
    def of(cls, gamma: ArrayLike | Metric, p: int) -> Metric:
        """``gamma`` itself if it is a Metric for ``p`` parameters, else a new validated one."""
        if isinstance(gamma, Metric):
            if gamma.p != p:
                raise ValueError(f"gamma is a metric of {gamma.p} parameters, need {p}")
            return gamma
        return cls(gamma, p)

    @property
    def is_diagonal(self) -> bool:
        return self.diagonal is not None

    def whiten(self, x: np.ndarray) -> np.ndarray:
        """W x for ``x (..., p)``, same shape."""
        if self._whitening is None:
            return x / self._sqrt_diagonal
        return x @ self._whitening.T

    def sq_norm(self, diff: np.ndarray) -> np.ndarray:
        """diffᵀ Γ⁻¹ diff over the last axis of ``diff (..., p)``, shape ``(...)``."""
        w = self.whiten(diff)
        return np.einsum("...i,...i->...", w, w)


_Metric = Metric  # the former private name


def weighted_sq_distance(a: ArrayLike, b: ArrayLike, gamma: ArrayLike) -> np.ndarray:
    """(a − b)ᵀ Γ⁻¹ (a − b) over the last axis, with ``a`` and ``b`` broadcast together.

    ``a``, ``b``: ``(..., p)`` parameter vectors; ``gamma``: Γ as its ``(p,)`` diagonal or a
    ``(p, p)`` symmetric positive definite matrix (or a :class:`Metric`). Returns float64 of
    the broadcast shape without the last axis (in SI, 2× the parameter term of a Lyapunov
    function, J).
    """
    diff = np.subtract(a, b, dtype=np.float64)
    if diff.ndim == 0:
        raise ValueError("a and b must have a last axis of p parameters")
    return Metric.of(gamma, diff.shape[-1]).sq_norm(diff)


def _as_targets(target: ArrayLike, p: int) -> tuple[np.ndarray, bool]:
    """Validate ``target`` into ``(n, p)`` float64; the flag tells whether it had a batch axis."""
    t = np.asarray(target)
    if t.dtype.kind not in "iuf" or t.ndim not in (1, 2) or t.shape[-1] != p:
        raise ValueError(f"target must be a real ({p},) or (n, {p}) array, got {target!r}")
    if not np.all(np.isfinite(t)):
        raise ValueError("target must be finite")
    return np.atleast_2d(t.astype(np.float64)), t.ndim == 2


def _blocks(n: int, size: int) -> Iterator[slice]:
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def _lowest(cost: np.ndarray, index: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k lowest ``(cost, index)`` pairs of each row, sorted; equal costs keep the lower index.

    ``cost`` float ``(n, m)``, ``index`` int ``(n, m)``, ``k ≤ m``; returns two ``(n, k)``.
    """
    order = np.lexsort((index, cost), axis=-1)[:, :k]
    return np.take_along_axis(cost, order, axis=1), np.take_along_axis(index, order, axis=1)


@nb.njit(**JIT)
def grid_nearest_into(values, offsets, inv_step, target, theta_out, p):
    """Nearest grid point to ``target (p,)`` under any diagonal metric: per coordinate the
    nearest value (equidistant: the lower one). Writes the point into ``theta_out (p,)`` and
    returns its C-order flat index. ``values``, ``offsets``, ``inv_step`` as
    :attr:`CandidateGrid.search_tables`. Compiled and inlined into callers (Algorithm 2's
    per-step kernel uses it too), so the search is written once.

    Per coordinate, the insertion position (np.searchsorted, side="left") is first guessed from
    the mean spacing — exact for evenly spaced values such as the paper's grids — and checked
    against the two neighbouring values; only a wrong guess (uneven values, or rounding at a
    value) falls back to a binary search. The result is the same either way."""
    flat = 0
    for j in range(p):
        start = offsets[j]
        count = offsets[j + 1] - start
        t = target[j]
        x = min(max((t - values[start]) * inv_step[j], 0.0), float(count))
        pos = int(math.ceil(x))
        if not (
            (pos == 0 or values[start + pos - 1] < t) and (pos == count or values[start + pos] >= t)
        ):
            base, length = start, count  # binary search for the first value >= t
            while length > 1:
                half = length >> 1
                base = base + half if values[base + half - 1] < t else base
                length -= half
            pos = base - start + (1 if values[base] < t else 0)
        above = min(pos, count - 1)
        below = max(pos - 1, 0)
        m = below if t - values[start + below] <= values[start + above] - t else above
        theta_out[j] = values[start + m]
        flat = flat * count + m
    return flat


@nb.njit(**JIT)
def grid_nearest_lanes(m, targets, values, offsets, inv_step, theta_out, flat_out, exact, p):
    """:func:`grid_nearest_into` for lanes 0 … m−1 at once, as SIMD code over the lanes.

    Lane-major arrays of ``width = len(exact)`` lanes: coordinate j of lane b at ``j * width +
    b`` in ``targets`` and ``theta_out`` (float64), ``flat_out`` the flat indices. Only the
    guessed insertion position is tried (no binary search, which would not vectorize):
    ``exact[b]`` says whether it was right for every coordinate — on evenly spaced values
    always, but for rounding right at a value — and then lane b's result equals
    :func:`grid_nearest_into`'s; lanes with ``exact[b]`` False must be searched by it. A NaN
    target gives an arbitrary in-range result (it is never read out of bounds)."""
    width = exact.shape[0]
    for b in range(m):
        flat_out[b] = 0
        exact[b] = True
    for j in range(p):
        start = offsets[j]
        count = offsets[j + 1] - start
        first = values[start]
        inv = inv_step[j]
        for b in range(m):
            t = targets[j * width + b]
            t = t if t == t else first  # NaN → any value in range
            pos = int(math.ceil(min(max((t - first) * inv, 0.0), float(count))))
            above = min(pos, count - 1)
            below = max(pos - 1, 0)
            v_above = values[start + above]
            v_below = values[start + below]
            exact[b] = exact[b] & ((pos == 0) | (v_below < t)) & ((pos == count) | (v_above >= t))
            nearest = below if t - v_below <= v_above - t else above
            theta_out[j * width + b] = values[start + nearest]
            flat_out[b] = flat_out[b] * count + nearest


@nb.njit(**JIT)
def _grid_nearest_batch(values, offsets, inv_step, targets, theta_out, index_out):
    p = targets.shape[1]
    target, theta = np.empty(p), np.empty(p)  # scratch: views would cost refcount updates
    for n in range(targets.shape[0]):
        for j in range(p):
            target[j] = targets[n, j]
        index_out[n] = grid_nearest_into(values, offsets, inv_step, target, theta, p)
        for j in range(p):
            theta_out[n, j] = theta[j]


class CandidateSet(ABC):
    """A finite set of candidate parameter vectors θ_i, numbered ``0 … n_candidates − 1``."""

    @property
    @abstractmethod
    def n_params(self) -> int:
        """Number p of parameters of each candidate."""

    @property
    @abstractmethod
    def n_candidates(self) -> int:
        """Number of candidates (a Python int)."""

    @abstractmethod
    def theta_of(self, index: ArrayLike) -> np.ndarray:
        """Candidates with flat indices ``index`` (any shape): float64 ``index.shape + (p,)``."""

    @abstractmethod
    def _slice(self, start: int, stop: int) -> np.ndarray:
        """Candidates ``start … stop − 1``, ``(stop − start, p)``."""

    @abstractmethod
    def _midpoint(self) -> np.ndarray:
        """A central point of the set ``(p,)``, to centre brute-force scores."""

    def nearest(self, target: ArrayLike, gamma: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The candidate minimising d(θ_i, target) for each target.

        ``target``: ``(n, p)`` or ``(p,)``, SI. ``gamma``: Γ, ``(p,)`` diagonal or ``(p, p)``
        symmetric positive definite, or a :class:`Metric` built once from it. Returns ``theta``
        float64 ``(n, p)`` and ``index`` int64 ``(n,)`` (no leading ``n`` for a ``(p,)`` target).
        """
        t, batched = _as_targets(target, self.n_params)
        theta, index = self._nearest(t, Metric.of(gamma, self.n_params))
        return (theta, index) if batched else (theta[0], index[0])

    def k_nearest(
        self, target: ArrayLike, gamma: ArrayLike, k: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The k candidates nearest each target, by increasing d (equal d: lower index first).

        Arguments as :meth:`nearest`, ``1 ≤ k ≤ n_candidates``. Returns ``theta`` float64
        ``(n, k, p)``, ``index`` int64 ``(n, k)`` and ``distance`` float64 ``(n, k)``, the
        :func:`weighted_sq_distance` to the target (no leading ``n`` for a ``(p,)`` target).
        """
        t, batched = _as_targets(target, self.n_params)
        metric = Metric.of(gamma, self.n_params)
        k = integer("k", k, 1, self.n_candidates)
        index = self._k_nearest_index(t, metric, k)
        # Distances are recomputed in one way for every search path, so callers comparing them
        # with weighted_sq_distance see identical numbers.
        distance = metric.sq_norm(self.theta_of(index) - t[:, None, :])
        distance, index = _lowest(distance, index, k)
        theta = self.theta_of(index)
        return (theta, index, distance) if batched else (theta[0], index[0], distance[0])

    def _nearest(self, t: np.ndarray, metric: Metric) -> tuple[np.ndarray, np.ndarray]:
        """``(theta (n, p), index (n,))`` of the nearest candidate of each target ``t (n, p)``."""
        index = self._nearest_index(t, metric)
        return self.theta_of(index), index

    def _nearest_index(self, t: np.ndarray, metric: Metric) -> np.ndarray:
        return self._k_nearest_index(t, metric, 1)[:, 0]

    def _k_nearest_index(self, t: np.ndarray, metric: Metric, k: int) -> np.ndarray:
        """Flat indices ``(n, k)`` of the k nearest candidates of each target, in any order."""
        return self._brute_force(t, metric, k)

    def _brute_force(self, t: np.ndarray, metric: Metric, k: int) -> np.ndarray:
        # With whitened candidate w and target u, d = ‖w‖² − 2 wᵀu + ‖u‖²; ‖u‖² is common to a
        # row, so one matrix product per chunk, [−2u, 1]·[w, ‖w‖²]ᵀ, ranks the candidates.
        # Centring both at the set's midpoint keeps the cancellation error far below the gaps
        # between candidates.
        center = metric.whiten(self._midpoint())
        u = metric.whiten(t) - center
        u_aug = np.concatenate([-2.0 * u, np.ones((len(u), 1))], axis=1)
        best_score = np.full((len(u), k), np.inf)
        best_index = np.full((len(u), k), -1, dtype=np.int64)
        rows_per_block = max(1, min(_TARGET_BLOCK, _WORK_ELEMENTS // (2 * k)))
        chunk = max(k, _WORK_ELEMENTS // rows_per_block)
        for start in range(0, self.n_candidates, chunk):
            stop = min(start + chunk, self.n_candidates)
            w = metric.whiten(self._slice(start, stop)) - center
            w_aug_t = np.concatenate([w, np.einsum("ij,ij->i", w, w)[:, None]], axis=1).T
            for rows in _blocks(len(u), rows_per_block):
                score = u_aug[rows] @ w_aug_t
                index = np.broadcast_to(np.arange(start, stop, dtype=np.int64), score.shape)
                if score.shape[1] > k:
                    # argmin is several times faster than argpartition, and k = 1 is the usual case.
                    keep = (
                        np.argmin(score, axis=1)[:, None]
                        if k == 1
                        else np.argpartition(score, k - 1, axis=1)[:, :k]
                    )
                    score = np.take_along_axis(score, keep, axis=1)
                    index = np.take_along_axis(index, keep, axis=1)
                best_score[rows], best_index[rows] = _lowest(
                    np.concatenate([best_score[rows], score], axis=1),
                    np.concatenate([best_index[rows], index], axis=1),
                    k,
                )
        return best_index

    def _check_index(self, index: ArrayLike) -> np.ndarray:
        idx = np.asarray(index)
        n = self.n_candidates
        if idx.dtype.kind not in "iu" or (idx.size and (idx.min() < 0 or idx.max() >= n)):
            raise ValueError(f"index must hold integers in [0, {n - 1}], got {index!r}")
        return idx.astype(np.int64)


class CandidateGrid(CandidateSet):
    """The Cartesian grid ``values[0] × … × values[p−1]`` of candidate parameter vectors.

    ``values[j]``: the strictly increasing, finite, non-empty 1-D array of values of parameter j
    (SI). Candidate ``i`` is the grid point of multi-index ``np.unravel_index(i, counts)``.
    """

    def __init__(self, values: Sequence[ArrayLike]) -> None:
        if len(values) == 0:
            raise ValueError("values must hold one array per parameter, got none")
        checked = []
        for j, v in enumerate(values):
            arr = np.asarray(v)
            if arr.dtype.kind not in "iuf" or arr.ndim != 1 or arr.size == 0:
                raise ValueError(f"values[{j}] must be a non-empty real 1-D array, got {v!r}")
            arr = arr.astype(np.float64)
            if not np.all(np.isfinite(arr)) or not np.all(np.diff(arr) > 0.0):
                raise ValueError(f"values[{j}] must be finite and strictly increasing, got {v!r}")
            arr.flags.writeable = False
            checked.append(arr)
        self._values = tuple(checked)
        self._counts = tuple(len(v) for v in checked)
        # All values in one array, parameter j at flat[offsets[j]:offsets[j + 1]], for the
        # compiled per-coordinate search (grid_nearest_into).
        self._flat_values = np.concatenate(checked)
        self._flat_values.flags.writeable = False
        self._offsets = np.concatenate([[0], np.cumsum(self._counts)]).astype(np.int64)
        self._offsets.flags.writeable = False
        # 1 / mean spacing per parameter (0 for a single value): the search's first guess.
        self._inv_step = np.array(
            [(len(v) - 1) / (v[-1] - v[0]) if len(v) > 1 else 0.0 for v in checked]
        )
        self._inv_step.flags.writeable = False
        self._n_candidates = math.prod(self._counts)
        if self._n_candidates > np.iinfo(np.int64).max:
            raise ValueError("values span more grid points than an int64 index can number")

    @classmethod
    def uniform(cls, lower: ArrayLike, upper: ArrayLike, count: int | ArrayLike) -> CandidateGrid:
        """``count`` evenly spaced values per parameter from ``lower`` to ``upper`` (inclusive).

        ``lower``, ``upper``: ``(p,)`` finite, ``lower < upper``. ``count``: an int ≥ 2 or
        ``(p,)`` such ints. The values are placed symmetrically about the midpoint of each
        interval, so a symmetric interval ``[−b, b]`` gives exactly mirrored values, with an
        exact 0 for an odd count.
        """
        lo, hi = np.asarray(lower), np.asarray(upper)
        if lo.dtype.kind not in "iuf" or lo.ndim != 1 or lo.size == 0:
            raise ValueError(f"lower must be a non-empty real 1-D array, got {lower!r}")
        if hi.dtype.kind not in "iuf" or hi.shape != lo.shape:
            raise ValueError(f"upper must be a real array of shape {lo.shape}, got {upper!r}")
        lo, hi = lo.astype(np.float64), hi.astype(np.float64)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("lower and upper must be finite")
        if not np.all(lo < hi):
            raise ValueError(f"upper must exceed lower in every entry, got {lower!r}, {upper!r}")
        c = np.asarray(count)
        if c.dtype.kind not in "iu" or c.shape not in ((), lo.shape) or np.any(c < 2):
            raise ValueError(f"count must be an int >= 2 or {lo.shape} such ints, got {count!r}")
        counts = np.broadcast_to(c, lo.shape)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        values = []
        for j, n in enumerate(counts):
            s = np.linspace(-1.0, 1.0, int(n))
            s = 0.5 * (s - s[::-1])  # exactly odd: s[i] == −s[n−1−i], and s == 0 in the middle
            v = mid[j] + half[j] * s
            v[0], v[-1] = lo[j], hi[j]
            values.append(v)
        return cls(values)

    @property
    def values(self) -> tuple[np.ndarray, ...]:
        """The per-parameter value arrays (read-only), SI."""
        return self._values

    @property
    def n_params(self) -> int:
        return len(self._values)

    @property
    def counts(self) -> tuple[int, ...]:
        """Number of values of each parameter."""
        return self._counts

    @property
    def n_candidates(self) -> int:
        return self._n_candidates

    @property
    def lower(self) -> np.ndarray:
        """Smallest value of each parameter, ``(p,)``."""
        return np.array([v[0] for v in self._values])

    @property
    def upper(self) -> np.ndarray:
        """Largest value of each parameter, ``(p,)``."""
        return np.array([v[-1] for v in self._values])

    def __repr__(self) -> str:
        return f"CandidateGrid(counts={self._counts})"

    def theta_of(self, index: ArrayLike) -> np.ndarray:
        multi = np.unravel_index(self._check_index(index), self._counts)
        return np.stack([v[m] for v, m in zip(self._values, multi, strict=True)], axis=-1)

    def diagonal(self) -> CandidateList:
        """The candidates ``(values[0][k], …, values[p−1][k])``, k = 0 … count − 1, in order.

        Needs the same count for every parameter.
        """
        if len(set(self._counts)) != 1:
            raise ValueError(f"counts must all be equal for diagonal(), got {self._counts}")
        return CandidateList(np.stack(self._values, axis=1))

    def _slice(self, start: int, stop: int) -> np.ndarray:
        return self.theta_of(np.arange(start, stop, dtype=np.int64))

    def _midpoint(self) -> np.ndarray:
        return 0.5 * (self.lower + self.upper)

    @property
    def search_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(values, offsets, inv_step)``: every parameter's values in one read-only float64
        array, parameter j's at ``values[offsets[j]:offsets[j + 1]]``, and the inverse of each
        parameter's mean spacing (what the compiled search reads, :func:`grid_nearest_into`)."""
        return self._flat_values, self._offsets, self._inv_step

    def _nearest(self, t: np.ndarray, metric: Metric) -> tuple[np.ndarray, np.ndarray]:
        if not metric.is_diagonal:
            return super()._nearest(t, metric)
        # Separable metric: the nearest grid point takes the nearest value in every coordinate,
        # whatever the (positive) weights; one compiled pass (binary search per coordinate).
        theta = np.empty_like(t)
        index = np.empty(len(t), dtype=np.int64)
        _grid_nearest_batch(self._flat_values, self._offsets, self._inv_step, t, theta, index)
        return theta, index

    def _nearest_index(self, t: np.ndarray, metric: Metric) -> np.ndarray:
        if not metric.is_diagonal:
            return super()._nearest_index(t, metric)
        return self._nearest(t, metric)[1]

    def _k_nearest_index(self, t: np.ndarray, metric: Metric, k: int) -> np.ndarray:
        if metric.is_diagonal:
            return self._k_nearest_separable(t, metric.diagonal, k)
        if self._n_candidates > BRUTE_FORCE_LIMIT:
            raise ValueError(
                f"gamma is not diagonal, which needs a brute-force search, allowed only on grids "
                f"of at most {BRUTE_FORCE_LIMIT} candidates; this one has {self._n_candidates}"
            )
        return super()._k_nearest_index(t, metric, k)

    def _k_nearest_separable(self, t: np.ndarray, gamma_diag: np.ndarray, k: int) -> np.ndarray:
        # d is a sum of per-coordinate costs (θ_j − t_j)²/γ_j. Fold the coordinates in one at a
        # time, keeping the k cheapest partial sums: a prefix outside the k cheapest cannot start
        # one of the k cheapest full sums (each of the k cheaper prefixes, completed the same
        # way, is cheaper), and with ties the lower prefix index also gives the lower flat index.
        # Likewise only the ≤ 2k values around t_j's insertion point can be among coordinate
        # j's k cheapest. Cost: O(p·k·min(count, 2k)) per target, never the grid size.
        widths = [min(c, 2 * k) for c in self._counts]
        out = np.empty((len(t), k), dtype=np.int64)
        for rows in _blocks(len(t), max(1, _WORK_ELEMENTS // (k * max(widths)))):
            tb = t[rows]
            cost = np.zeros((len(tb), 1))
            flat = np.zeros((len(tb), 1), dtype=np.int64)
            for j, (v, width) in enumerate(zip(self._values, widths, strict=True)):
                first = np.searchsorted(v, tb[:, j]) - k
                cand = np.clip(first, 0, len(v) - width)[:, None] + np.arange(width)
                coord_cost = (v[cand] - tb[:, j, None]) ** 2 / gamma_diag[j]
                cost = (cost[:, :, None] + coord_cost[:, None, :]).reshape(len(tb), -1)
                flat = (flat[:, :, None] * len(v) + cand[:, None, :]).reshape(len(tb), -1)
                cost, flat = _lowest(cost, flat, min(k, cost.shape[1]))
            out[rows] = flat
        return out


class CandidateList(CandidateSet):
    """An explicit list of candidate parameter vectors, ``thetas`` float ``(K, p)``, K ≥ 1 (SI).

    Searches are exact vectorised brute force, for any Γ.
    """

    def __init__(self, thetas: ArrayLike) -> None:
        arr = np.asarray(thetas)
        if arr.dtype.kind not in "iuf" or arr.ndim != 2 or 0 in arr.shape:
            raise ValueError(f"thetas must be a real (K, p) array with K, p >= 1, got {thetas!r}")
        arr = arr.astype(np.float64)  # a copy: later changes to the caller's array do not leak in
        if not np.all(np.isfinite(arr)):
            raise ValueError("thetas must be finite")
        arr.flags.writeable = False
        self._thetas = arr

    @property
    def thetas(self) -> np.ndarray:
        """All candidates (read-only), ``(K, p)``."""
        return self._thetas

    @property
    def n_params(self) -> int:
        return self._thetas.shape[1]

    @property
    def n_candidates(self) -> int:
        return self._thetas.shape[0]

    def __repr__(self) -> str:
        return f"CandidateList(n_candidates={self.n_candidates}, n_params={self.n_params})"

    def theta_of(self, index: ArrayLike) -> np.ndarray:
        return self._thetas[self._check_index(index)]

    def _slice(self, start: int, stop: int) -> np.ndarray:
        return self._thetas[start:stop]

    def _midpoint(self) -> np.ndarray:
        return self._thetas.mean(axis=0)
