"""The verdict rules of claims.py on hand-made metrics dicts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from phantom_mmac.evaluate import claims
from phantom_mmac.evaluate.claims import (
    CONDITIONAL,
    MARGIN,
    NOT_EVALUATED,
    NOT_REPRODUCED,
    REPRODUCED,
    compare_smaller,
    evaluate_claims,
    is_unstable,
)
from phantom_mmac.evaluate.metrics import METRICS
from phantom_mmac.evaluate.scenarios import EPSILONS, SCENARIOS

# The paper's statements, written out independently of claims.py: claim number -> (the
# paper's settings as (scenario, smaller run, larger run), the metrics compared there, one
# setting that is not the paper's, the window of the paper's settings ("" where a claim has
# one window), the metrics reported beside them).
TRANSIENT, EPISODE = "1st period", "episode"
PAIR_CLAIMS = {
    1: (
        [("paper_state_feedback", "mm_instant", "cac")],
        ("rms_error_transient", "peak_error_transient"),
        ("paper_state_feedback", "mm_instant gate=identified", "cac"),
        "",
        (),
    ),
    2: (
        [("paper_state_feedback", "mm_instant", "cac")],
        ("effort_transient", "effort_beyond_gravity_transient"),
        ("randomized", "mm_instant", "cac"),
        TRANSIENT,
        (),
    ),
    3: (
        [("paper_output_feedback", "mm_instant_ofb", "cac_ofb")],
        (
            "rms_error_transient",
            "effort_transient",
            "energy_copper_loss_transient",
            "mechanical_work_transient",
        ),
        ("randomized", "mm_instant_ofb", "cac_ofb"),
        TRANSIENT,
        (),
    ),
    4: (
        [("paper_output_feedback", "mm_instant_ofb", "cac_ofb")],
        ("joint_oscillation",),
        ("randomized", "mm_instant_ofb", "cac_ofb"),
        "",
        ("error_reversals", "torque_variation"),
    ),
    7: (
        [("paper_state_feedback", "mm_instant", "mm_prerouted")],
        ("peak_error_transient", "rms_error_transient"),
        ("randomized", "mm_instant", "mm_prerouted"),
        "",
        (),
    ),
    8: (
        [
            ("paper_state_feedback", "mm_instant", "cac"),
            ("paper_output_feedback", "mm_instant_ofb", "cac_ofb"),
        ],
        ("theta_convergence_time", "gravity_convergence_time"),
        ("paper_state_feedback", "mm_instant gate=identified", "cac"),
        "",
        (),
    ),
    9: (
        [("payload_step", "mm_instant", "cac"), ("payload_step", "mm_instant", "mm_prerouted")],
        ("rms_error_norm_after_event", "theta_error_after_event"),
        ("friction_step", "mm_instant", "cac"),
        "",
        (),
    ),
}
# claims 2 and 3 over the whole episode: a further setting of each of their settings
EPISODE_METRICS = {
    2: ("effort", "effort_beyond_gravity"),
    3: ("rms_error_norm", "effort", "energy_copper_loss", "mechanical_work"),
}
SMALL, LARGE = 0.1, 0.5


def complete(metrics):
    """Every run gets every documented metric (equal values where the test sets none), as a real
    evaluation has: evaluate_claims runs all nine checks."""
    out = {}
    for scenario, runs in metrics.items():
        out[scenario] = {}
        for label, values in runs.items():
            n = len(next(iter(values.values()))) if values else 2
            filled = {
                name: np.ones((n, 3)) if per_joint else np.zeros(n)
                for name, (per_joint, _, _) in METRICS.items()
            }
            out[scenario][label] = {**filled, **values}
    return out


def verdict_of(number: int, metrics) -> claims.ClaimResult:
    (result,) = [c for c in evaluate_claims(complete(metrics)) if c.number == number]
    return result


def level(metric: str, value: float, n: int = 2) -> np.ndarray:
    """Per-episode values around ``value`` (seed i: value·(1 + i/100)), per joint if the metric
    has joints."""
    per_seed = value * (1 + np.arange(n) / 100)
    return np.outer(per_seed, np.ones(3)) if METRICS[metric][0] else per_seed


def pair_metrics(settings, names, a_value, b_value, metrics=None):
    """``metrics`` plus, in each setting, run a at ``a_value`` and run b at ``b_value``."""
    metrics = {} if metrics is None else metrics
    for scenario, a, b in settings:
        runs = metrics.setdefault(scenario, {})
        runs.setdefault(a, {}).update({n: level(n, a_value) for n in names})
        runs.setdefault(b, {}).update({n: level(n, b_value) for n in names})
    return metrics


def add_other(metrics, setting, names, wins: bool):
    """Run a of a non-paper ``setting`` won (a fifth of b) or lost (twice b); its run b keeps
    the values it already has where the paper's setting shares it (CAC in claims 1, 2, 8)."""
    scenario, a, b = setting
    runs = metrics.setdefault(scenario, {})
    if b not in runs:
        runs[b] = {n: level(n, LARGE) for n in names}
    runs[a] = {n: np.asarray(runs[b][n]) * (0.2 if wins else 2.0) for n in names}
    return metrics


