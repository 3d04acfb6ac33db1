"""The paper's claims, each checked against the measured numbers by a rule written here.

A verdict is one of ``reproduced``, ``not reproduced``, ``reproduced only under stated
conditions`` or ``not evaluated`` (none of its settings was run).

Most claims say "A is smaller than B". Each such claim is measured in one or more *settings*
(a scenario and two of its runs: plant nominal or randomized, state or output feedback,
Algorithm 2's gate, a time window, ...); one or more of them is the paper's own setting. In a
setting of n seeds, per metric, the per-seed relative difference r_i = (a_i − b_i) / |b_i|
(per-joint metrics: of each seed's worst joint) has a mean, a seeded bootstrap 95 %
confidence interval of that mean and a Wilcoxon signed-rank p-value
(:func:`phantom_mmac.evaluate.statistics.compare_paired`). A metric **holds** when

- the interval lies wholly below −``MARGIN``: A is smaller than B by more than 5 % across the
  whole interval, not only on average; and
- for a per-joint metric, no joint is worse beyond its own interval: no joint's interval of
  its own r lies wholly above +``MARGIN``
  (:func:`phantom_mmac.evaluate.statistics.beyond_margin`).

With one seed (the nominal plant: deterministic) the interval is that seed's r itself, and the
rule reads r < −``MARGIN`` with no joint's r above +``MARGIN``. The p-value is reported, not
part of the rule: with fewer than 6 seeds the two-sided signed-rank test cannot reach 0.05.

The rule before it, :func:`old_rule_holds` (A's mean more than ``MARGIN`` below B's, A smaller
on every seed, no joint's mean more than ``MARGIN`` worse), is still computed: every metric
entry says whether it holds under both, and every claim has its verdict under both
(``old_rule_verdict``), so a report shows which verdicts the interval changes. The verdict,
under either rule:

- ``reproduced``: every metric of the rule holds in every paper setting (all of them run);
- ``reproduced only under stated conditions``: some metric holds in some setting (the
  conditions list where it holds and where it does not);
- ``not reproduced``: no metric holds in any setting that was run.

Metrics a claim also reports (``PairClaim.also``: claim 4's chattering, say) are compared the
same way but never enter the verdict.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from phantom_mmac.evaluate import statistics
from phantom_mmac.evaluate.metrics import CONVERGENCE_FRACTION, EVENT_WINDOW
from phantom_mmac.evaluate.oscillation import OSCILLATION_CUTOFF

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
    """One claim's verdict. ``setting``: the paper's setting it is judged in; ``measured``: the
    numbers per setting (JSON-ready); ``conditions``: where it holds and where it does not;
    ``old_rule_verdict``: the verdict under :func:`old_rule_holds` (claims 5 and 6 have one
    rule: the same verdict)."""

    number: int
    claim: str
    verdict: str
    measured: dict[str, Any]
    rule: str
    conditions: str = ""
    setting: str = ""
    old_rule_verdict: str = ""

    def __post_init__(self) -> None:
        if not self.old_rule_verdict:
            self.old_rule_verdict = self.verdict

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: non-finite numbers become None (summary.json is strict JSON)."""
        return _finite_or_none(dataclasses.asdict(self))


