"""The paper's claims, each checked against the measured numbers by a rule written here.

A verdict is one of ``reproduced``, ``not reproduced``, ``reproduced only under stated
conditions`` or ``not evaluated`` (its scenario was not run). Comparisons of two policies are
paired over the same seeds: a claim "A is smaller than B" is reproduced when A's mean is below
B's by more than ``MARGIN`` (relative) *and* A is below B on every seed; partially (some
metrics or some seeds) gives the conditional verdict.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
CONDITIONAL = "reproduced only under stated conditions"
NOT_EVALUATED = "not evaluated"

MARGIN = 0.05  # relative difference below which two policies count as equal
UNSTABLE_PEAK_ERROR = 0.25  # rad: half the reference amplitude
UNSTABLE_SATURATION = 0.25  # fraction of time at the torque limit

# Metrics[scenario][label][metric] -> per-episode values, (n,) or (n, 3)
Metrics = Mapping[str, Mapping[str, Mapping[str, np.ndarray]]]


@dataclasses.dataclass
class ClaimResult:
    number: int
    claim: str
    verdict: str
    measured: dict[str, Any]
    rule: str
    conditions: str = ""

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _scalar(values: np.ndarray) -> np.ndarray:
    """Per-episode scalar of a metric: per-joint metrics are reduced by their max over joints."""
    v = np.asarray(values, dtype=float)
    return v.max(axis=-1) if v.ndim == 2 else v


def compare_smaller(a: np.ndarray, b: np.ndarray) -> tuple[str, dict[str, float]]:
    """Is ``a`` (per episode) smaller than ``b`` on the same seeds? Verdict and numbers."""
    a, b = _scalar(a), _scalar(b)
    ma, mb = float(np.nanmean(a)), float(np.nanmean(b))
    rel = (mb - ma) / mb if mb else 0.0
    wins = float(np.mean(a < b))
    numbers = {"a_mean": ma, "b_mean": mb, "relative_reduction": rel, "fraction_of_seeds": wins}
    if rel > MARGIN and wins == 1.0:
        return REPRODUCED, numbers
    if rel > MARGIN or wins > 0.5:
        return CONDITIONAL, numbers
    return NOT_REPRODUCED, numbers


def _combine(verdicts: list[str]) -> str:
    if all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    if all(v == NOT_REPRODUCED for v in verdicts):
        return NOT_REPRODUCED
    return CONDITIONAL


def _pairwise(
    metrics: Metrics, scenario: str, a: str, b: str, names: tuple[str, ...]
) -> tuple[str, dict[str, Any]] | None:
    runs = metrics.get(scenario, {})
    if a not in runs or b not in runs:
        return None
    verdicts, measured = [], {}
    for name in names:
        verdict, numbers = compare_smaller(runs[a][name], runs[b][name])
        verdicts.append(verdict)
        measured[name] = {a: numbers["a_mean"], b: numbers["b_mean"], **numbers}
    return _combine(verdicts), measured


def is_unstable(m: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per episode: diverged, or a peak error above half the reference amplitude, or at the
    torque limit for more than a quarter of the time (what an experimenter stops)."""
    return (
        (np.asarray(m["diverged"]) > 0)
        | (_scalar(m["peak_error"]) > UNSTABLE_PEAK_ERROR)
        | (_scalar(m["saturation_fraction"]) > UNSTABLE_SATURATION)
    )


def _claim_pair(number, claim, scenario, a, b, names, rule) -> Callable[[Metrics], ClaimResult]:
    def check(metrics: Metrics) -> ClaimResult:
        result = _pairwise(metrics, scenario, a, b, names)
        if result is None:
            return ClaimResult(number, claim, NOT_EVALUATED, {}, rule)
        verdict, measured = result
        conditions = ""
        if verdict == CONDITIONAL:
            held = [
                n
                for n in names
                if compare_smaller(metrics[scenario][a][n], metrics[scenario][b][n])[0]
                == REPRODUCED
            ]
            conditions = f"holds for {held or 'no metric'} of {list(names)}"
        return ClaimResult(number, claim, verdict, measured, rule, conditions)

    return check