def _key(setting, window: str = "") -> str:
    scenario, a, b = setting
    return f"{scenario}: {a} vs {b}" + (f", {window}" if window else "")


def _paper_key(number: int, index: int = 0) -> str:
    paper, _, _, window, _ = PAIR_CLAIMS[number]
    return _key(paper[index], window)


# ---------------------------------------------------------------- compare_smaller


def test_compare_smaller_clear_win():
    verdict, numbers = compare_smaller(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0]))
    assert verdict == REPRODUCED
    assert numbers == {
        "a_mean": 2.0,
        "b_mean": 4.0,
        "relative_reduction": 0.5,
        "fraction_of_seeds": 1.0,
    }


def test_compare_smaller_clear_loss():
    verdict, numbers = compare_smaller(np.array([2.0, 4.0, 6.0]), np.array([1.0, 2.0, 3.0]))
    assert verdict == NOT_REPRODUCED
    assert numbers["relative_reduction"] == pytest.approx(-1.0)
    assert numbers["fraction_of_seeds"] == 0.0


def test_compare_smaller_mean_win_but_one_seed_lost_is_conditional():
    verdict, numbers = compare_smaller(np.array([1.0, 1.0, 5.0]), np.array([3.0, 3.0, 4.0]))
    assert verdict == CONDITIONAL
    assert numbers["fraction_of_seeds"] == pytest.approx(2 / 3)
    assert numbers["relative_reduction"] == pytest.approx((10 / 3 - 7 / 3) / (10 / 3))


def test_compare_smaller_every_seed_but_within_the_margin_is_conditional():
    b = np.array([1.0, 2.0, 3.0])
    verdict, numbers = compare_smaller(b * (1 - MARGIN / 2), b)
    assert verdict == CONDITIONAL
    assert numbers["fraction_of_seeds"] == 1.0
    assert 0 < numbers["relative_reduction"] < MARGIN


def test_compare_smaller_equal_is_not_reproduced():
    a = np.array([1.0, 2.0])
    assert compare_smaller(a, a.copy())[0] == NOT_REPRODUCED
    assert compare_smaller(np.zeros(2), np.zeros(2))[0] == NOT_REPRODUCED


def test_compare_smaller_reduces_per_joint_metrics_by_their_max_joint():
    a = np.array([[0.1, 0.5, 0.1], [0.1, 0.5, 0.1]])  # smaller on two joints, worst joint larger
    b = np.full((2, 3), 0.4)
    verdict, numbers = compare_smaller(a, b)
    assert verdict == NOT_REPRODUCED
    assert numbers["a_mean"] == 0.5 and numbers["b_mean"] == 0.4
    assert compare_smaller(b, a)[0] == REPRODUCED


# ---------------------------------------------------------------- the pairwise claims


def _measured_keys(number: int, settings) -> set[str]:
    """The keys a claim measures when the runs of ``settings`` were played: claims 2 and 3
    measure each over the first period and over the episode."""
    if number in EPISODE_METRICS:
        return {_key(s, w) for s in settings for w in (TRANSIENT, EPISODE)}
    return {_key(s) for s in settings}


