"""``compare(policies, scenario=..., seeds=..., workers=..., out=None)``: the Python face of
``phantom-mmac evaluate`` — policies played on identical episodes, their metrics per episode,
the summary table, the paper's claims they judge, and the paired statistics of any two.

Runs are played as ``evaluate`` plays them (:func:`~phantom_mmac.evaluate.orchestrate.run_all`,
:mod:`~phantom_mmac.evaluate.runner`); with ``out`` the run folder is written as ``evaluate``
writes it (:func:`~phantom_mmac.evaluate.report.write_run_folder`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from phantom_mmac.evaluate.claims import NOT_EVALUATED, ClaimResult, evaluate_claims
from phantom_mmac.evaluate.metrics import METRICS, aggregate
from phantom_mmac.evaluate.policy_sources import PolicySource, as_source, checked_policy
from phantom_mmac.evaluate.runner import POLICY_ERROR, RunResult
from phantom_mmac.evaluate.scenarios import SCENARIOS, Scenario
from phantom_mmac.evaluate.statistics import PairedComparison, compare_paired

DEFAULT_SCENARIO = "randomized"  # held-out randomized plants: a distribution, paired by seed
FAILURE_PREFIXES = (POLICY_ERROR, "controller_non_finite")


@dataclasses.dataclass
class Comparison:
    """What :func:`compare` returns.

    ``scenario`` the scenario as played (its runs: one per policy, in the order given);
    ``seeds`` the episodes' seeds, the same for every policy; ``results`` the runner's results
    in that order (per-episode metrics as NumPy arrays ``(n,)`` or ``(n, 3)``, traces);
    ``claims`` the paper's claims these runs judge (none unless the labels are the paper's run
    names, e.g. ``cac`` and ``mm_instant``); ``run_folder`` where the files were written
    (None without ``out``)."""

    scenario: Scenario
    seeds: list[int]
    results: list[RunResult]
    claims: list[ClaimResult]
    run_folder: Path | None = None

    @property
    def labels(self) -> list[str]:
        """The policies' labels, in the order they were compared."""
        return [r.label for r in self.results]

    def result(self, label: str) -> RunResult:
        """The per-episode results of the policy ``label``; ``KeyError`` naming the labels
        compared if there is none."""
        for r in self.results:
            if r.label == label:
                return r
        raise KeyError(f"no policy {label!r}; compared: {self.labels}")

    @property
    def episodes(self) -> list[dict[str, Any]]:
        """One plain dict per (policy, episode), policies in order, then seeds: ``policy``,
        ``seed``, ``termination_reason`` ("" when the episode ran to its end) and every metric
        of ``metrics.METRICS`` (units there) as a float, or a list of 3 for per-joint metrics
        (NaN where a metric does not apply)."""
        rows = []
        for r in self.results:
            for i, seed in enumerate(r.seeds):
                row: dict[str, Any] = {
                    "policy": r.label,
                    "seed": seed,
                    "termination_reason": r.termination_reasons[i],
                }
                for name in METRICS:
                    row[name] = np.asarray(r.metrics[name][i], dtype=float).tolist()
                rows.append(row)
        return rows

    @property
    def summary(self) -> dict[str, dict[str, Any]]:
        """Per policy, the mean over its episodes of every metric (of the finite values; None
        where there is none; per-joint metrics a list of 3): the numbers of :attr:`table`,
        and more."""
        return {
            r.label: {name: aggregate(v)["mean"] for name, v in r.metrics.items()}
            for r in self.results
        }

    @property
    def table(self) -> str:
        """The scenario's Markdown table of report.md, as ``evaluate --verbose`` prints it
        (means over episodes)."""
        from phantom_mmac.evaluate.report import scenario_table

        return scenario_table(self.results)

    @property
    def failures(self) -> dict[str, str]:
        """Policies some of whose episodes their policy ended (an exception: ``policy_error:
        …``; a non-finite torque: ``controller_non_finite``): the first such reason."""
        out = {}
        for r in self.results:
            reason = next((t for t in r.termination_reasons if t.startswith(FAILURE_PREFIXES)), "")
            if reason:
                out[r.label] = reason
        return out

    def paired(
        self,
        candidate: str,
        reference: str,
        metric: str = "rms_error_norm",
        *,
        smaller_is_better: bool = True,
        **options: Any,
    ) -> PairedComparison:
        """``candidate`` against ``reference`` on ``metric``, seed by seed
        (:func:`~phantom_mmac.evaluate.statistics.compare_paired`, ``options`` passed on: e.g.
        ``n_resamples``, ``seed``); a per-joint metric by its worst joint, as the claims
        compare them. ``.sentence(reference)`` says it in words."""
        if metric not in METRICS:
            raise KeyError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")

        def per_seed(label: str) -> np.ndarray:
            v = np.asarray(self.result(label).metrics[metric], dtype=float)
            return v.max(axis=-1) if v.ndim == 2 else v

        return compare_paired(
            per_seed(candidate),
            per_seed(reference),
            smaller_is_better=smaller_is_better,
            **options,
        )


def _scenario(scenario: str | Scenario, duration: float | None) -> Scenario:
    if isinstance(scenario, str):
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}; known: {', '.join(SCENARIOS)}")
        scenario = SCENARIOS[scenario]
    if duration is not None:
        if not duration > 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        scenario = dataclasses.replace(scenario, duration=float(duration))
    return scenario


