"""Experiments as files: a study is a YAML list of scenarios, read into :class:`Scenario` objects.

    scenarios:
      - name: payload_30g
        description: +30 g at 8 s, four plants
        reset_options: {payload_schedule: [[8.0, 0.03]]}
        duration: 16.0
        n_seeds: 4
        event_time: 8.0
        runs:
          - {label: cac, policy: cac}
          - {label: mm_instant forgetting=1/s, policy: mm_instant, overrides: {forgetting: 1.0}}

A run names its policy by exactly one of ``policy`` (a built-in name or a learned agent, as
``--policy``), ``factory: module:callable`` or ``sb3: ALGO:PATH`` (resolved by
:mod:`~phantom_mmac.evaluate.policy_sources`, as ``--policy`` resolves them). Every key, its
type, default and meaning: :mod:`phantom_mmac.schemas.study` (``phantom-mmac schema study``)
and docs/studies.md. The file is parsed with ``yaml.safe_load`` (no code runs).
:func:`load_study` checks everything before anything runs — the file against the schema, then
the env (built once per scenario, reset once per run with that run's options), each fixed
policy (built once with its overrides) and that names and labels are unique — and reports the
first problem as a :class:`StudyError`, one line naming the file and the path of the bad key::

    s.yaml: scenarios[0].runs[2].overrides.gamma: gamma must be positive definite, ...

:func:`scenario_dict` is the inverse, a scenario as its study mapping, and :func:`dump_study`
its YAML text. The built-in scenarios ship as files (:data:`BUILTIN_FILES`) in
``examples/studies/``; ``python -m phantom_mmac.evaluate.study examples/studies`` writes them.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from phantom_mmac._io import atomic_write, jsonable, read_yaml
from phantom_mmac._validate import real_scalar
from phantom_mmac.evaluate.policy_sources import (
    BUILT_IN,
    IMPORTED,
    LEARNED,
    SB3,
    SB3_PREFIX,
    PolicySource,
    PolicySpecError,
    checked_policy,
    resolve,
)
from phantom_mmac.evaluate.scenarios import (
    LEARNED_SCENARIOS,
    SCENARIO_GROUPS,
    SCENARIOS,
    PolicyRun,
    Scenario,
)
from phantom_mmac.policies.registry import ACCEPTED_OVERRIDES, make_policy
from phantom_mmac.schemas.errors import BAD_VALUE, Loc, culprit, line, validated
from phantom_mmac.schemas.study import POLICY_KEYS, Run, ScenarioEntry, StudyFile

#: the keys of a scenario (Scenario's fields, in the order the files are written in)
SCENARIO_KEYS: tuple[str, ...] = tuple(ScenarioEntry.model_fields)
#: stem of each file of examples/studies -> the built-in scenarios it holds: one file per
#: scenario, a group (conditions_map) in one file
BUILTIN_FILES: dict[str, tuple[str, ...]] = {}
for _name in SCENARIOS:
    _group = next((g for g, members in SCENARIO_GROUPS.items() if _name in members), None)
    if _group is None:
        BUILTIN_FILES[_name] = (_name,)
    else:
        BUILTIN_FILES.setdefault(_group, SCENARIO_GROUPS[_group])


class StudyError(ValueError):
    """A study that cannot be run: one line naming the file and the bad key's path."""


class _Refused(Exception):
    """A check beyond the schema refused the value at ``loc`` (the file is named by
    :func:`parse_study`)."""

    def __init__(self, loc: Loc, message: str) -> None:
        super().__init__(message)
        self.loc, self.message = loc, message


def _under(loc: Loc, key: str | None) -> Loc:
    """The path of ``key`` in the mapping at ``loc`` (``loc`` itself if no key is to blame)."""
    return loc if key is None else (*loc, key)


# --------------------------------------------------------------------------------------------
# Beyond the schema: the policies resolve, the env and the controllers check their arguments.
# --------------------------------------------------------------------------------------------
def _default_label(source: PolicySource) -> str:
    """What ``--policy`` calls the run of ``source``."""
    if source.kind == BUILT_IN:
        return source.target
    if source.kind == LEARNED:
        from phantom_mmac.train.agents import agent_label

        return agent_label(*source.target)
    return source.spec


