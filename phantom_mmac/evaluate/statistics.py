"""Paired statistics of two policies on the same seeds: is candidate A better than reference B?

For per-seed values ``a`` (candidate) and ``b`` (reference) of one metric, ``(n,)`` each, seed
i of ``a`` paired with seed i of ``b`` (the same plant):

- per-seed difference ``d = a − b`` and relative difference ``r = (a − b) / |b|``;
- a seeded **percentile bootstrap** 95 % confidence interval of ``mean(r)`` (``n_resamples``
  resamples of the n seeds with replacement, :data:`DEFAULT_RESAMPLES` by default);
- the two-sided **Wilcoxon signed-rank** p-value of ``r`` (``scipy.stats.wilcoxon``; zeros
  dropped, its default): the same quantity as the interval, so both speak of one thing;
- a **verdict**: better (or worse) when the interval excludes 0 *and* p < ``alpha``, else
  "not distinguishable". Requiring both keeps a verdict from resting on one test's
  assumptions (the bootstrap's on a small n, the signed-rank test's symmetry);
- :func:`beyond_margin`, the verdict of the paper's claims (``claims.py``) and of the
  conditions map: better (worse) when the interval lies wholly beyond a margin on the better
  (worse) side, so that a difference smaller than the margin counts as none.

A pair where either value is not finite (NaN from a metric that does not apply) is left out;
:attr:`PairedComparison.n_excluded` counts them. A reference value of 0 with a candidate value
that is not 0 has no relative difference: ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike

DEFAULT_RESAMPLES = 10_000
DEFAULT_CONFIDENCE = 0.95
DEFAULT_ALPHA = 0.05
# resampled indices drawn per block: bounds the memory of a bootstrap of many seeds (8 MB)
# without changing a number (each row of draws consumes the generator the same way)
RESAMPLE_BLOCK = 1_000_000

BETTER = "better"
WORSE = "worse"
NOT_DISTINGUISHABLE = "not distinguishable"


def paired_differences(a: ArrayLike, b: ArrayLike) -> tuple[np.ndarray, np.ndarray, int]:
    """``(d, r, n_excluded)``: the differences ``a − b`` and relative differences
    ``(a − b) / |b|`` of the pairs where both are finite (``(m,)`` each), and how many pairs were
    left out. ``ValueError`` for shapes that differ or are not ``(n,)``, or for ``b == 0`` with
    ``a != 0``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be paired (n,) arrays, got shapes {a.shape} and {b.shape}")
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    d = a - b
    undefined = (b == 0) & (d != 0)
    if undefined.any():
        raise ValueError(
            f"reference value 0 with a candidate value {a[undefined][0]!r}: no relative difference"
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(d == 0, 0.0, d / np.abs(b))
    return d, r, int((~keep).sum())


def bootstrap_mean_ci(
    values: ArrayLike,
    *,
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval ``(lo, hi)`` of the mean of ``values (n,)``.

    Resample k (k = 0 … ``n_resamples`` − 1) is row k of
    ``np.random.default_rng(seed).integers(0, n, size=(n_resamples, n))`` (drawn in blocks of
    rows, which gives the same rows); the bounds are the ``(1 ∓ confidence)/2`` quantiles of
    the resample means (``np.quantile``, linear interpolation). NaN for an empty ``values``;
    both bounds the value itself for n = 1."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"values must be (n,), got shape {x.shape}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1, got {n_resamples}")
    n = x.size
    if n == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    rows = max(1, RESAMPLE_BLOCK // n)
    means = np.empty(n_resamples)
    for start in range(0, n_resamples, rows):
        k = min(rows, n_resamples - start)
        means[start : start + k] = x[rng.integers(0, n, size=(k, n))].mean(axis=1)
    tail = (1 - confidence) / 2
    lo, hi = np.quantile(means, [tail, 1 - tail])
    return float(lo), float(hi)


def wilcoxon_p(values: ArrayLike) -> float:
    """Two-sided Wilcoxon signed-rank p-value of ``values (n,)`` (paired differences) against a
    median of 0, ``scipy.stats.wilcoxon`` with its defaults (zeros dropped, exact for small n
    without ties). 1.0 when every value is 0 (no evidence of a difference); NaN for n < 2 (the
    test needs two pairs)."""
    from scipy import stats

    x = np.asarray(values, dtype=np.float64)
    if x.size < 2:
        return math.nan
    if not np.any(x):
        return 1.0
    with warnings.catch_warnings():
        # scipy warns when it falls back from the exact distribution (ties, zeros): expected
        warnings.simplefilter("ignore", UserWarning)
        return float(stats.wilcoxon(x).pvalue)


@dataclasses.dataclass(frozen=True)
class PairedComparison:
    """Candidate A against reference B on paired seeds (see the module docstring).

    ``difference``, ``relative_difference``: per kept seed, ``(m,)``; ``mean_relative``:
    their mean (a fraction: −0.1 is 10 % below B); ``ci``: its bootstrap interval;
    ``verdict``: :data:`BETTER`, :data:`WORSE` or :data:`NOT_DISTINGUISHABLE`, where better
    means smaller when ``smaller_is_better``."""

    difference: np.ndarray
    relative_difference: np.ndarray
    mean_relative: float
    ci: tuple[float, float]
    p_value: float
    verdict: str
    n_excluded: int
    n_resamples: int
    confidence: float
    alpha: float
    smaller_is_better: bool

    @property
    def n(self) -> int:
        """Seeds compared (pairs with both values finite)."""
        return int(self.difference.size)

    def sentence(self, reference: str = "B") -> str:
        """The verdict in words, e.g. ``better than B: 12.3 % lower [95 % CI 16.0 % lower to
        8.1 % lower], p = 0.0039 (n = 20)``: the mean relative difference and its interval
        (lower bound first), each worded by :func:`change_words`."""
        against = "from" if self.verdict == NOT_DISTINGUISHABLE else "than"
        return f"{self.verdict} {against} {reference}: {self._change_in_words()}"

    def relative_sentence(self, reference: str = "B") -> str:
        """The comparison as a table's cell wants it, the metric's own direction first:
        ``12.3 % lower than cac's [95 % CI 16.0 % lower to 8.1 % lower], p = 0.0039 (n = 20)``
        when the verdict holds, else ``not distinguishable from cac's: 1.2 % higher [95 % CI
        0.8 % lower to 3.1 % higher], p = 0.31 (n = 20)``."""
        words = self._change_in_words()
        if self.verdict == NOT_DISTINGUISHABLE:
            return f"not distinguishable from {reference}'s: {words}"
        change, rest = words.split(" [", 1)
        return f"{change} than {reference}'s [{rest}"

    def _change_in_words(self) -> str:
        lo, hi = self.ci
        p = "n/a" if math.isnan(self.p_value) else f"{self.p_value:.2g}"
        return (
            f"{change_words(self.mean_relative, 1)} [{self.confidence * 100:g} % CI "
            f"{change_words(lo, 1)} to {change_words(hi, 1)}], p = {p} (n = {self.n})"
        )


def change_words(change: float, decimals: int = 0) -> str:
    """A relative change with its direction in words: ``change`` is ``(a − b) / |b|`` (a
    fraction; a the value spoken of, b the one it is compared with), so −0.41 is ``"41 %
    lower"`` and 0.12 ``"12 % higher"``; exactly 0 is ``"equal"``, a non-finite change ``"not
    comparable"``. The percentage has ``decimals`` decimals, or one significant digit where
    those would round a change that is not 0 to 0 (0.004 → ``"0.4 % higher"``).

    The one wording of every relative change evaluate prints (the claims, the conditions map,
    the learned agents, :meth:`PairedComparison.sentence`)."""
    if not math.isfinite(change):
        return "not comparable"
    if change == 0:
        return "equal"
    size = abs(change) * 100
    text = f"{size:.{decimals}f}"
    if float(text) == 0:
        text = f"{size:.1g}"
    return f"{text} % {'lower' if change < 0 else 'higher'}"


def change_text(change: float | None) -> str:
    """:func:`change_words` with one decimal below 10 % (where the claims' 5 % margin needs it)
    and none from 10 % on: ``"4.5 % lower"``, ``"36 % higher"``; ``"n/a"`` for None or NaN."""
    if change is None or not math.isfinite(change):
        return "n/a"
    return change_words(change, 1 if round(abs(change) * 100) < 10 else 0)


def interval_text(low: float | None, high: float | None) -> str:
    """A confidence interval of a relative change in words, lower bound first:
    ``"[40 % lower to 31 % lower]"`` (each bound by :func:`change_text`)."""
    return f"[{change_text(low)} to {change_text(high)}]"


def compared_words(subject: str, reference: str, quantity: str, change: float,
                   decimals: int = 0) -> str:
    """``"mm_instant's RMS ‖e‖ is 41 % lower than cac's"``: ``subject``'s ``quantity`` against
    ``reference``'s, ``change`` = (subject − reference) / |reference| worded by
    :func:`change_words` (``"… is equal to cac's"`` for 0, ``"… is not comparable with
    cac's"`` for a non-finite change)."""
    words = change_words(change, decimals)
    joint = {"equal": "equal to", "not comparable": "not comparable with"}.get(words)
    return f"{subject}'s {quantity} is {joint or words + ' than'} {reference}'s"


def beyond_margin(
    ci: tuple[float, float], margin: float, *, smaller_is_better: bool = True
) -> str:
    """:data:`BETTER` when the interval ``ci`` of a relative difference lies wholly beyond
    ``margin`` (a fraction ≥ 0) on the better side — ``hi < −margin`` when smaller is better —,
    :data:`WORSE` when wholly beyond it on the other side (``lo > margin``), else
    :data:`NOT_DISTINGUISHABLE`; also for NaN bounds (no pairs). The bounds are strict: an
    interval that touches the margin is not beyond it."""
    if not margin >= 0:
        raise ValueError(f"margin must be a fraction >= 0, got {margin!r}")
    lo, hi = ci
    below, above = hi < -margin, lo > margin  # False for NaN
    if below or above:
        return BETTER if below == smaller_is_better else WORSE
    return NOT_DISTINGUISHABLE


def compare_paired(
    a: ArrayLike,
    b: ArrayLike,
    *,
    smaller_is_better: bool = True,
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    alpha: float = DEFAULT_ALPHA,
    seed: int = 0,
) -> PairedComparison:
    """Candidate ``a (n,)`` against reference ``b (n,)`` on paired seeds: differences, the
    bootstrap interval of the mean relative difference (seeded by ``seed``: the same inputs
    give the same interval), the Wilcoxon p-value and the verdict (module docstring)."""
    d, r, excluded = paired_differences(a, b)
    mean = float(r.mean()) if r.size else math.nan
    lo, hi = bootstrap_mean_ci(r, n_resamples=n_resamples, confidence=confidence, seed=seed)
    p = wilcoxon_p(r)
    verdict = NOT_DISTINGUISHABLE
    if p < alpha:  # False for NaN (n < 2)
        below, above = hi < 0, lo > 0
        if below or above:
            verdict = BETTER if below == smaller_is_better else WORSE
    return PairedComparison(
        difference=d,
        relative_difference=r,
        mean_relative=mean,
        ci=(lo, hi),
        p_value=p,
        verdict=verdict,
        n_excluded=excluded,
        n_resamples=n_resamples,
        confidence=confidence,
        alpha=alpha,
        smaller_is_better=smaller_is_better,
    )