@pytest.mark.parametrize("number", sorted(PAIR_CLAIMS))
def test_pair_claim_won_in_the_papers_setting_is_reproduced_and_lost_is_not(number):
    paper, names, _, _, also = PAIR_CLAIMS[number]
    every = names + EPISODE_METRICS.get(number, ())  # claims 2, 3: won over the episode too
    won = verdict_of(number, pair_metrics(paper, every, SMALL, LARGE))
    assert won.verdict == won.old_rule_verdict == REPRODUCED and won.conditions == ""
    assert set(won.measured) == _measured_keys(number, paper)
    entry = won.measured[_paper_key(number)]
    assert entry["paper_setting"] is True
    assert set(entry["metrics"]) == set(names) | set(also)
    assert [n for n, m in entry["metrics"].items() if m["in_rule"]] == list(names)
    numbers = entry["metrics"][names[0]]
    a, b = paper[0][1], paper[0][2]
    assert numbers[a] == pytest.approx(SMALL * 1.005) and numbers[b] == pytest.approx(LARGE * 1.005)
    assert numbers["relative_reduction"] == pytest.approx(0.8)
    assert numbers["relative_difference"] == pytest.approx(-0.8)  # -0.8 on either seed
    assert (numbers["ci_low"], numbers["ci_high"]) == pytest.approx((-0.8, -0.8))
    assert numbers["p_value"] == pytest.approx(0.5)  # two seeds of one sign: 2 × 1/4
    assert numbers["fraction_of_seeds"] == 1.0 and numbers["n_seeds"] == 2
    lost = verdict_of(number, pair_metrics(paper, every, LARGE, SMALL))
    assert lost.verdict == lost.old_rule_verdict == NOT_REPRODUCED


@pytest.mark.parametrize("number", sorted(PAIR_CLAIMS))
def test_pair_claim_that_holds_only_outside_the_papers_setting_is_conditional(number):
    paper, names, other, window, _ = PAIR_CLAIMS[number]
    metrics = pair_metrics(paper, names, LARGE, SMALL)  # lost where the paper claims it
    metrics = add_other(metrics, other, names, wins=True)
    result = verdict_of(number, metrics)
    assert result.verdict == CONDITIONAL
    held, _, missed = result.conditions.partition("not in:")
    assert f"{other[1]} vs {other[2]}" in held
    assert f"{paper[0][1]} vs {paper[0][2]} (the paper's)" in missed
    assert result.measured[_key(other, window)]["paper_setting"] is False


@pytest.mark.parametrize("number", sorted(PAIR_CLAIMS))
def test_pair_claim_reproduced_in_the_papers_setting_says_where_else_it_fails(number):
    paper, names, other, window, _ = PAIR_CLAIMS[number]
    metrics = add_other(pair_metrics(paper, names, SMALL, LARGE), other, names, wins=False)
    result = verdict_of(number, metrics)
    assert result.verdict == REPRODUCED
    failed = result.conditions.split("not in: ")[1]
    assert claims_label(number, other, window) in failed


def claims_label(number, setting, window="") -> str:
    """How claims.py words a setting: its text (and window), then "a vs b"."""
    (check,) = [c for c in claims.CLAIM_CHECKS if getattr(c, "number", None) == number]
    (s,) = [s for s in check.settings if (s.scenario, s.a, s.b, s.window) == (*setting, window)]
    return f"{s.text}{', ' + window if window else ''}, {s.a} vs {s.b}"


@pytest.mark.parametrize("number", sorted(EPISODE_METRICS))
def test_claims_2_and_3_judge_the_first_period_and_report_the_episode(number):
    """Won over the first period, lost over the episode (the same runs): reproduced, the
    episode named where it fails; and the other way round only under stated conditions."""
    paper, names, _, _, _ = PAIR_CLAIMS[number]
    episode = EPISODE_METRICS[number]
    metrics = pair_metrics(paper, episode, LARGE, SMALL, pair_metrics(paper, names, SMALL, LARGE))
    result = verdict_of(number, metrics)
    assert result.verdict == REPRODUCED
    assert f"{EPISODE}, {paper[0][1]} vs {paper[0][2]}" in result.conditions.split("not in: ")[1]
    entry = result.measured[_key(paper[0], EPISODE)]
    assert entry["paper_setting"] is False and set(entry["metrics"]) == set(episode)
    swapped = pair_metrics(paper, names, LARGE, SMALL, pair_metrics(paper, episode, SMALL, LARGE))
    assert verdict_of(number, swapped).verdict == CONDITIONAL


