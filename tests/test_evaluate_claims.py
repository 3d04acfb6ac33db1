"""The verdict rules of claims.py on hand-made metrics dicts."""

from __future__ import annotations

import numpy as np
import pytest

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

# claim number -> (scenario, smaller run, larger run, metrics compared): the paper's statements
PAIR_CLAIMS = {
    1: (
        "paper_state_feedback",
        "mm_instant",
        "cac",
        ("rms_error_transient", "peak_error_transient"),
    ),
    2: ("paper_state_feedback", "mm_instant", "cac", ("effort", "effort_beyond_gravity")),
    3: (
        "paper_output_feedback",
        "mm_instant_ofb",
        "cac_ofb",
        ("rms_error_norm", "rms_error_transient", "effort"),
    ),
    4: ("paper_output_feedback", "mm_instant_ofb", "cac_ofb", ("torque_variation",)),
    7: (
        "paper_state_feedback",
        "mm_instant",
        "mm_prerouted",
        ("peak_error_transient", "rms_error_transient"),
    ),
}


def complete(metrics):
    """Every run gets every documented metric (equal values where the test sets none), as a real
    evaluation has: evaluate_claims runs all seven checks."""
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


def _pair_metrics(scenario, a, b, names, a_values, b_values):
    return {scenario: {a: dict(a_values), b: dict(b_values)}}


@pytest.mark.parametrize("number", sorted(PAIR_CLAIMS))
def test_pair_claim_clear_win_and_clear_loss(number):
    scenario, a, b, names = PAIR_CLAIMS[number]
    small = {n: np.array([[0.1, 0.2, 0.1], [0.2, 0.1, 0.1]]) for n in names}
    large = {n: np.array([[0.5, 0.4, 0.3], [0.6, 0.4, 0.2]]) for n in names}
    won = verdict_of(number, _pair_metrics(scenario, a, b, names, small, large))
    assert won.verdict == REPRODUCED and won.conditions == ""
    assert set(won.measured) == set(names)
    assert won.measured[names[0]][a] == pytest.approx(0.2)
    assert won.measured[names[0]][b] == pytest.approx(0.55)
    lost = verdict_of(number, _pair_metrics(scenario, a, b, names, large, small))
    assert lost.verdict == NOT_REPRODUCED


@pytest.mark.parametrize("number", sorted(PAIR_CLAIMS))
def test_pair_claim_missing_run_or_scenario_is_not_evaluated(number):
    scenario, a, b, names = PAIR_CLAIMS[number]
    values = {n: np.ones(2) for n in names}
    assert verdict_of(number, {}).verdict == NOT_EVALUATED
    assert verdict_of(number, {scenario: {a: values}}).verdict == NOT_EVALUATED
    assert verdict_of(number, {"other": {a: values, b: values}}).verdict == NOT_EVALUATED


@pytest.mark.parametrize("number", [n for n in sorted(PAIR_CLAIMS) if len(PAIR_CLAIMS[n][3]) > 1])
def test_pair_claim_mixed_metrics_is_conditional_and_names_what_held(number):
    scenario, a, b, names = PAIR_CLAIMS[number]
    a_values = {n: np.array([0.1, 0.1]) for n in names}
    b_values = {n: np.array([0.5, 0.5]) for n in names}
    a_values[names[-1]] = np.array([0.9, 0.9])  # the last metric is lost
    result = verdict_of(number, _pair_metrics(scenario, a, b, names, a_values, b_values))
    assert result.verdict == CONDITIONAL
    assert repr(names[0]) in result.conditions
    assert "holds for" in result.conditions


def test_pair_claim_mixed_seeds_is_conditional():
    scenario, a, b, names = PAIR_CLAIMS[1]
    a_values = {n: np.array([0.1, 0.1, 0.6]) for n in names}
    b_values = {n: np.array([0.5, 0.5, 0.5]) for n in names}
    result = verdict_of(1, _pair_metrics(scenario, a, b, names, a_values, b_values))
    assert result.verdict == CONDITIONAL
    assert result.measured[names[0]]["fraction_of_seeds"] == pytest.approx(2 / 3)


def test_claim_definitions_name_runs_that_the_scenarios_have():
    for scenario, a, b, _ in PAIR_CLAIMS.values():
        labels = {r.label for r in SCENARIOS[scenario].runs}
        assert {a, b} <= labels
    labels = {r.label for r in SCENARIOS["observer_epsilon"].runs}
    for disc in ("euler", "exact"):
        for delay in (0, 1):
            for eps in ("0.04", "0.05"):
                assert f"cac_ofb eps={eps} {disc} delay={delay}" in labels
    assert {0.04, 0.05} <= set(EPSILONS)
    gains = {r.label for r in SCENARIOS["gain_reduction"].runs}
    assert {"cac Gamma", "cac Gamma/10", "mm_instant Gamma/10"} <= gains


def test_no_metrics_gives_seven_not_evaluated():
    results = evaluate_claims({})
    assert [c.number for c in results] == [1, 2, 3, 4, 5, 6, 7]
    assert all(c.verdict == NOT_EVALUATED for c in results)
    assert all(c.rule and c.claim for c in results)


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