def _run(at: Loc, entry: Run) -> PolicyRun:
    """One run, its policy resolved (a model path that is there) but not built: ``policy`` as
    ``--policy`` takes it, ``factory`` as ``module:callable``, ``sb3`` as ``sb3:ALGO:PATH``."""
    (key,) = (k for k in POLICY_KEYS if k in entry.model_fields_set)  # the schema: just one
    value = getattr(entry, key)
    spec = f"{SB3_PREFIX}:{value}" if key == "sb3" else value
    try:
        source = resolve(spec)
    except PolicySpecError as err:
        raise _Refused((*at, key), err.cause) from None
    if key == "factory" and source.kind != IMPORTED:  # e.g. a learned agent: policy's
        raise _Refused(
            (*at, key),
            f"expected module:callable (a policy object or a zero-argument factory), got "
            f"{value!r}; a built-in name or learned agent goes under policy",
        )
    if entry.overrides and source.kind != BUILT_IN:
        taker = "a learned agent" if key == "policy" else f"a {key} policy"
        raise _Refused((*at, "overrides"), f"{taker} takes no overrides")
    run = source.run(entry.label or _default_label(source))
    # overrides as written: no default added (--policy computed_torque adds the nominal θ)
    return dataclasses.replace(run, overrides=entry.overrides, env_options=entry.env_options)


def _make_env(sc: Scenario, env_kwargs: Mapping[str, Any]) -> Any:
    """The env of ``sc`` with ``env_kwargs`` as the runner makes it (one env per seed)."""
    return gym.make_vec(
        sc.env_id,
        num_envs=1,
        vectorization_mode="vector_entry_point",
        autoreset_mode="next_step",
        duration=sc.duration,
        **dict(env_kwargs),
    )


def _built_env(at: Loc, sc: Scenario) -> Any:
    """The scenario's env as the runner builds it; its errors at the key they are about."""
    try:
        env = _make_env(sc, sc.env_kwargs)
    except BAD_VALUE as err:
        if not sc.env_kwargs:  # the env was given only its duration
            raise _Refused((*at, "duration"), str(err)) from None
        key = culprit(sc.env_kwargs, lambda one: _make_env(sc, one).close())
        raise _Refused(_under((*at, "env_kwargs"), key), str(err)) from None
    try:
        # the period as the policies check it (the plant lets dt: true through as 1 s)
        dt = real_scalar("dt", env.dt, positive=True)
    except ValueError as err:
        env.close()
        raise _Refused((*at, "env_kwargs", "dt"), str(err)) from None
    if sc.duration < dt:
        env.close()
        raise _Refused((*at, "duration"), f"must be >= one control period {dt:g} s")
    return env


def _check_options(at: Loc, j: int, sc: Scenario, env: Any) -> None:
    """Reset ``env`` with run ``j``'s options (the scenario's, the run's on top) on the
    scenario's first seed; an error at the option's key, in the run or the scenario."""
    run = sc.runs[j]
    options = {**sc.reset_options, **run.env_options}
    try:
        env.reset(seed=[sc.seed_base], options=options or None)
    except BAD_VALUE as err:
        key = culprit(options, lambda one: env.reset(seed=[sc.seed_base], options=one))
        in_run = key in run.env_options if key is not None else bool(run.env_options)
        where = (*at, "runs", j, "env_options") if in_run else (*at, "reset_options")
        raise _Refused(_under(where, key), str(err)) from None