def test_claim_4_reports_chattering_but_judges_the_joint_oscillation():
    paper, names, _, _, also = PAIR_CLAIMS[4]
    metrics = pair_metrics(paper, also, LARGE, SMALL, pair_metrics(paper, names, SMALL, LARGE))
    result = verdict_of(4, metrics)
    assert result.verdict == REPRODUCED and result.conditions == ""
    entry = result.measured[_paper_key(4)]["metrics"]
    assert entry["torque_variation"]["relative_difference"] == pytest.approx(4.0)  # 0.5 vs 0.1
    assert entry["torque_variation"]["in_rule"] is False
    lost = pair_metrics(paper, names, LARGE, SMALL, pair_metrics(paper, also, SMALL, LARGE))
    assert verdict_of(4, lost).verdict == NOT_REPRODUCED


@pytest.mark.parametrize("number", sorted(PAIR_CLAIMS))
def test_pair_claim_missing_run_or_scenario_is_not_evaluated(number):
    paper, names, _, _, _ = PAIR_CLAIMS[number]
    scenario, a, b = paper[0]
    values = {n: level(n, 1.0) for n in names}
    assert verdict_of(number, {}).verdict == NOT_EVALUATED
    assert verdict_of(number, {scenario: {a: values}}).verdict == NOT_EVALUATED
    assert verdict_of(number, {"other": {a: values, b: values}}).verdict == NOT_EVALUATED


@pytest.mark.parametrize("number", [n for n in sorted(PAIR_CLAIMS) if len(PAIR_CLAIMS[n][1]) > 1])
def test_pair_claim_mixed_metrics_is_conditional_and_names_what_held(number):
    paper, names, _, _, _ = PAIR_CLAIMS[number]
    metrics = pair_metrics(paper, names, SMALL, LARGE)
    for scenario, a, _ in paper:
        metrics[scenario][a][names[-1]] = level(names[-1], 0.9)  # the last metric is lost
    result = verdict_of(number, metrics)
    assert result.verdict == CONDITIONAL
    assert f"(only {claims.METRIC_WORDS[names[0]]}" in result.conditions
    assert claims.METRIC_WORDS[names[-1]] not in result.conditions


@pytest.mark.parametrize("number", [n for n in sorted(PAIR_CLAIMS) if len(PAIR_CLAIMS[n][0]) > 1])
def test_pair_claim_won_in_only_one_of_the_papers_settings_is_conditional(number):
    paper, names, _, _, _ = PAIR_CLAIMS[number]
    metrics = pair_metrics(paper[:1], names, SMALL, LARGE)
    for scenario, a, b in paper[1:]:  # lost there: b at half of a (claim 9 shares run a)
        runs = metrics.setdefault(scenario, {})
        runs.setdefault(a, {n: level(n, LARGE) for n in names})
        runs[b] = {n: np.asarray(runs[a][n]) * 0.5 for n in names}
    assert verdict_of(number, metrics).verdict == CONDITIONAL
    both = pair_metrics(paper, names, SMALL, LARGE)
    assert verdict_of(number, both).verdict == REPRODUCED


def _claim1_with(a_values, b_values) -> claims.ClaimResult:
    """Claim 1 with both metrics of its paper setting at per-seed values ``a_values`` (run a)
    and ``b_values`` (run b), ``(n,)`` (every joint alike) or ``(n, 3)``."""
    paper, names, _, _, _ = PAIR_CLAIMS[1]
    scenario, a, b = paper[0]

    def joints(v):
        v = np.asarray(v, dtype=float)
        return v if v.ndim == 2 else np.outer(v, np.ones(3))

    metrics = {scenario: {a: {n: joints(a_values) for n in names},
                          b: {n: joints(b_values) for n in names}}}  # fmt: skip
    return verdict_of(1, metrics)


def _claim1_numbers(result: claims.ClaimResult) -> dict:
    return result.measured[_paper_key(1)]["metrics"]["rms_error_transient"]