def _finite_or_none(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


@dataclasses.dataclass(frozen=True)
class Setting:
    """Where a comparison "run ``a`` is smaller than run ``b``" is measured."""

    scenario: str
    a: str
    b: str
    text: str  # the conditions in words: plant, feedback, gate, ...
    paper: bool = False  # the paper's own setting
    names: tuple[str, ...] = ()  # the rule's metrics here; () for the claim's own
    window: str = ""  # the time window in words, where a claim is measured in several

    @property
    def key(self) -> str:
        return f"{self.scenario}: {self.a} vs {self.b}" + (
            f", {self.window}" if self.window else ""
        )

    @property
    def label(self) -> str:
        where = f"{self.text}, {self.window}" if self.window else self.text
        return f"{where}, {self.a} vs {self.b}" + (" (the paper's)" if self.paper else "")


def _scalar(values: np.ndarray) -> np.ndarray:
    """Per-episode scalar of a metric: per-joint metrics are reduced by their max over joints."""
    v = np.asarray(values, dtype=float)
    return v.max(axis=-1) if v.ndim == 2 else v


def compare_smaller(a: np.ndarray, b: np.ndarray) -> tuple[str, dict[str, float]]:
    """The rule before the confidence intervals: is ``a`` (per episode) smaller than ``b`` on
    the same seeds? Verdict and numbers.

    ``reproduced``: mean smaller by more than ``MARGIN`` and smaller on every seed;
    ``reproduced only under stated conditions``: one of the two; else ``not reproduced``."""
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


def old_rule_holds(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether "``a`` smaller than ``b``" holds under the rule before the confidence intervals
    (module docstring): ``a``, ``b`` per episode, ``(n,)`` or ``(n, 3)`` on the same seeds; a
    per-joint metric by its worst joint, and no joint's mean more than ``MARGIN`` worse."""
    va, vb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if compare_smaller(va, vb)[0] != REPRODUCED:
        return False
    if va.ndim == 1:
        return True
    joints = (compare_smaller(va[:, j], vb[:, j])[1] for j in range(va.shape[1]))
    return all(n["relative_reduction"] >= -MARGIN for n in joints)


def _interval(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """The paired statistics of ``a``, ``b`` ``(n,)``: the mean relative difference, its
    bootstrap interval and p-value (NaN for fewer than two seeds, where there is no interval)
    and the verdict against ``MARGIN`` (with one seed: its own relative difference's)."""
    c = statistics.compare_paired(a, b)
    several = c.n > 1
    return {
        "relative_difference": c.mean_relative,
        "ci_low": c.ci[0] if several else float("nan"),
        "ci_high": c.ci[1] if several else float("nan"),
        "p_value": c.p_value,
        "beyond_margin": statistics.beyond_margin(c.ci, MARGIN),
    }


# a convergence time that never happened is censored at the episode's end; its flag says so
CONVERGED_FLAGS = {
    "theta_convergence_time": "theta_converged",
    "gravity_convergence_time": "gravity_converged",
}


def compare_in_setting(
    a: Mapping[str, np.ndarray],
    b: Mapping[str, np.ndarray],
    setting: Setting,
    metric: str,
    in_rule: bool = True,
) -> dict[str, Any]:
    """One metric of one setting: both means; the relative reduction 1 − mean(a)/mean(b) and
    the fraction of seeds on which ``a`` is smaller (the old rule's numbers); the mean
    per-seed relative difference with ``ci_low``, ``ci_high``, ``p_value`` (the rule's); per
    joint the same, where the metric has joints; and whether it holds under either rule
    (``holds``, ``holds_old_rule``). ``in_rule``: the metric decides the verdict."""
    va, vb = np.asarray(a[metric], dtype=float), np.asarray(b[metric], dtype=float)
    _, numbers = compare_smaller(va, vb)
    stats = _interval(_scalar(va), _scalar(vb))
    entry: dict[str, Any] = {
        setting.a: numbers["a_mean"],
        setting.b: numbers["b_mean"],
        "relative_reduction": numbers["relative_reduction"],
        "fraction_of_seeds": numbers["fraction_of_seeds"],
        "n_seeds": int(va.shape[0]),
        **{k: v for k, v in stats.items() if k != "beyond_margin"},
        "holds": stats["beyond_margin"] == statistics.BETTER,
        "holds_old_rule": old_rule_holds(va, vb),
        "in_rule": in_rule,
    }
    if va.ndim == 2:
        joints = [(compare_smaller(va[:, j], vb[:, j])[1], _interval(va[:, j], vb[:, j]))
                  for j in range(va.shape[1])]  # fmt: skip
        entry["per_joint"] = [
            {
                setting.a: n["a_mean"],
                setting.b: n["b_mean"],
                "relative_reduction": n["relative_reduction"],
                **{k: v for k, v in i.items() if k != "beyond_margin"},
            }
            for n, i in joints
        ]
        entry["joints_better"] = [
            j for j, (n, _) in enumerate(joints, 1) if n["relative_reduction"] > MARGIN
        ]
        entry["joints_worse"] = [
            j for j, (n, _) in enumerate(joints, 1) if n["relative_reduction"] < -MARGIN
        ]
        entry["joints_worse_beyond_ci"] = [
            j for j, (_, i) in enumerate(joints, 1) if i["beyond_margin"] == statistics.WORSE
        ]
        entry["holds"] = entry["holds"] and not entry["joints_worse_beyond_ci"]
    flag = CONVERGED_FLAGS.get(metric)
    if flag is not None and flag in a and flag in b:  # how many episodes got there at all
        entry["converged"] = {
            setting.a: int(np.sum(np.asarray(a[flag]) > 0)),
            setting.b: int(np.sum(np.asarray(b[flag]) > 0)),
        }
    return entry


def _measurable(runs: Mapping[str, Mapping[str, np.ndarray]], s: Setting, names) -> bool:
    """Both runs were played and every metric has a finite value in each (an episode that
    ends before the event has no after-event numbers)."""
    return (
        s.a in runs
        and s.b in runs
        and all(np.isfinite(_scalar(runs[label][n])).any() for label in (s.a, s.b) for n in names)
    )


def _verdict(
    settings: Sequence[Setting], measured: Mapping[str, Any], holds: str
) -> tuple[str, list[str], list[str], int]:
    """The verdict over the measured ``settings`` by the metric entries' flag ``holds``
    (module docstring); and the labels of the settings where some metric held (with the
    metrics, where not all did) and where none did, and how many paper settings were run."""
    held: list[str] = []
    failed: list[str] = []
    paper_ok = []
    for s in settings:
        if s.key not in measured:
            continue
        entries = measured[s.key]["metrics"]
        names = [n for n, e in entries.items() if e["in_rule"]]
        ok = [n for n in names if entries[n][holds]]
        if ok:
            only = f" (only {' / '.join(METRIC_WORDS.get(n, n) for n in ok)})"
            held.append(s.label + (only if len(ok) < len(names) else ""))
        else:
            failed.append(s.label)
        if s.paper:
            paper_ok.append(len(ok) == len(names))
    n_paper = sum(s.paper for s in settings)
    if len(paper_ok) == n_paper and all(paper_ok):
        verdict = REPRODUCED
    elif held:
        verdict = CONDITIONAL
    else:
        verdict = NOT_REPRODUCED
    return verdict, held, failed, len(paper_ok)


def pair_verdict(
    metrics: Metrics,
    settings: Sequence[Setting],
    names: Sequence[str],
    also: Sequence[str] = (),
) -> tuple[str, str, dict[str, Any], str]:
    """The verdict of "a is smaller than b in ``names``" over ``settings`` (module docstring;
    a setting's own ``names`` replace these), with ``also`` compared but not in the rule:
    ``(verdict, old rule's verdict, measured by setting key, conditions)``."""
    measured: dict[str, Any] = {}
    for s in settings:
        runs = metrics.get(s.scenario, {})
        rule = s.names or tuple(names)
        if not _measurable(runs, s, rule):  # not run, or not measurable
            continue
        reported = [n for n in also if _measurable(runs, s, (n,))]
        measured[s.key] = {
            "setting": s.text,
            "window": s.window,
            "a": s.a,
            "b": s.b,
            "paper_setting": s.paper,
            "metrics": {
                **{n: compare_in_setting(runs[s.a], runs[s.b], s, n) for n in rule},
                **{n: compare_in_setting(runs[s.a], runs[s.b], s, n, False) for n in reported},
            },
        }
    if not measured:
        return NOT_EVALUATED, NOT_EVALUATED, {}, ""
    verdict, held, failed, paper_run = _verdict(settings, measured, "holds")
    old_verdict = _verdict(settings, measured, "holds_old_rule")[0]
    n_paper = sum(s.paper for s in settings)
    parts = []
    if held and (failed or verdict == CONDITIONAL):
        parts.append("holds in: " + "; ".join(held))
    if failed and held:
        parts.append("not in: " + "; ".join(failed))
    if paper_run < n_paper:
        parts.append(f"{n_paper - paper_run} of the paper's {n_paper} settings not run")
    return verdict, old_verdict, measured, ". ".join(parts)


@dataclasses.dataclass(frozen=True)
class PairClaim:
    """A claim "a is smaller than b in ``names``", checked over ``settings`` by
    :func:`pair_verdict` (a setting with its own ``names`` uses those); ``also``: metrics
    reported beside them, not in the rule. Calling it on the metrics gives its
    :class:`ClaimResult`."""

    number: int
    claim: str
    settings: tuple[Setting, ...]
    names: tuple[str, ...]
    rule: str
    also: tuple[str, ...] = ()

    def __call__(self, metrics: Metrics) -> ClaimResult:
        verdict, old, measured, conditions = pair_verdict(
            metrics, self.settings, self.names, self.also
        )
        paper = "; ".join(
            f"{s.text}{', ' + s.window if s.window else ''}, {s.a} vs {s.b} ({s.scenario})"
            for s in self.settings
            if s.paper
        )
        return ClaimResult(
            self.number, self.claim, verdict, measured, self.rule, conditions, paper, old
        )


def is_unstable(m: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per episode: diverged, or a peak error above half the reference amplitude, or at the
    torque limit for more than a quarter of the time (what an experimenter stops)."""
    return (
        (np.asarray(m["diverged"]) > 0)
        | (_scalar(m["peak_error"]) > UNSTABLE_PEAK_ERROR)
        | (_scalar(m["saturation_fraction"]) > UNSTABLE_SATURATION)
    )


EPSILON_PAPER_SETTING = "euler, delay=0"


def _claim_epsilon(metrics: Metrics) -> ClaimResult:
    claim = "CAOFB goes unbounded at eps = 0.04 (and is bounded at eps = 0.05)"
    setting = "nominal plant, observer discretised by Euler, no actuation delay (observer_epsilon)"
    rule = (
        "unstable = diverged, or peak error > 0.25 rad, or saturated > 25 % of the time; "
        "reproduced if the paper-like setting (Euler observer, no delay) is unstable at 0.04 "
        "and stable at 0.05; conditional if that holds only in another setting"
    )
    runs = metrics.get("observer_epsilon", {})
    measured, holds = {}, []
    for disc in ("euler", "exact"):
        for delay in (0, 1):
            key04 = f"cac_ofb eps=0.04 {disc} delay={delay}"
            key05 = f"cac_ofb eps=0.05 {disc} delay={delay}"
            if key04 not in runs or key05 not in runs:
                continue
            u04 = bool(is_unstable(runs[key04]).any())
            u05 = bool(is_unstable(runs[key05]).any())
            name = f"{disc}, delay={delay}"
            measured[name] = {
                "unstable_at_0.04": u04,
                "unstable_at_0.05": u05,
                "peak_error_0.04": float(np.nanmax(_scalar(runs[key04]["peak_error"]))),
                "peak_error_0.05": float(np.nanmax(_scalar(runs[key05]["peak_error"]))),
            }
            if u04 and not u05:
                holds.append(name)
    if not measured:
        return ClaimResult(5, claim, NOT_EVALUATED, {}, rule, setting=setting)
    if EPSILON_PAPER_SETTING in holds:
        verdict, conditions = REPRODUCED, ""
    elif holds:
        verdict, conditions = CONDITIONAL, f"holds only with {holds}"
    else:
        verdict, conditions = NOT_REPRODUCED, ""
    return ClaimResult(5, claim, verdict, measured, rule, conditions, setting)


def _claim_gains(metrics: Metrics) -> ClaimResult:
    claim = "switching needs smaller gains for the same tracking"
    setting = f"{SF}, {WELLPOSED} (gain_reduction)"
    rule = (
        "reproduced if mm_instant at Gamma/10 tracks (RMS ||e||, whole episode and transient) "
        f"no worse than CAC at the paper's Gamma (within {MARGIN:.0%}) while CAC at Gamma/10 "
        "is worse than both"
    )
    runs = metrics.get("gain_reduction", {})
    needed = ("cac Gamma", "cac Gamma/10", "mm_instant Gamma/10")
    if not all(k in runs for k in needed):
        return ClaimResult(6, claim, NOT_EVALUATED, {}, rule, setting=setting)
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
        return ClaimResult(6, claim, REPRODUCED, measured, rule, setting=setting)
    if ok_same or cac_worse:
        cond = (
            "holds only in part: mm_instant at Gamma/10 matches CAC at Gamma, but CAC at "
            "Gamma/10 is not worse"
            if ok_same
            else "holds only in part: CAC degrades at Gamma/10 more than Algorithm 2, but "
            "Algorithm 2 at Gamma/10 does not match CAC at the paper's Gamma"
        )
        return ClaimResult(6, claim, CONDITIONAL, measured, rule, cond, setting)
    return ClaimResult(6, claim, NOT_REPRODUCED, measured, rule, setting=setting)


# ---------------------------------------------------------------- the settings

# the words of SETTINGS_LEGEND
SF = "nominal plant, state feedback"
OFB = "nominal plant, observer"
RAND = "randomized plants"
WELLPOSED = "gate=wellposed"
IDENTIFIED = "gate=identified"
FORGETTING = "forgetting 1/s"
SETTINGS_LEGEND = (
    "Settings: *nominal plant* = the published PHANToM parameters with a 50 g tip (one "
    "episode: the plant and the reference are deterministic); *randomized plants* = "
    "PhantomTrackingRandomized-v1 on the held-out seeds; *state feedback* = backward-difference "
    "velocity, Γ = 500·I (mN·m units); *observer* = the high-gain observer (3), ε = 0.05, "
    "Γ = I; *gate=wellposed* = Algorithm 2 uses θ_LS as soon as ξ is invertible (the default, "
    "the paper's reading); *gate=identified* = only once ξ passes an excitation test (a "
    "departure from the paper); *forgetting 1/s* = ξ, β of the regression forget at a rate of "
    "1/s (a departure: the paper's ξ has none); *payload step* = +50 g at 12 s; *friction "
    "step* = viscous and Coulomb friction ×3 at 12 s (friction is outside the 8-parameter "
    "model); *1st period* = the first reference period, 0–8 s; *episode* = the whole 24 s. "
    '"a vs b": the claim is that a is smaller; a change is the mean over seeds of a\'s '
    "relative difference to b, in brackets its bootstrap 95 % confidence interval, p the "
    "Wilcoxon signed-rank p-value (settings with more than one seed). A metric holds in a "
    f"setting when the interval lies wholly below −{MARGIN:.0%} (one seed: the change itself) "
    f"and (per-joint metrics) no joint's own interval lies wholly above +{MARGIN:.0%}; "
    "reproduced = every metric of the rule holds in the paper's setting(s); reproduced only "
    'under stated conditions = some metric holds in some setting; "also:" metrics are '
    'reported, not in the rule. "old rule": the verdict under the rule before the '
    f"intervals (a's mean more than {MARGIN:.0%} below b's, a smaller on every seed, no "
    f"joint's mean more than {MARGIN:.0%} worse), where it differs."
)
# how the claims name a metric (per-joint metrics are compared by their worst joint)
METRIC_WORDS = {
    "rms_error_transient": "RMS e, 1st period, worst joint",
    "peak_error_transient": "peak e, 1st period, worst joint",
    "rms_error_norm": "RMS ‖e‖",
    "rms_error_norm_transient": "RMS ‖e‖, 1st period",
    "unstable_at_0.04": "unstable at ε = 0.04",
    "unstable_at_0.05": "at 0.05",
    "peak_error_0.04": "peak error [rad] at 0.04",
    "peak_error_0.05": "at 0.05",
    "effort": "∫‖τ‖²dt",
    "effort_beyond_gravity": "∫‖τ−G‖²dt",
    "effort_transient": "∫‖τ‖²dt, 1st period",
    "effort_beyond_gravity_transient": "∫‖τ−G‖²dt, 1st period",
    "energy_copper_loss": "copper loss",
    "energy_copper_loss_transient": "copper loss, 1st period",
    "mechanical_work": "positive work",
    "mechanical_work_transient": "positive work, 1st period",
    "rms_error": "RMS e, worst joint",
    "joint_oscillation": f"RMS e above {OSCILLATION_CUTOFF:g} Hz, worst joint",
    "error_reversals": "reversals of de/dt per s, worst joint",
    "torque_variation": "TV(τ)/s, worst joint",
    "theta_convergence_time": f"time to ½‖θ̃‖²_Γ⁻¹ < {CONVERGENCE_FRACTION:.0%}",
    "gravity_convergence_time": f"time to ½‖θ̃‖²_Γ⁻¹ of θ7, θ8 < {CONVERGENCE_FRACTION:.0%}",
    "rms_error_norm_after_event": f"RMS ‖e‖ {EVENT_WINDOW:g} s after",
    "theta_error_after_event": f"mean ½‖θ̃‖²_Γ⁻¹ {EVENT_WINDOW:g} s after",
    "effort_after_event": f"∫‖τ‖²dt {EVENT_WINDOW:g} s after",
}


def _theorem2_settings() -> tuple[Setting, ...]:
    """Theorem 2 (mm_instant) against CAC: the paper's experiment, and the randomized plants,
    each with either gate."""
    identified = "mm_instant gate=identified"
    return (
        Setting("paper_state_feedback", "mm_instant", "cac", f"{SF}, {WELLPOSED}", True),
        Setting("paper_state_feedback", identified, "cac", f"{SF}, {IDENTIFIED}"),
        Setting("randomized", "mm_instant", "cac", f"{RAND}, state feedback, {WELLPOSED}"),
        Setting("randomized", identified, "cac", f"{RAND}, state feedback, {IDENTIFIED}"),
    )


TRANSIENT = "1st period"
EPISODE = "episode"


def _windows(
    settings: Sequence[Setting], transient: tuple[str, ...], episode: tuple[str, ...]
) -> tuple[Setting, ...]:
    """Each setting twice: over the first reference period with the metrics ``transient``
    (the paper's setting where the setting is: its words are of the transient), then over the
    whole episode with ``episode`` (a further setting)."""
    out: list[Setting] = []
    for s in settings:
        out.append(dataclasses.replace(s, names=transient, window=TRANSIENT))
        out.append(dataclasses.replace(s, names=episode, window=EPISODE, paper=False))
    return tuple(out)


THEOREM3_SETTINGS = (
    Setting("paper_output_feedback", "mm_instant_ofb", "cac_ofb", f"{OFB}, {WELLPOSED}", True),
    Setting("randomized", "mm_instant_ofb", "cac_ofb", f"{RAND}, observer, {WELLPOSED}"),
)

ALGORITHM1_SETTINGS = (
    Setting("paper_state_feedback", "mm_instant", "mm_prerouted", f"{SF}, {WELLPOSED}", True),
    Setting("randomized", "mm_instant", "mm_prerouted", f"{RAND}, state feedback, {WELLPOSED}"),
)


def _sudden_change_settings() -> tuple[Setting, ...]:
    """Claim 9: Algorithm 2 against CAC and against Algorithm 1 after a payload step (the
    paper's case: θ changes) and after a friction step (outside the 8-parameter model), with
    either gate, and Theorem 3 against CAOFB after both steps."""
    payload, friction = "payload step", "friction step"
    identified, forgetting = "mm_instant gate=identified", "mm_instant forgetting=1/s"
    out = []
    for b in ("cac", "mm_prerouted"):
        out += [
            Setting("payload_step", "mm_instant", b, f"{SF}, {payload}, {WELLPOSED}", True),
            Setting("payload_step", identified, b, f"{SF}, {payload}, {IDENTIFIED}"),
            Setting("payload_step", forgetting, b, f"{SF}, {payload}, {WELLPOSED}, {FORGETTING}"),
            Setting("friction_step", "mm_instant", b, f"{SF}, {friction}, {WELLPOSED}"),
        ]
    for scenario, step in (("payload_step", payload), ("friction_step", friction)):
        out.append(Setting(scenario, "mm_instant_ofb", "cac_ofb", f"{OFB}, {step}, {WELLPOSED}"))
    return tuple(out)


CLAIM_CHECKS: tuple[Callable[[Metrics], ClaimResult], ...] = (
    PairClaim(
        1,
        "Theorem 2 gives smaller transient tracking errors than CAC",
        _theorem2_settings(),
        ("rms_error_transient", "peak_error_transient"),
        "first reference period: RMS and peak error per joint, compared by the worst joint, "
        "no joint worse; paired over seeds",
    ),
    PairClaim(
        2,
        "Theorem 2 gives smaller control effort than CAC",
        _windows(
            _theorem2_settings(),
            (EFFORT_TRANSIENT := ("effort_transient", "effort_beyond_gravity_transient")),
            ("effort", "effort_beyond_gravity"),
        ),
        EFFORT_TRANSIENT,
        "integral of ||tau||^2 and of ||tau - G||^2 over the first reference period (the "
        "paper's 'transient ... control efforts'), and over the episode as a further setting; "
        "paired over seeds",
    ),
    PairClaim(
        3,
        "Theorem 3 gives smaller errors and effort than CAOFB (it 'saves power consumption')",
        _windows(
            THEOREM3_SETTINGS,
            (
                CLAIM3_TRANSIENT := (
                    "rms_error_transient",
                    "effort_transient",
                    "energy_copper_loss_transient",
                    "mechanical_work_transient",
                )
            ),
            ("rms_error_norm", "effort", "energy_copper_loss", "mechanical_work"),
        ),
        CLAIM3_TRANSIENT,
        "first reference period: RMS error per joint (worst joint), integral of ||tau||^2, the "
        "motors' copper loss and positive mechanical work [J]; over the episode as a further "
        "setting: RMS ||e|| and the same three; paired over seeds",
    ),
    PairClaim(
        4,
        "Theorem 3 shows less joint oscillation than CAOFB",
        THEOREM3_SETTINGS,
        ("joint_oscillation",),
        f"RMS of the tracking error above {OSCILLATION_CUTOFF:g} Hz (the reference's band is "
        "below), per joint, worst joint; also reported, not in the rule: reversals of de/dt "
        "per second and the torque's total variation per second (chattering); paired over seeds",
        ("error_reversals", "torque_variation"),
    ),
    _claim_epsilon,
    _claim_gains,
    PairClaim(
        7,
        "Algorithm 1 can give large transients with many candidates",
        ALGORITHM1_SETTINGS,
        ("peak_error_transient", "rms_error_transient"),
        "reproduced if Algorithm 1's transient (peak and RMS, first period, per joint) exceeds "
        "Algorithm 2's, i.e. Algorithm 2 is smaller, paired over seeds",
    ),
    PairClaim(
        8,
        "switching to distributed candidate models makes the adaptation converge faster than "
        "CAC (Theorems 2 and 3, Figs. 3-4 and 6-7)",
        (*_theorem2_settings(), *THEOREM3_SETTINGS),
        ("theta_convergence_time", "gravity_convergence_time"),
        "time until 1/2 ||theta_hat - theta||^2_(Gamma^-1) (all 8 parameters; and theta7, "
        f"theta8 alone) first falls below {CONVERGENCE_FRACTION:.0%} of its value after the "
        "first step, Gamma the "
        "policy's own; an episode that never gets there counts with the episode's length (a "
        "lower bound); paired over seeds",
    ),
    PairClaim(
        9,
        "after a sudden parameter change Algorithm 2 keeps tracking error and parameter error "
        "smaller than CAC and than Algorithm 1",
        _sudden_change_settings(),
        ("rms_error_norm_after_event", "theta_error_after_event"),
        f"over the {EVENT_WINDOW:g} s after the step (to the next reference edge): RMS ||e|| "
        "and mean "
        "1/2 ||theta_hat - theta||^2_(Gamma^-1), Gamma the policy's own; paired over seeds",
    ),
)


def evaluate_claims(metrics: Metrics) -> list[ClaimResult]:
    """All nine claims against ``metrics`` (scenarios not run give ``not evaluated``)."""
    return [check(metrics) for check in CLAIM_CHECKS]