def _sources(policies: Mapping[str, Any], sc: Scenario) -> dict[str, PolicySource]:
    """Every policy as a source, each built and checked once (PolicySpecError otherwise)."""
    if not policies:
        raise ValueError("policies is empty: give at least one label -> policy")
    sources = {}
    for label, policy in policies.items():
        if not isinstance(label, str) or not label:
            raise ValueError(f"policy labels must be non-empty strings, got {label!r}")
        source = as_source(policy, label if not isinstance(policy, str) else "")
        checked_policy(source, sc.env_id, sc.env_kwargs)
        sources[label] = source
    return sources


def _claim_the_folder(out: str | Path) -> Path:
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        raise FileExistsError(f"out folder {folder} is not empty: a run folder is written whole")
    return folder


def compare(
    policies: Mapping[str, Any],
    scenario: str | Scenario = DEFAULT_SCENARIO,
    seeds: int | None = None,
    workers: int = 1,
    out: str | Path | None = None,
    *,
    duration: float | None = None,
    quiet: bool = True,
) -> Comparison:
    """Play ``policies`` on identical episodes of ``scenario`` and compare them.

    Args:
        policies: label → policy, in the order of the results. A policy is a spec string
            (:mod:`~phantom_mmac.evaluate.policy_sources`: a built-in name such as ``"cac"``,
            ``"residual:PATH"``, ``"switching:PATH"``, ``"zoo:FOLDER"``, ``"sb3:ALGO:PATH"``,
            an entry point's name, ``"module:attr"``), an object with SB3's ``predict(obs,
            state, episode_start, deterministic)`` (``obs (n, 12)`` → torques ``(n, 3)`` N·m,
            see docs/policy_contract.md), or a zero-argument factory returning one.
        scenario: a name of ``scenarios.SCENARIOS`` or a :class:`Scenario`; its own runs are
            replaced by ``policies``, its plants, options and seeds kept.
        seeds: episodes per policy (seeds ``seed_base … seed_base + seeds − 1``); default the
            scenario's own number.
        workers: processes that play the episodes. Specs and picklable factories (functions
            and classes of importable modules) run there, rebuilt in each worker; a live
            policy object, a lambda or a closure plays in this process (a live object's
            state stays with the caller), after the others.
        out: a folder to write the run folder into (config.json, summary.json, summary.csv,
            report.md, traces, figures, as ``phantom-mmac evaluate``); created if missing,
            refused (FileExistsError) if not empty.
        duration: episode length [s]; default the scenario's (24 s).
        quiet: no progress bar.

    Every policy is built once and checked before any episode: a spec that does not
    resolve, a module that does not import, a factory that raises or returns no
    ``predict``, an SB3 model whose spaces are not the env's raise
    :class:`~phantom_mmac.evaluate.policy_sources.PolicySpecError` (a ValueError). A policy
    that fails during the episodes — raises, returns torques of the wrong shape or
    non-finite ones — ends only its own episodes, with the reason in their termination
    reasons (:attr:`Comparison.failures`); the other policies' results are kept.
    """
    from phantom_mmac.evaluate.orchestrate import run_all

    sc = _scenario(scenario, duration)
    if seeds is not None and (int(seeds) != seeds or seeds < 1):
        raise ValueError(f"seeds must be a positive integer, got {seeds!r}")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    sources = _sources(policies, sc)
    folder = _claim_the_folder(out) if out is not None else None
    runs = {label: s.run(label) for label, s in sources.items()}
    pooled = tuple(runs[k] for k, s in sources.items() if s.picklable)
    here = tuple(runs[k] for k, s in sources.items() if not s.picklable)
    started = _dt.datetime.now(_dt.timezone.utc)
    results: list[RunResult] = []
    for group, n_workers in ((pooled, workers), (here, 1)):
        if group:
            results += run_all([sc.with_runs(group)], seeds, n_workers, quiet)
    order = list(runs)
    results.sort(key=lambda r: order.index(r.label))
    played = sc.with_runs(tuple(runs.values()))
    every_claim = evaluate_claims({played.name: {r.label: r.metrics for r in results}})
    comparison = Comparison(
        scenario=played,
        seeds=played.seeds(seeds),
        results=results,
        claims=[c for c in every_claim if c.verdict != NOT_EVALUATED],
        run_folder=folder,
    )
    if folder is not None:
        _write(folder, comparison, every_claim, workers, started)
    return comparison


def _write(
    folder: Path,
    comparison: Comparison,
    claims: Sequence[ClaimResult],
    workers: int,
    started: _dt.datetime,
) -> None:
    from phantom_mmac.evaluate.report import write_run_folder

    sc = comparison.scenario
    config = {
        "command": f"phantom_mmac.evaluate.compare({', '.join(map(repr, comparison.labels))})",
        "started_utc": started.isoformat(timespec="seconds"),
        "scenarios": [sc.describe()],
        "seeds": {sc.name: comparison.seeds},
        "workers": workers,
        "complete": True,
    }
    header = (
        f"Made by `{config['command']}` on {started:%Y-%m-%d %H:%M} UTC. Numbers are means "
        "over the episodes of each run; every run plays the same seeds."
    )
    write_run_folder(folder, [sc], comparison.results, list(claims), config, header)