def test_the_interval_is_a_direct_numpy_bootstrap_of_the_per_seed_relative_differences():
    rng = np.random.default_rng(3)
    b = rng.uniform(0.5, 1.5, size=(12, 3))
    a = b * rng.uniform(0.6, 1.0, size=(12, 3))
    numbers = _claim1_numbers(_claim1_with(a, b))
    r = (a.max(axis=1) - b.max(axis=1)) / b.max(axis=1)  # the worst joint of each seed
    draws = np.random.default_rng(0).integers(0, 12, size=(10_000, 12))
    lo, hi = np.quantile(r[draws].mean(axis=1), [0.025, 0.975])
    assert numbers["relative_difference"] == pytest.approx(r.mean(), rel=1e-12)
    assert (numbers["ci_low"], numbers["ci_high"]) == pytest.approx((lo, hi), rel=1e-12)
    assert numbers["p_value"] == pytest.approx(stats.wilcoxon(r).pvalue, rel=1e-12)
    joint = numbers["per_joint"][1]
    r1 = (a[:, 1] - b[:, 1]) / b[:, 1]
    lo1, hi1 = np.quantile(r1[draws].mean(axis=1), [0.025, 0.975])
    assert (joint["ci_low"], joint["ci_high"]) == pytest.approx((lo1, hi1), rel=1e-12)


@pytest.mark.parametrize(
    ("a_value", "holds"),
    [(19.0, False), (18.99, True)],  # r = -1/20 = -MARGIN exactly: not beyond it
)
def test_the_rule_at_the_margin_with_one_seed(a_value, holds):
    numbers = _claim1_numbers(_claim1_with([a_value], [20.0]))
    assert math.isnan(numbers["ci_low"]) and math.isnan(numbers["p_value"])  # one seed
    assert numbers["holds"] is holds and numbers["holds_old_rule"] is holds


@pytest.mark.parametrize(("spread", "holds"), [(0.004, True), (0.06, False)])
def test_the_rule_needs_the_whole_interval_beyond_the_margin(spread, holds):
    """Ten seeds alternating at −8 % ± ``spread``, every one smaller: the old rule holds
    either way; the interval of the mean is ≈ −8 % ± 2·spread/√10, below −5 % for the narrow
    spread, reaching past it for the wide one (seeds at −2 % and −14 %)."""
    r = -0.08 + spread * np.tile([1.0, -1.0], 5)
    b = np.linspace(1.0, 2.0, 10)
    numbers = _claim1_numbers(_claim1_with(b * (1 + r), b))
    assert numbers["holds_old_rule"] is True
    assert numbers["holds"] is holds
    assert (numbers["ci_high"] < -MARGIN) is holds


def test_old_and_new_rule_differ_on_a_constructed_case_either_way():
    b = np.linspace(1.0, 2.0, 50)
    # 49 seeds 30 % smaller, one 5 % larger: the interval is far below −5 %, but not every seed
    # is smaller: the new rule holds, the old does not
    r = np.r_[np.full(49, -0.3), 0.05]
    one_lost = _claim1_with(b * (1 + r), b)
    assert (one_lost.verdict, one_lost.old_rule_verdict) == (REPRODUCED, NOT_REPRODUCED)
    assert _claim1_numbers(one_lost)["ci_high"] < -0.25
    # every seed smaller, the mean 6.5 % smaller, but half the seeds only 1 % smaller: the
    # interval reaches above −5 %: the old rule holds, the new does not
    r = np.tile([-0.01, -0.12], 25)
    narrow = _claim1_with(b * (1 + r), b)
    assert (narrow.verdict, narrow.old_rule_verdict) == (NOT_REPRODUCED, REPRODUCED)
    numbers = _claim1_numbers(narrow)
    assert numbers["ci_low"] < -MARGIN < numbers["ci_high"]


