"""The ``--policy`` values of the commands that play policies (``evaluate``, ``leaderboard``):
``LABEL=SPEC`` or ``SPEC`` (the label is then the spec's usual one), where SPEC is anything
:func:`~phantom_mmac.evaluate.policy_sources.resolve` knows.

A built-in name and a learned agent ``KIND:PATH`` give the runs ``evaluate`` has always
played (:func:`~phantom_mmac.evaluate.scenarios.parse_policies`, with its messages); every
other spec — ``sb3:ALGO:PATH``, an entry point's name, ``module:attr`` — a run whose
``factory`` is the spec's :class:`~phantom_mmac.evaluate.policy_sources.PolicySource`,
built and checked against each scenario's env by :func:`check_plugins` before any episode.
Every problem is a :class:`~phantom_mmac._runtime.CliError` of one line naming the
``--policy`` value and the cause.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Sequence

from phantom_mmac._runtime import CliError
from phantom_mmac.evaluate.comparison import FAILURE_PREFIXES
from phantom_mmac.evaluate.policy_sources import (
    PolicyInfo,
    PolicySource,
    PolicySpecError,
    checked_policy,
    list_policies,
    resolve,
)
from phantom_mmac.evaluate.runner import RunResult
from phantom_mmac.evaluate.scenarios import LEARNED_KINDS, PolicyRun, Scenario, parse_policies
from phantom_mmac.policies.registry import POLICY_NAMES

# a label is what precedes the first "=" when it holds no ":" or "/" (a spec's path may hold "=")
_LABEL = re.compile(r"^([^:/=]+)=(.+)$")


def split_label(value: str) -> tuple[str | None, str]:
    """``(label, spec)`` of a ``--policy`` value: ``LABEL=SPEC`` or ``SPEC`` (label None)."""
    found = _LABEL.match(value)
    if found is None:
        return None, value
    label = found.group(1).strip()
    if not label:
        raise CliError(f"--policy {value}: empty label before '='")
    return label, found.group(2)


def _is_classic(spec: str) -> bool:
    """Whether ``spec`` has the syntax ``evaluate`` has always parsed: a built-in name, a
    learned kind (with or without its path), or a path after a built-in name (refused there
    with its own message)."""
    head = spec.partition(":")[0]
    return spec in POLICY_NAMES or head in LEARNED_KINDS or head in POLICY_NAMES


def policy_run(value: str) -> PolicyRun:
    """The run of one ``--policy`` value; CliError naming it if the spec does not resolve."""
    label, spec = split_label(value)
    if _is_classic(spec):
        try:
            (run,) = parse_policies([spec])
        except CliError as err:
            if label is None:
                raise
            said = f"--policy {spec}"
            raise CliError(f"--policy {value}{str(err).removeprefix(said)}") from None
    else:
        try:
            source = resolve(spec)
        except PolicySpecError as err:
            raise CliError(f"--policy {value}: {err.cause}") from None
        run = source.run(spec)
    return run if label is None else dataclasses.replace(run, label=label)


def policy_runs(values: Sequence[str]) -> list[PolicyRun]:
    """The runs of the ``--policy`` values, in order; a label given twice is an error unless
    the values are the same (``--policy X`` twice runs once)."""
    runs: list[PolicyRun] = []
    seen: dict[str, str] = {}
    for value in values:
        run = policy_run(value)
        if run.label in seen:
            if seen[run.label] != value:
                raise CliError(
                    f"--policy {value}: label {run.label!r} is already taken by --policy "
                    f"{seen[run.label]}; give it another label (LABEL=SPEC)"
                )
            continue
        seen[run.label] = value
        runs.append(run)
    return runs


def is_plugin(run: PolicyRun) -> bool:
    """Whether ``run`` plays a policy from anywhere (a source built by its factory)."""
    return isinstance(run.factory, PolicySource)


def check_plugins(scenarios: Iterable[Scenario], values: dict[str, str]) -> None:
    """Build every plug-in run of ``scenarios`` once per env and check it
    (:func:`~phantom_mmac.evaluate.policy_sources.checked_policy`): CliError naming the
    ``--policy`` value (``values``: label → the value given) and the cause, before any
    episode."""
    checked: set[tuple] = set()
    for sc in scenarios:
        for run in sc.runs:
            if not is_plugin(run):
                continue
            key = (run.factory.spec, sc.env_id, tuple(sorted(sc.env_kwargs.items())))
            if key in checked:
                continue
            try:
                checked_policy(run.factory, sc.env_id, sc.env_kwargs)
            except PolicySpecError as err:
                value = values.get(run.label, run.factory.spec)
                raise CliError(f"--policy {value}: {err.cause}") from None
            checked.add(key)


def stateful_text(info: PolicyInfo) -> str:
    if info.stateful is None:
        return "state unknown"
    return "stateful" if info.stateful else "stateless"


def listing(infos: Sequence[PolicyInfo] | None = None) -> str:
    """The text of ``--list-policies``: one line per policy name or spec form,
    ``NAME  description  [origin; stateful|stateless|state unknown]``."""
    infos = list_policies() if infos is None else infos
    width = max(len(i.name) for i in infos)
    return "\n".join(
        f"{i.name:<{width}}  {i.description}  [{i.origin}; {stateful_text(i)}]" for i in infos
    )


def failure_lines(results: Sequence[RunResult]) -> list[str]:
    """One line per run some of whose episodes its policy ended (an exception, a non-finite
    torque): the run's label, how many episodes, the first reason."""
    lines = []
    for r in results:
        ended = [t for t in r.termination_reasons if t.startswith(FAILURE_PREFIXES)]
        if ended:
            lines.append(
                f"run {r.label!r} of {r.scenario}: its policy ended {len(ended)} of "
                f"{len(r.seeds)} episodes: {ended[0]}"
            )
    return lines