def _check_policy(at: Loc, run: PolicyRun, sc: Scenario, dt: float) -> None:
    """Build the policy of ``run`` once: a fixed one with its overrides, a ``factory`` or
    ``sb3`` one checked against the scenario's env too (learned agents: evaluate checks their
    files)."""
    if isinstance(run.factory, PolicySource):
        key = "sb3" if run.factory.kind == SB3 else "factory"
        try:
            checked_policy(run.factory, sc.env_id, sc.env_kwargs)
        except PolicySpecError as err:
            raise _Refused((*at, key), err.cause) from None
        return
    if run.model_path is not None:
        return
    accepted = ACCEPTED_OVERRIDES[run.policy]
    unknown = [k for k in run.overrides if k not in accepted]
    if unknown:
        raise _Refused(
            (*at, "overrides", unknown[0]),
            f"unknown override for policy {run.policy!r}; accepted: {', '.join(sorted(accepted))}",
        )
    try:
        make_policy(run.policy, dt=dt, **dict(run.overrides))
    except BAD_VALUE as err:
        key = culprit(run.overrides, lambda one: make_policy(run.policy, dt=dt, **one))
        raise _Refused(_under((*at, "overrides"), key), str(err)) from None


def _scenario(at: Loc, entry: ScenarioEntry) -> Scenario:
    runs = tuple(_run((*at, "runs", j), r) for j, r in enumerate(entry.runs))
    labels = [r.label for r in runs]
    for j, label in enumerate(labels):
        if label in labels[:j]:
            first = labels.index(label)
            raise _Refused((*at, "runs", j, "label"), f"{label!r} is also runs[{first}]'s label")
    sc = Scenario(runs=runs, **entry.model_dump(exclude={"runs"}))
    # a huge value (1e308) overflows inside the checks: their error says what is wrong, and
    # NumPy's warnings would break the one-line report
    with np.errstate(all="ignore"):
        env = _built_env(at, sc)
        try:
            for j, run in enumerate(runs):  # in the file's order: options, then the policy
                _check_options(at, j, sc, env)
                _check_policy((*at, "runs", j), run, sc, env.dt)
        finally:
            env.close()
    return sc


def parse_study(data: Any, source: str | Path = "the study") -> list[Scenario]:
    """The scenarios of a study mapping (what ``yaml.safe_load`` gives of file ``source``),
    checked: StudyError at the first bad key, ``SOURCE: KEY.PATH: ...``."""
    study = validated(StudyFile, data, source, StudyError)
    out: list[Scenario] = []
    try:
        for i, entry in enumerate(study.scenarios):
            sc = _scenario(("scenarios", i), entry)
            if sc.name in {s.name for s in out}:
                first = next(k for k, s in enumerate(out) if s.name == sc.name)
                message = f"{sc.name!r} is also scenarios[{first}]'s"
                raise _Refused(("scenarios", i, "name"), message)
            out.append(sc)
    except _Refused as refused:
        raise StudyError(line(source, refused.loc, refused.message)) from None
    return out


def load_study(path: str | Path) -> list[Scenario]:
    """The scenarios of the study file ``path``, every key and value checked (module docstring).

    Raises :class:`StudyError` (one line: the file, the key's path, the problem) for a missing
    or unreadable file, invalid YAML, an unknown key, a bad value, an unknown policy or env."""
    try:
        data = read_yaml(path, what="study")
    except ValueError as err:
        raise StudyError(str(err)) from None
    return parse_study(data, path)


def select(
    scenarios: Sequence[Scenario], names: Sequence[str] | None, path: str | Path
) -> list[Scenario]:
    """The scenarios of a study named by ``names`` (``--scenario``), in that order, each once;
    all of them if ``names`` is None. StudyError for a name the study does not have."""
    if names is None:
        return list(scenarios)
    by_name = {sc.name: sc for sc in scenarios}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise StudyError(
            f"--scenario {unknown[0]}: not in study {path}; its scenarios: {', '.join(by_name)}"
        )
    return [by_name[n] for n in dict.fromkeys(names)]