@pytest.mark.parametrize(("spread", "worse"), [(0.0, True), (0.2, False)])
def test_a_joint_worse_beyond_its_own_interval_breaks_a_per_joint_claim(spread, worse):
    """The worst joint is far below b's on ten seeds; joint 1 is 10 % worse on average, its
    seeds at +10 % ± ``spread``: with no spread its interval lies wholly above +5 % (the joint
    is worse: the claim breaks); with ± 20 % it is ≈ 10 % ± 12 %, reaching below +5 % (not
    shown to be worse: the claim holds). The old rule reads the joint's mean (10 % worse) and
    breaks either way."""
    b = np.tile([0.5, 0.9, 0.9], (10, 1))
    a = np.tile([0.55, 0.1, 0.2], (10, 1))
    a[:, 0] += 0.5 * spread * np.tile([1.0, -1.0], 5)
    result = _claim1_with(a, b)
    numbers = _claim1_numbers(result)
    assert numbers["per_joint"][0]["relative_difference"] == pytest.approx(0.1)
    assert numbers["joints_worse"] == [1]  # the old rule's reading
    assert numbers["joints_worse_beyond_ci"] == ([1] if worse else [])
    assert numbers["holds"] is not worse and numbers["holds_old_rule"] is False
    assert result.verdict == (NOT_REPRODUCED if worse else REPRODUCED)


@pytest.mark.parametrize(("joint1", "verdict"), [(0.52, REPRODUCED), (0.6, NOT_REPRODUCED)])
def test_a_joint_worse_than_the_margin_breaks_a_per_joint_claim(joint1, verdict):
    # the worst joint of a (0.2) is below b's (0.5) either way; joint 1 is 4 % or 20 % worse
    # on both seeds alike (an interval of one point): both rules agree
    paper, names, _, _, _ = PAIR_CLAIMS[1]
    scenario, a, b = paper[0]
    metrics = {scenario: {a: {}, b: {}}}
    for n in names:
        metrics[scenario][a][n] = np.tile([joint1, 0.1, 0.2], (2, 1))
        metrics[scenario][b][n] = np.tile([0.5, 0.9, 0.9], (2, 1))
    result = verdict_of(1, metrics)
    assert result.verdict == result.old_rule_verdict == verdict
    numbers = result.measured[_key(paper[0])]["metrics"][names[0]]
    assert numbers["relative_reduction"] == pytest.approx((0.9 - joint1) / 0.9)
    assert numbers["joints_worse"] == ([] if joint1 < 0.5 * (1 + MARGIN) else [1])
    assert numbers["joints_worse_beyond_ci"] == numbers["joints_worse"]
    assert numbers["joints_better"] == [2, 3]
    assert numbers["per_joint"][0]["relative_reduction"] == pytest.approx((0.5 - joint1) / 0.5)


def test_pair_claim_lost_on_one_seed_under_the_old_rule():
    paper, names, _, _, _ = PAIR_CLAIMS[1]
    scenario, a, b = paper[0]
    metrics = pair_metrics(paper, names, SMALL, LARGE)
    for n in names:
        metrics[scenario][a][n] = np.outer([0.1, 0.1, 0.6], np.ones(3))  # mean wins, seed 3 lost
        metrics[scenario][b][n] = np.full((3, 3), 0.5)
    result = verdict_of(1, metrics)
    assert result.verdict == result.old_rule_verdict == NOT_REPRODUCED
    numbers = result.measured[_key(paper[0])]["metrics"][names[0]]
    assert numbers["fraction_of_seeds"] == pytest.approx(2 / 3)
    assert numbers["relative_reduction"] == pytest.approx(1 - (0.8 / 3) / 0.5)
    # r = −0.8, −0.8, +0.2: a resample of the lost seed alone has mean +0.2
    assert numbers["ci_high"] == pytest.approx(0.2)


def test_convergence_claim_counts_a_censored_time_as_a_lower_bound():
    # a reaches 10 % at 5 s; b never does (censored at the 24 s episode end, flag 0)
    paper, names, _, _, _ = PAIR_CLAIMS[8]
    metrics = {}
    for scenario, a, b in paper:
        metrics[scenario] = {
            a: {**{n: np.full(2, 5.0) for n in names}, "theta_converged": np.ones(2),
                "gravity_converged": np.ones(2)},
            b: {**{n: np.full(2, 24.0) for n in names}, "theta_converged": np.zeros(2),
                "gravity_converged": np.zeros(2)},
        }  # fmt: skip
    result = verdict_of(8, metrics)
    assert result.verdict == REPRODUCED
    numbers = result.measured[_key(paper[0])]["metrics"]["theta_convergence_time"]
    assert numbers["converged"] == {"mm_instant": 2, "cac": 0}
    # both censored: equal times, no claim
    for scenario, a, _ in paper:
        metrics[scenario][a].update({n: np.full(2, 24.0) for n in names})
    assert verdict_of(8, metrics).verdict == NOT_REPRODUCED


