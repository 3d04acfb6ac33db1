"""The benchmark track ``phantom-track-v1``: a named, versioned set of scenarios and held-out
seeds on which any policy is compared with a reference (CAC by default), seed by seed.

The four scenarios (docs/benchmark_track.md), each one reference period (8 s) long:

- ``track_nominal``: the paper's state-feedback experiment, nominal plant, the start drawn
  about the reference (σ = ``INITIAL_STATE_NOISE`` rad per joint) so that the seeds differ;
- ``track_payload_step``: the same with a tip payload of +``PAYLOAD_KG`` kg at
  ``PAYLOAD_TIME`` s (a reference edge);
- ``track_randomized``: plants drawn as ``PhantomTrackingRandomized-v1`` draws them, without
  its random payload step (the step has its own scenario);
- ``track_sensor``: nominal plant, Gaussian encoder noise of ``ENCODER_NOISE`` counts and an
  actuation delay of ``DELAY_STEPS`` control step.

Scenario k plays seeds ``TRACK_SEED_BASE + k · SEED_BLOCK …``: a block of its own, disjoint
from every seed anything in this package is tuned or trained on (the paper's scenarios 0 …,
the held-out randomized plants 10000 …, the conditions map 20000 …, training 0 … n_envs and
its evaluation 1e6 …). Whatever changes these numbers (a scenario, a seed, the duration)
changes ``TRACK``'s version.

:func:`run_track` plays policies on it with :func:`~phantom_mmac.evaluate.comparison.compare`
and compares each with the reference by
:func:`~phantom_mmac.evaluate.statistics.compare_paired` on ``METRIC``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from phantom_mmac.evaluate.comparison import Comparison, compare
from phantom_mmac.evaluate.metrics import aggregate
from phantom_mmac.evaluate.scenarios import Scenario
from phantom_mmac.evaluate.statistics import DEFAULT_RESAMPLES, PairedComparison

TRACK = "phantom-track-v1"
# seeds 50000 …: above every block the package tunes or trains on (module docstring)
TRACK_SEED_BASE = 50_000
SEED_BLOCK = 1_000  # seeds per scenario block: at most this many per scenario
# per scenario: the exact signed-rank test of 20 seeds can reach p = 2/2**20 ≈ 1.9e-6 (of 4
# seeds never below 0.125)
DEFAULT_SEEDS = 20
TRACK_DURATION = 8.0  # s: one period of the reference square wave
INITIAL_STATE_NOISE = 0.02  # rad: σ of q(0) about q_des(0); 170 encoder counts on joint 1
PAYLOAD_KG = 0.05  # kg: as the payload_step scenario (joint 2 keeps torque headroom)
PAYLOAD_TIME = 4.0  # s: the square wave's edge in the middle of the episode
ENCODER_NOISE = 2.0  # counts: σ of the Gaussian encoder noise
DELAY_STEPS = 1  # control steps of actuation delay
REFERENCE = "cac"
METRIC = "rms_error_norm"  # RMS of ‖e‖ over the episode [rad]; smaller is better

_START = {"initial_state_noise": INITIAL_STATE_NOISE}

def _track_scenario(k: int, **fields: Any) -> Scenario:
    """Track scenario k: its seed block, the track's duration, no runs of its own."""
    return Scenario(
        runs=(), seed_base=TRACK_SEED_BASE + k * SEED_BLOCK, duration=TRACK_DURATION, **fields
    )


TRACK_SCENARIOS: tuple[Scenario, ...] = (
    _track_scenario(
        0,
        name="track_nominal",
        description=(
            "The paper's state-feedback experiment: nominal plant, filtered square wave on all "
            f"joints, q(0) drawn about q_des(0) with sigma {INITIAL_STATE_NOISE} rad."
        ),
        env_kwargs=_START,
    ),
    _track_scenario(
        1,
        name="track_payload_step",
        description=(
            f"Nominal plant with a tip payload of +{PAYLOAD_KG * 1000:.0f} g at "
            f"t = {PAYLOAD_TIME:g} s (a reference edge), q(0) as track_nominal."
        ),
        env_kwargs=_START,
        reset_options={"payload_schedule": [(PAYLOAD_TIME, PAYLOAD_KG)]},
        event_time=PAYLOAD_TIME,
    ),
    _track_scenario(
        2,
        name="track_randomized",
        description=(
            "Plants drawn as PhantomTrackingRandomized-v1 draws them (masses and inertias "
            "+-20 %, tip mass 35-65 g, payload 0-50 g, friction x0.5-2), without its random "
            "payload step."
        ),
        env_id="PhantomTrackingRandomized-v1",
        reset_options={"payload_schedule": []},
    ),
    _track_scenario(
        3,
        name="track_sensor",
        description=(
            f"Nominal plant, Gaussian encoder noise of {ENCODER_NOISE:g} counts and an "
            f"actuation delay of {DELAY_STEPS} control step (5 ms)."
        ),
        env_kwargs={"encoder_noise": ENCODER_NOISE, "delay": DELAY_STEPS},
    ),
)