# --------------------------------------------------------------------------------------------
# The inverse: scenarios as study files.
# --------------------------------------------------------------------------------------------
def _policy_entry(run: PolicyRun) -> tuple[str, str]:
    """(key, value) naming the policy of ``run`` in a study; ValueError for a run no study
    names (a learned agent or plug-in with overrides, a policy object or entry point)."""
    if run.factory is None and (run.model_path is None or not run.overrides):
        return "policy", run.policy if run.model_path is None else f"{run.policy}:{run.model_path}"
    if isinstance(run.factory, PolicySource) and not run.overrides:
        if run.factory.kind == IMPORTED:
            return "factory", run.factory.spec
        if run.factory.kind == SB3:
            return "sb3", run.factory.spec.split(":", 1)[1]
    raise ValueError(f"run {run.label!r}: its policy with these overrides has no study form")


def run_dict(run: PolicyRun) -> dict[str, Any]:
    """``run`` as its study mapping (empty overrides and options left out); ValueError for a
    run no study names (:func:`_policy_entry`)."""
    key, value = _policy_entry(run)
    out: dict[str, Any] = {"label": run.label, key: value}
    for key in ("overrides", "env_options"):
        if getattr(run, key):
            out[key] = jsonable(getattr(run, key))
    return out


def scenario_dict(sc: Scenario) -> dict[str, Any]:
    """``sc`` as its study mapping: every scenario key in :data:`SCENARIO_KEYS` order (empty
    env_kwargs and reset_options left out), plain YAML values (lists for tuples).
    ``parse_study({"scenarios": [scenario_dict(sc)]})`` gives ``sc`` back for scenarios whose
    options are numbers, strings, booleans, None, lists, tuples and mappings of them."""
    out: dict[str, Any] = {}
    for key in SCENARIO_KEYS[:-1]:
        value = getattr(sc, key)
        if key in ("env_kwargs", "reset_options"):
            if not value:
                continue
            value = jsonable(value)
        out[key] = value
    out["runs"] = [run_dict(r) for r in sc.runs]
    return out


def dump_study(scenarios: Sequence[Scenario], header: str = "") -> str:
    """The YAML text of a study of ``scenarios``, ``header`` as comment lines on top."""
    body = yaml.safe_dump(
        {"scenarios": [scenario_dict(sc) for sc in scenarios]},
        sort_keys=False,
        default_flow_style=None,  # lists and mappings of scalars on one line
        allow_unicode=True,
        width=96,
    )
    comments = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    return comments + ("\n" if comments else "") + body


def builtin_header(stem: str) -> str:
    """The comment on top of the shipped file ``examples/studies/<stem>.yaml``."""
    names = BUILTIN_FILES[stem]
    what = f"scenario {names[0]}" if len(names) == 1 else f"scenarios {', '.join(names)}"
    lines = [
        f"The built-in {what} (phantom_mmac/evaluate/scenarios.py) as a study.",
        f"    phantom-mmac evaluate --study examples/studies/{stem}.yaml",
        f"plays what `phantom-mmac evaluate --scenario {stem}` plays.",
    ]
    if set(names) & set(LEARNED_SCENARIOS):
        lines[-1] = lines[-1][:-1] + " less the shipped agents"
        lines.append("(--scenario adds them to the built-in one when the rl extra is installed).")
    return "\n".join(
        [
            *lines,
            "Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit",
            "by hand (tests/test_study.py checks that it reads as the built-in definition).",
            "Every key, its type and default: docs/studies.md.",
        ]
    )


def write_builtin_studies(folder: str | Path) -> list[Path]:
    """Write every file of :data:`BUILTIN_FILES` into ``folder``; returns their paths."""
    written = []
    for stem, names in BUILTIN_FILES.items():
        path = Path(folder) / f"{stem}.yaml"
        text = dump_study([SCENARIOS[n] for n in names], builtin_header(stem))
        atomic_write(path, text, mode=0o644)
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m phantom_mmac.evaluate.study FOLDER``: write the built-in studies."""
    parser = argparse.ArgumentParser(
        prog="python -m phantom_mmac.evaluate.study",
        description="Write the built-in scenarios as study files (examples/studies/).",
    )
    parser.add_argument("folder", type=Path, help="where to write them (examples/studies)")
    args = parser.parse_args(argv)
    for path in write_builtin_studies(args.folder):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