def test_pair_claim_settings_name_runs_that_the_scenarios_have():
    pair_checks = [c for c in claims.CLAIM_CHECKS if isinstance(c, claims.PairClaim)]
    assert sorted(c.number for c in pair_checks) == sorted(PAIR_CLAIMS)
    for check in pair_checks:
        paper, names, other, window, also = PAIR_CLAIMS[check.number]
        assert check.names == names and check.also == also
        papers = [(s.scenario, s.a, s.b) for s in check.settings if s.paper]
        assert papers == paper
        assert all(s.window == window for s in check.settings if s.paper)
        assert other in [(s.scenario, s.a, s.b) for s in check.settings]
        for s in check.settings:
            assert {s.a, s.b} <= {r.label for r in SCENARIOS[s.scenario].runs}, s
            assert set(s.names or names) | set(also) <= set(METRICS)
            if s.window == EPISODE:
                assert s.names == EPISODE_METRICS[check.number] and not s.paper


def test_claim_definitions_name_runs_that_the_scenarios_have():
    labels = {r.label for r in SCENARIOS["observer_epsilon"].runs}
    for disc in ("euler", "exact"):
        for delay in (0, 1):
            for eps in ("0.04", "0.05"):
                assert f"cac_ofb eps={eps} {disc} delay={delay}" in labels
    assert {0.04, 0.05} <= set(EPSILONS)
    gains = {r.label for r in SCENARIOS["gain_reduction"].runs}
    assert {"cac Gamma", "cac Gamma/10", "mm_instant Gamma/10"} <= gains


def test_no_metrics_gives_nine_not_evaluated():
    results = evaluate_claims({})
    assert [c.number for c in results] == list(range(1, 10))
    assert all(c.verdict == NOT_EVALUATED for c in results)
    assert all(c.rule and c.claim and c.setting for c in results)


# ---------------------------------------------------------------- the epsilon claim


def _stability(unstable: bool | str, n: int = 2) -> dict[str, np.ndarray]:
    m = {
        "diverged": np.zeros(n),
        "peak_error": np.full((n, 3), 0.05),
        "saturation_fraction": np.zeros((n, 3)),
    }
    if unstable in (True, "diverged"):
        m["diverged"][-1] = 1.0
    elif unstable == "peak":
        m["peak_error"][-1, 1] = 0.3
    elif unstable == "saturation":
        m["saturation_fraction"][-1, 2] = 0.3
    return m


def _eps_metrics(unstable_settings: dict[str, tuple[bool, bool]]) -> dict:
    """``{"euler, delay=0": (unstable at 0.04, unstable at 0.05), ...}``; others stable."""
    runs = {}
    for disc in ("euler", "exact"):
        for delay in (0, 1):
            u04, u05 = unstable_settings.get(f"{disc}, delay={delay}", (False, False))
            for eps in EPSILONS:
                unstable = u04 if eps == 0.04 else u05 if eps == 0.05 else False
                runs[f"cac_ofb eps={eps:g} {disc} delay={delay}"] = _stability(unstable)
    return {"observer_epsilon": runs}


@pytest.mark.parametrize("how", ["diverged", "peak", "saturation"])
def test_is_unstable_criteria(how):
    assert not is_unstable(_stability(False)).any()
    np.testing.assert_array_equal(is_unstable(_stability(how)), [False, True])


def test_is_unstable_thresholds_are_strict():
    m = _stability(False)
    m["peak_error"][:] = claims.UNSTABLE_PEAK_ERROR
    m["saturation_fraction"][:] = claims.UNSTABLE_SATURATION
    assert not is_unstable(m).any()


def test_epsilon_claim_reproduced_in_the_paper_like_setting():
    result = verdict_of(5, _eps_metrics({"euler, delay=0": (True, False)}))
    assert result.verdict == REPRODUCED
    assert result.measured["euler, delay=0"]["unstable_at_0.04"] is True
    assert result.measured["euler, delay=0"]["unstable_at_0.05"] is False
    assert result.measured["euler, delay=0"]["peak_error_0.05"] == pytest.approx(0.05)
    assert set(result.measured) == {
        "euler, delay=0",
        "euler, delay=1",
        "exact, delay=0",
        "exact, delay=1",
    }