def _claim_epsilon(metrics: Metrics) -> ClaimResult:
    claim = "CAOFB goes unbounded at eps = 0.04 (and is bounded at eps = 0.05)"
    rule = (
        "unstable = diverged, or peak error > 0.25 rad, or saturated > 25 % of the time; "
        "reproduced if the paper-like setting (Euler observer, no delay) is unstable at 0.04 "
        "and stable at 0.05; conditional if that holds only in another setting"
    )
    runs = metrics.get("observer_epsilon", {})
    if not runs:
        return ClaimResult(5, claim, NOT_EVALUATED, {}, rule)
    measured, holds = {}, []
    for disc in ("euler", "exact"):
        for delay in (0, 1):
            key04 = f"cac_ofb eps=0.04 {disc} delay={delay}"
            key05 = f"cac_ofb eps=0.05 {disc} delay={delay}"
            if key04 not in runs or key05 not in runs:
                continue
            u04 = bool(is_unstable(runs[key04]).any())
            u05 = bool(is_unstable(runs[key05]).any())
            setting = f"{disc}, delay={delay}"
            measured[setting] = {
                "unstable_at_0.04": u04,
                "unstable_at_0.05": u05,
                "peak_error_0.04": float(np.nanmax(_scalar(runs[key04]["peak_error"]))),
                "peak_error_0.05": float(np.nanmax(_scalar(runs[key05]["peak_error"]))),
            }
            if u04 and not u05:
                holds.append(setting)
    if not measured:
        return ClaimResult(5, claim, NOT_EVALUATED, {}, rule)
    if "euler, delay=0" in holds:
        return ClaimResult(5, claim, REPRODUCED, measured, rule)
    if holds:
        return ClaimResult(5, claim, CONDITIONAL, measured, rule, f"only with {holds}")
    return ClaimResult(5, claim, NOT_REPRODUCED, measured, rule)


def _claim_gains(metrics: Metrics) -> ClaimResult:
    claim = "switching needs smaller gains for the same tracking"
    rule = (
        "reproduced if mm_instant at Gamma/10 tracks (RMS ||e||, whole episode and transient) "
        f"no worse than CAC at the paper's Gamma (within {MARGIN:.0%}) while CAC at Gamma/10 "
        "is worse than both"
    )
    runs = metrics.get("gain_reduction", {})
    needed = ("cac Gamma", "cac Gamma/10", "mm_instant Gamma/10")
    if not all(k in runs for k in needed):
        return ClaimResult(6, claim, NOT_EVALUATED, {}, rule)
    names = ("rms_error_norm", "rms_error_norm_transient")
    measured = {label: {n: float(np.nanmean(runs[label][n])) for n in names} for label in runs}
    ok_same = all(
        measured["mm_instant Gamma/10"][n] <= (1 + MARGIN) * measured["cac Gamma"][n] for n in names
    )
    cac_worse = all(
        measured["cac Gamma/10"][n] > (1 + MARGIN) * measured["mm_instant Gamma/10"][n]
        for n in names
    )
    if ok_same and cac_worse:
        return ClaimResult(6, claim, REPRODUCED, measured, rule)
    if ok_same or cac_worse:
        cond = "mm_instant at Gamma/10 matches CAC" if ok_same else "CAC degrades at Gamma/10"
        return ClaimResult(6, claim, CONDITIONAL, measured, rule, f"only: {cond}")
    return ClaimResult(6, claim, NOT_REPRODUCED, measured, rule)


CLAIM_CHECKS: tuple[Callable[[Metrics], ClaimResult], ...] = (
    _claim_pair(
        1,
        "Theorem 2 gives smaller transient tracking errors than CAC",
        "paper_state_feedback",
        "mm_instant",
        "cac",
        ("rms_error_transient", "peak_error_transient"),
        "paired over seeds on the first reference period: RMS and peak error (max over joints)",
    ),
    _claim_pair(
        2,
        "Theorem 2 gives smaller control effort than CAC",
        "paper_state_feedback",
        "mm_instant",
        "cac",
        ("effort", "effort_beyond_gravity"),
        "paired over seeds: integral of ||tau||^2 and of ||tau - G||^2 over the episode",
    ),
    _claim_pair(
        3,
        "Theorem 3 gives smaller errors and effort than CAOFB",
        "paper_output_feedback",
        "mm_instant_ofb",
        "cac_ofb",
        ("rms_error_norm", "rms_error_transient", "effort"),
        "paired over seeds: RMS ||e|| (episode), RMS transient error, integral of ||tau||^2",
    ),
    _claim_pair(
        4,
        "Theorem 3 shows less joint oscillation than CAOFB",
        "paper_output_feedback",
        "mm_instant_ofb",
        "cac_ofb",
        ("torque_variation",),
        "paired over seeds: total variation of the torque per second (max over joints)",
    ),
    _claim_epsilon,
    _claim_gains,
    _claim_pair(
        7,
        "Algorithm 1 can give large transients with many candidates",
        "paper_state_feedback",
        "mm_instant",
        "mm_prerouted",
        ("peak_error_transient", "rms_error_transient"),
        "reproduced if Algorithm 1's transient (peak and RMS, first period) exceeds "
        "Algorithm 2's, i.e. Algorithm 2 is smaller, paired over seeds",
    ),
)


def evaluate_claims(metrics: Metrics) -> list[ClaimResult]:
    """All seven claims against ``metrics`` (scenarios not run give ``not evaluated``)."""
    return [check(metrics) for check in CLAIM_CHECKS]
