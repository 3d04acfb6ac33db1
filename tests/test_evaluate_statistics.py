"""evaluate.statistics: paired differences, bootstrap interval, Wilcoxon p-value, verdicts,
each against an independent computation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from phantom_mmac.evaluate import statistics as st


def test_differences_and_relative_differences_by_hand():
    d, r, excluded = st.paired_differences([1.0, 3.0, 2.0, np.nan], [2.0, 2.0, 2.0, 1.0])
    np.testing.assert_array_equal(d, [-1.0, 1.0, 0.0])
    np.testing.assert_array_equal(r, [-0.5, 0.5, 0.0])
    assert excluded == 1


def test_relative_difference_uses_the_size_of_a_negative_reference():
    _, r, _ = st.paired_differences([-1.0, 0.0], [-2.0, 0.0])
    np.testing.assert_array_equal(r, [0.5, 0.0])  # -1 is above -2 by half of |-2|; 0 vs 0 is 0


@pytest.mark.parametrize(
    ("a", "b", "match"),
    [
        ([1.0], [0.0], "reference value 0"),
        ([1.0, 2.0], [1.0], "paired"),
        ([[1.0]], [[1.0]], "paired"),
    ],
)
def test_bad_pairs_are_refused(a, b, match):
    with pytest.raises(ValueError, match=match):
        st.paired_differences(a, b)


def test_bootstrap_equals_a_brute_force_loop_over_the_documented_draws():
    x = np.array([0.3, -0.1, 0.25, 0.05, 0.4, -0.2, 0.15])
    lo, hi = st.bootstrap_mean_ci(x, n_resamples=500, confidence=0.9, seed=7)
    rng = np.random.default_rng(7)
    idx = rng.integers(0, x.size, size=(500, x.size))
    means = [sum(x[j] for j in row) / x.size for row in idx]
    assert (lo, hi) == pytest.approx(tuple(np.quantile(means, [0.05, 0.95])), abs=1e-15)


def test_drawing_in_blocks_changes_no_number(monkeypatch):
    x = np.linspace(-1.0, 2.0, 13)
    whole = st.bootstrap_mean_ci(x, n_resamples=1000, seed=3)
    monkeypatch.setattr(st, "RESAMPLE_BLOCK", 5 * x.size)  # blocks of 5 rows, a ragged last one
    assert st.bootstrap_mean_ci(x, n_resamples=1000, seed=3) == whole


def test_bootstrap_approaches_the_exact_bootstrap_distribution():
    """n = 4: all 4⁴ resamples are equally likely, so the exact percentile bounds are quantiles
    of the 256 means; 200 000 seeded resamples are within a few thousandths of them."""
    x = np.array([0.0, 1.0, 3.0, 10.0])
    exact = [np.mean(x[list(c)]) for c in itertools.product(range(4), repeat=4)]
    want = np.quantile(exact, [0.025, 0.975])
    got = st.bootstrap_mean_ci(x, n_resamples=200_000, seed=1)
    np.testing.assert_allclose(got, want, atol=0.06)  # the exact ones: 0.5 and 7.75


def test_bootstrap_agrees_with_scipy_percentile_bootstrap():
    x = np.random.default_rng(0).normal(0.1, 0.3, size=30)
    ours = st.bootstrap_mean_ci(x, n_resamples=20_000, seed=2)
    theirs = stats.bootstrap(
        (x,), np.mean, n_resamples=20_000, method="percentile", random_state=5
    ).confidence_interval
    np.testing.assert_allclose(ours, (theirs.low, theirs.high), atol=0.01)


def test_bootstrap_is_reproducible_with_a_seed_and_varies_without_the_same_one():
    x = np.random.default_rng(1).normal(size=20)
    assert st.bootstrap_mean_ci(x, seed=11) == st.bootstrap_mean_ci(x, seed=11)
    assert st.bootstrap_mean_ci(x, seed=11) != st.bootstrap_mean_ci(x, seed=12)


def test_bootstrap_of_one_or_no_value():
    assert st.bootstrap_mean_ci([0.25]) == (0.25, 0.25)
    assert all(math.isnan(v) for v in st.bootstrap_mean_ci([]))


def test_wilcoxon_is_scipy_on_small_samples_and_handles_the_edge_cases():
    x = np.array([-0.3, -0.1, -0.25, 0.05, -0.4, -0.2])
    assert st.wilcoxon_p(x) == stats.wilcoxon(x).pvalue
    # exact null distribution by hand: only 1 of the 2⁶ sign patterns has rank sum ≤ 1 on the
    # positive side (the observed one: only the smallest |x| positive), two-sided ×2
    assert st.wilcoxon_p(x) == pytest.approx(2 * 2 / 64)
    assert st.wilcoxon_p(np.zeros(5)) == 1.0
    assert math.isnan(st.wilcoxon_p([0.2]))
    assert math.isnan(st.wilcoxon_p([]))


def test_a_clearly_smaller_candidate_is_better():
    b = np.linspace(1.0, 2.0, 12)
    a = 0.8 * b  # 20 % below on every seed
    c = st.compare_paired(a, b, n_resamples=2000, seed=0)
    assert c.verdict == st.BETTER and c.n == 12 and c.n_excluded == 0
    assert c.mean_relative == pytest.approx(-0.2)
    assert c.ci == pytest.approx((-0.2, -0.2))  # every resample of a constant has its mean
    assert c.p_value == stats.wilcoxon(np.full(12, -0.2)).pvalue
    assert c.sentence("cac").startswith(
        "better than cac: 20.0 % lower [95 % CI 20.0 % lower to 20.0 % lower], p = "
    )


def test_direction_follows_smaller_is_better():
    b = np.linspace(1.0, 2.0, 10)
    a = b * np.linspace(1.1, 1.3, 10)  # 10-30 % above
    assert st.compare_paired(a, b).verdict == st.WORSE
    reward = st.compare_paired(a, b, smaller_is_better=False)
    assert reward.verdict == st.BETTER
    lo, hi = reward.ci
    assert 0.1 <= lo <= reward.mean_relative <= hi <= 0.3
    text = reward.sentence()  # a larger reward is better: "higher" and better
    assert text.startswith(f"better than B: {reward.mean_relative * 100:.1f} % higher")
    assert f"[95 % CI {lo * 100:.1f} % higher to {hi * 100:.1f} % higher]" in text


def test_worse_reports_the_increase_and_its_interval_in_order():
    b = np.ones(8)
    a = np.array([1.1, 1.2, 1.15, 1.3, 1.05, 1.25, 1.1, 1.2])
    c = st.compare_paired(a, b, seed=4)
    lo, hi = c.ci
    assert c.verdict == st.WORSE and 0.05 <= lo < hi <= 0.3
    assert f"worse than B: {np.mean(a - 1) * 100:.1f} % higher" in c.sentence()
    assert f"[95 % CI {lo * 100:.1f} % higher to {hi * 100:.1f} % higher]" in c.sentence()


def test_mixed_signs_are_not_distinguishable():
    b = np.ones(10)
    a = b + np.array([0.1, -0.1, 0.05, -0.05, 0.2, -0.2, 0.01, -0.02, 0.03, -0.01])
    c = st.compare_paired(a, b)
    assert c.verdict == st.NOT_DISTINGUISHABLE
    assert c.ci[0] < 0 < c.ci[1] and c.p_value > 0.5
    # the interval spans 0: its bounds in opposite directions, the lower one first
    assert c.sentence().startswith("not distinguishable from B: ")
    assert f"CI {-c.ci[0] * 100:.1f} % lower to {c.ci[1] * 100:.1f} % higher]" in c.sentence()


def test_identical_policies_and_too_few_seeds_are_not_distinguishable():
    same = st.compare_paired([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same.verdict == st.NOT_DISTINGUISHABLE and same.p_value == 1.0 and same.ci == (0, 0)
    one = st.compare_paired([0.5], [1.0])
    assert one.verdict == st.NOT_DISTINGUISHABLE and math.isnan(one.p_value)
    assert "p = n/a (n = 1)" in one.sentence()


def test_both_the_test_and_the_interval_must_agree():
    """19 seeds 1 % better and one 100 % worse: the signed-rank test sees a shift (p < 0.01)
    but the mean and its interval straddle 0, so no verdict; and an interval that excludes 0
    gives none at a level the test cannot reach."""
    b = np.ones(20)
    a = np.r_[np.full(19, 0.99), 2.0]
    c = st.compare_paired(a, b)
    assert c.p_value < 0.01 and c.ci[0] < 0 < c.ci[1]
    assert c.verdict == st.NOT_DISTINGUISHABLE
    clear = st.compare_paired(0.8 * b, b, alpha=1e-9)  # exact p of n = 20 is at least 2/2**20
    assert clear.ci[1] < 0 and clear.verdict == st.NOT_DISTINGUISHABLE


@pytest.mark.parametrize(
    ("ci", "verdict"),
    [
        ((-0.30, -0.0501), st.BETTER),  # wholly below -5 %
        ((-0.30, -0.05), st.NOT_DISTINGUISHABLE),  # touches the margin: not beyond it
        ((-0.30, 0.01), st.NOT_DISTINGUISHABLE),  # a large mean, but the interval reaches 0
        ((-0.04, -0.01), st.NOT_DISTINGUISHABLE),  # surely smaller, but by less than 5 %
        ((0.0501, 0.2), st.WORSE),
        ((0.05, 0.2), st.NOT_DISTINGUISHABLE),
        ((math.nan, math.nan), st.NOT_DISTINGUISHABLE),
    ],
)
def test_beyond_margin_at_its_boundaries(ci, verdict):
    assert st.beyond_margin(ci, 0.05) == verdict
    flipped = {st.BETTER: st.WORSE, st.WORSE: st.BETTER}.get(verdict, verdict)
    assert st.beyond_margin(ci, 0.05, smaller_is_better=False) == flipped


def test_beyond_margin_refuses_a_negative_margin():
    with pytest.raises(ValueError, match="margin must be a fraction >= 0"):
        st.beyond_margin((0.0, 0.1), -0.05)


def test_the_relative_sentence_says_lower_or_higher_with_the_interval_in_words():
    b = np.linspace(1.0, 2.0, 10)
    lower = st.compare_paired(b * np.linspace(0.7, 0.9, 10), b)  # 10-30 % below
    lo, hi = lower.ci
    assert lower.verdict == st.BETTER and -0.3 <= lo < hi <= -0.1
    assert lower.relative_sentence("cac") == (
        f"{-lower.mean_relative * 100:.1f} % lower than cac's [95 % CI {-lo * 100:.1f} % lower "
        f"to {-hi * 100:.1f} % lower], p = {lower.p_value:.2g} (n = 10)"
    )
    higher = st.compare_paired(b * np.linspace(1.1, 1.3, 10), b)
    assert higher.verdict == st.WORSE
    assert higher.relative_sentence("cac").startswith(
        f"{higher.mean_relative * 100:.1f} % higher than cac's [95 % CI "
        f"{higher.ci[0] * 100:.1f} % higher"
    )
    # the direction is the metric's, not the verdict's: a larger reward is higher and better
    reward = st.compare_paired(b * np.linspace(1.1, 1.3, 10), b, smaller_is_better=False)
    assert reward.verdict == st.BETTER and " higher than " in reward.relative_sentence()


def test_the_relative_sentence_of_no_verdict_words_each_bound():
    b = np.ones(10)
    a = b + np.array([0.1, -0.1, 0.05, -0.05, 0.2, -0.2, 0.01, -0.02, 0.03, -0.01])
    c = st.compare_paired(a, b)
    lo, hi = c.ci
    assert lo < 0 < hi
    assert c.relative_sentence("cac") == (
        f"not distinguishable from cac's: {st.change_words(c.mean_relative, 1)} [95 % CI "
        f"{abs(lo) * 100:.1f} % lower to {hi * 100:.1f} % higher], p = {c.p_value:.2g} (n = 10)"
    )