def test_epsilon_claim_only_with_delay_is_conditional():
    result = verdict_of(5, _eps_metrics({"euler, delay=1": (True, False)}))
    assert result.verdict == CONDITIONAL
    assert "euler, delay=1" in result.conditions


def test_epsilon_claim_unstable_at_both_or_neither_is_not_reproduced():
    assert verdict_of(5, _eps_metrics({})).verdict == NOT_REPRODUCED
    both = _eps_metrics({"euler, delay=0": (True, True)})
    assert verdict_of(5, both).verdict == NOT_REPRODUCED
    inverted = _eps_metrics({"euler, delay=0": (False, True)})
    assert verdict_of(5, inverted).verdict == NOT_REPRODUCED


def test_epsilon_claim_without_its_scenario_is_not_evaluated():
    assert verdict_of(5, {"paper_state_feedback": {}}).verdict == NOT_EVALUATED


def test_epsilon_claim_without_epsilon_runs_is_not_evaluated():
    result = verdict_of(5, {"observer_epsilon": {"pd": _stability(False)}})
    assert result.verdict == NOT_EVALUATED


# ---------------------------------------------------------------- the gains claim


def _gains(cac: float, mm10: float, cac10: float, transient_scale: float = 1.0) -> dict:
    def run(value):
        return {
            "rms_error_norm": np.array([value, value]),
            "rms_error_norm_transient": np.array([value, value]) * transient_scale,
        }

    return {
        "gain_reduction": {
            "cac Gamma": run(cac),
            "mm_instant Gamma/10": run(mm10),
            "cac Gamma/10": run(cac10),
            "mm_instant Gamma/100": run(99.0),  # not part of the rule
        }
    }


def test_gains_claim_reproduced():
    result = verdict_of(6, _gains(cac=1.0, mm10=1.03, cac10=2.0))
    assert result.verdict == REPRODUCED
    assert result.measured["cac Gamma/10"]["rms_error_norm"] == 2.0
    assert result.measured["mm_instant Gamma/10"]["rms_error_norm_transient"] == 1.03


def test_gains_claim_conditional_either_way():
    worse = verdict_of(6, _gains(cac=1.0, mm10=1.2, cac10=2.0))
    assert worse.verdict == CONDITIONAL and "CAC degrades" in worse.conditions
    same = verdict_of(6, _gains(cac=1.0, mm10=1.0, cac10=1.02))
    assert same.verdict == CONDITIONAL and "matches" in same.conditions


def test_gains_claim_not_reproduced():
    assert verdict_of(6, _gains(cac=1.0, mm10=1.5, cac10=1.5)).verdict == NOT_REPRODUCED


def test_gains_claim_missing_runs_not_evaluated():
    metrics = _gains(cac=1.0, mm10=1.0, cac10=2.0)
    del metrics["gain_reduction"]["cac Gamma/10"]
    assert verdict_of(6, metrics).verdict == NOT_EVALUATED
    assert verdict_of(6, {}).verdict == NOT_EVALUATED


def test_a_setting_whose_metrics_were_not_measurable_is_not_evaluated():
    # an episode that ends before the payload step has no after-event numbers (NaN)
    paper, names, _, _, _ = PAIR_CLAIMS[9]
    metrics = pair_metrics(paper, names, np.nan, np.nan)
    assert verdict_of(9, metrics).verdict == NOT_EVALUATED
    metrics = pair_metrics(paper[:1], names, SMALL, LARGE, metrics)  # one setting measured
    result = verdict_of(9, metrics)
    assert list(result.measured) == [_key(paper[0])]
    assert result.verdict == CONDITIONAL  # it holds there, the other paper setting is missing
    assert result.conditions.endswith("1 of the paper's 2 settings not run")


def test_claim_results_are_strict_json():
    result = claims.ClaimResult(1, "c", REPRODUCED, {"s": {"a": float("nan"), "b": [np.inf]}}, "r")
    doc = result.as_dict()
    assert doc["measured"] == {"s": {"a": None, "b": [None]}}
    json.dumps(doc, allow_nan=False)