@dataclasses.dataclass
class TrackResult:
    """What :func:`run_track` returns: per scenario name the :class:`Comparison` of every
    policy, and per scenario and candidate label its paired comparison with the reference."""

    comparisons: dict[str, Comparison]
    paired: dict[str, dict[str, PairedComparison]]
    reference: str
    seeds: int
    duration: float
    n_resamples: int

    @property
    def labels(self) -> list[str]:
        return next(iter(self.comparisons.values())).labels

    def mean_relative(self, label: str) -> float | None:
        """The mean over the scenarios of ``label``'s mean relative difference of ``METRIC``
        to the reference (a fraction; −0.1: 10 % smaller errors); None for the reference or
        where a scenario has none (every pair non-finite)."""
        if label == self.reference:
            return None
        values = [self.paired[sc][label].mean_relative for sc in self.comparisons]
        if any(v != v for v in values):  # NaN: no finite pair in a scenario
            return None
        return sum(values) / len(values)

    def describe(self) -> dict[str, Any]:
        """Every number as plain data (``None`` where there is none): per scenario its
        configuration, seeds and per policy the means of the metrics, episodes its policy
        ended, and the paired comparison with the reference; the ranking."""
        scenarios = {}
        for name, comparison in self.comparisons.items():
            sc = comparison.scenario
            policies = {}
            for r in comparison.results:
                entry: dict[str, Any] = {
                    "spec": next(x.policy for x in sc.runs if x.label == r.label),
                    "means": {m: aggregate(v)["mean"] for m, v in r.metrics.items()},
                    # what the paired comparison is computed from, seed by seed
                    METRIC: [float(v) for v in r.metrics[METRIC]],
                    "termination_reasons": list(r.termination_reasons),
                    "diverged": int(sum(bool(d) for d in r.metrics["diverged"])),
                    "failure": comparison.failures.get(r.label),
                }
                if r.label != self.reference:
                    entry["vs_reference"] = paired_record(
                        self.paired[name][r.label], self.reference
                    )
                policies[r.label] = entry
            scenarios[name] = {
                "description": sc.description,
                "env_id": sc.env_id,
                "env_kwargs": dict(sc.env_kwargs),
                "reset_options": dict(sc.reset_options),
                "event_time": sc.event_time,
                "seeds": comparison.seeds,
                "policies": policies,
            }
        return {"scenarios": scenarios, "ranking": self.ranking()}

    def ranking(self) -> list[dict[str, Any]]:
        """Policies from the smallest mean relative difference to the reference up (the
        reference at 0, policies without one last): label, that mean, and how many scenarios
        say better / worse / not distinguishable."""
        rows = []
        for label in self.labels:
            verdicts = [self.paired[sc][label].verdict for sc in self.comparisons] if (
                label != self.reference
            ) else []
            rows.append(
                {
                    "policy": label,
                    "mean_relative": 0.0 if label == self.reference else self.mean_relative(label),
                    "better": verdicts.count("better"),
                    "worse": verdicts.count("worse"),
                    "not_distinguishable": verdicts.count("not distinguishable"),
                }
            )
        return sorted(rows, key=lambda r: (r["mean_relative"] is None, r["mean_relative"] or 0.0))


def paired_record(p: PairedComparison, reference: str) -> dict[str, Any]:
    """A paired comparison as plain data, with its sentence (``12.3 % lower than cac's …``)."""
    return {
        "mean_relative": p.mean_relative,
        "ci": list(p.ci),
        "p_value": p.p_value,
        "verdict": p.verdict,
        "n": p.n,
        "n_excluded": p.n_excluded,
        "sentence": p.relative_sentence(reference),
    }


def track_scenarios(duration: float = TRACK_DURATION) -> tuple[Scenario, ...]:
    """The track's scenarios, with episodes of ``duration`` s (a shorter one is for tests
    and trials: its numbers are not the track's)."""
    return tuple(dataclasses.replace(sc, duration=float(duration)) for sc in TRACK_SCENARIOS)


def run_track(
    policies: Mapping[str, Any],
    *,
    seeds: int = DEFAULT_SEEDS,
    duration: float = TRACK_DURATION,
    workers: int = 1,
    reference: str = REFERENCE,
    n_resamples: int = DEFAULT_RESAMPLES,
    quiet: bool = True,
) -> TrackResult:
    """Play ``policies`` (label → policy, as :func:`compare` takes them) on every track
    scenario and compare each with ``reference`` (a label of ``policies``) on ``METRIC``.

    ``seeds`` per scenario, at most ``SEED_BLOCK``; ``duration`` [s] per episode. ValueError
    for a reference that is not among the policies or a seed count out of range; policies
    that do not build are :class:`~phantom_mmac.evaluate.policy_sources.PolicySpecError`
    before any episode (compare's checks)."""
    if reference not in policies:
        raise ValueError(f"reference {reference!r} is not among the policies: {list(policies)}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 2 <= seeds <= SEED_BLOCK:
        raise ValueError(f"seeds must be an integer from 2 to {SEED_BLOCK}, got {seeds!r}")
    comparisons: dict[str, Comparison] = {}
    paired: dict[str, dict[str, PairedComparison]] = {}
    for sc in track_scenarios(duration):
        comparison = compare(policies, sc, seeds=seeds, workers=workers, quiet=quiet)
        comparisons[sc.name] = comparison
        paired[sc.name] = {
            label: comparison.paired(label, reference, METRIC, n_resamples=n_resamples)
            for label in comparison.labels
            if label != reference
        }
    return TrackResult(comparisons, paired, reference, seeds, float(duration), n_resamples)
