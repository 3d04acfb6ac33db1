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

A run names its policy by ``policy`` (a built-in name or a learned agent, as ``--policy``),
``factory: module:callable`` or ``sb3: ALGO:PATH`` (resolved by
:mod:`~phantom_mmac.evaluate.policy_sources`, as ``--policy`` resolves them). Every key, its
type, default and meaning: docs/studies.md. The file is parsed with
``yaml.safe_load`` (no code runs). :func:`load_study` checks everything before anything runs —
the keys, each value, the env (built once per scenario, reset once per run with that run's
options) and each fixed policy (built once with its overrides) — and reports the first problem
as a :class:`StudyError`, one line naming the file and the path of the bad key::

    study s.yaml: scenarios[0].runs[2].overrides.gamma: must be positive definite, ...

:func:`scenario_dict` is the inverse, a scenario as its study mapping, and :func:`dump_study`
its YAML text. The built-in scenarios ship as files (:data:`BUILTIN_FILES`) in
``examples/studies/``; ``python -m phantom_mmac.evaluate.study examples/studies`` writes them.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac._io import atomic_write, jsonable, read_yaml
from phantom_mmac._runtime import CliError
from phantom_mmac._validate import integer, real_scalar
from phantom_mmac.envs.episode import RESET_OPTION_KEYS
from phantom_mmac.evaluate.policy_sources import (
    IMPORTED,
    SB3,
    SB3_PREFIX,
    PolicySource,
    PolicySpecError,
    checked_policy,
    resolve,
)
from phantom_mmac.evaluate.scenarios import (
    LEARNED_SCENARIOS,
    MAX_SEEDS,
    SCENARIO_GROUPS,
    SCENARIOS,
    PolicyRun,
    Scenario,
    parse_policies,
)
from phantom_mmac.policies.registry import ACCEPTED_OVERRIDES, make_policy

#: a scenario's name is part of file names in the run folder (traces/<name>__<label>.npz)
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
#: env arguments evaluate sets itself: one env per seed, played once to the scenario's duration
#: (max_episode_steps too: the scenario's duration is the episode length)
RUNNER_ENV_ARGS = (
    "duration",
    "max_episode_steps",
    "num_envs",
    "vectorization_mode",
    "autoreset_mode",
)
_SCENARIO_DEFAULTS = {
    f.name: f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    for f in dataclasses.fields(Scenario)
    if f.name not in ("name", "runs")
}
_SCENARIO_DEFAULTS["description"] = ""
#: the keys of a scenario (Scenario's fields, in the order the files are written in) and of a run
SCENARIO_KEYS: tuple[str, ...] = (
    "name",
    "description",
    "env_id",
    "env_kwargs",
    "reset_options",
    "duration",
    "n_seeds",
    "seed_base",
    "period",
    "event_time",
    "keep_traces",
    "runs",
)
#: a run names its policy by exactly one of these: a built-in name or learned agent as
#: ``--policy`` takes it, ``module:callable`` (a policy object or a zero-argument factory), or
#: a plain Stable-Baselines3 zip ``ALGO:PATH``
POLICY_KEYS: tuple[str, ...] = ("policy", "factory", "sb3")
RUN_KEYS: tuple[str, ...] = ("label", *POLICY_KEYS, "overrides", "env_options")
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


class _AtKey(StudyError):
    """A problem at ``path`` inside the study (prefixed with the file by :func:`load_study`)."""

    def __init__(self, path: str, message: str) -> None:
        # one line: a check's message may hold an array's multi-line repr
        super().__init__(f"{path}: {' '.join(message.split())}")


# What the env's and the policies' own checks raise for a bad value: ValueError (TypeError for
# an unknown argument); a huge number can overflow while they compute (ε = 1e308), and the
# env's constructor lets a few wrong types through to an AttributeError (parameters: 1).
_BAD_VALUE = (TypeError, ValueError, ArithmeticError, AttributeError)


def _phantom_env_ids() -> tuple[str, ...]:
    """The registered ids the runner can play (its native vector env)."""
    vector = "phantom_mmac.envs.vector:PhantomTrackingVectorEnv"
    return tuple(i for i, spec in gym.registry.items() if spec.vector_entry_point == vector)


# --------------------------------------------------------------------------------------------
# Messages of the package's own checks, re-addressed to the study's key paths.
# --------------------------------------------------------------------------------------------
_RESET_OPTION = re.compile(r"reset option '([^']+)'[: ]\s*(.*)", re.DOTALL)
_UNEXPECTED = re.compile(r".*got an unexpected keyword argument '([^']+)'; (.*)", re.DOTALL)


def _split(message: str, keys: Sequence[str]) -> tuple[str | None, str]:
    """(the key of ``keys`` a check's ``message`` is about, the rest of the message), or
    (None, message). The package's checks word them "KEY must ...", "reset option 'KEY' ..."
    (with sub-keys as 'parameters.m_a'), "['KEY'] apply only to ..." or, for an unknown
    argument, as Python does."""
    match = _RESET_OPTION.match(message)
    if match and match[1].split(".")[0] in keys:
        return match[1], match[2]
    match = _UNEXPECTED.match(message)
    if match and match[1] in keys:
        return match[1], f"unknown key; {match[2]}"
    for key in sorted(keys, key=len, reverse=True):
        for lead in (f"{key} ", f"[{key!r}] "):  # "['epsilon'] apply only to ..."
            if message.startswith(lead):
                return key, message[len(lead) :]
    return None, message


def _checked(
    path: str, key: str, check: Callable[..., Any], value: Any, *args: Any, **kwargs: Any
) -> Any:
    """``check(key, value, *args, **kwargs)`` (a :mod:`phantom_mmac._validate` check), its
    error at ``path.key``."""
    try:
        return check(key, value, *args, **kwargs)
    except ValueError as err:
        raise _AtKey(f"{path}.{key}", _split(str(err), [key])[1]) from None


# --------------------------------------------------------------------------------------------
# Structure: keys and plain values.
# --------------------------------------------------------------------------------------------
def _mapping(path: str, value: Any, accepted: Sequence[str] | None = None) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise _AtKey(path, f"must be a mapping, got {type(value).__name__} {value!r}")
    for key in value:
        if not isinstance(key, str):
            raise _AtKey(f"{path}.{key}", "keys must be strings")
        if accepted is not None and key not in accepted:
            raise _AtKey(f"{path}.{key}", f"unknown key; accepted: {', '.join(accepted)}")
    return dict(value)


def _string(path: str, value: Any, pattern: re.Pattern[str] | None = None) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _AtKey(path, f"must be a non-empty string, got {value!r}")
    if pattern is not None and not pattern.fullmatch(value):
        raise _AtKey(path, f"must match {pattern.pattern} (it names files), got {value!r}")
    return value


def _optional(check: Callable[..., Any]) -> Callable[..., Any]:
    """``check`` that lets None (YAML null) through."""
    return lambda key, value, *args: None if value is None else check(key, value, *args)


def _scenario_fields(path: str, raw: Mapping[str, Any]) -> dict[str, Any]:
    """The plain scenario fields of ``raw`` (all but runs), checked, defaults filled in."""
    out = {**_SCENARIO_DEFAULTS, **{k: v for k, v in raw.items() if k != "runs"}}
    out["name"] = _string(f"{path}.name", raw.get("name"), NAME_PATTERN)
    description = out["description"]
    if not isinstance(description, str):
        raise _AtKey(f"{path}.description", f"must be a string, got {description!r}")
    ids = _phantom_env_ids()
    if out["env_id"] not in ids:
        raise _AtKey(f"{path}.env_id", f"unknown env {out['env_id']!r}; accepted: {', '.join(ids)}")
    out["env_kwargs"] = _mapping(f"{path}.env_kwargs", out["env_kwargs"])
    for key in RUNNER_ENV_ARGS:
        if key in out["env_kwargs"]:
            what = f"use {path}.duration" if key == "duration" else "evaluate sets it"
            raise _AtKey(f"{path}.env_kwargs.{key}", f"not an env argument here; {what}")
    out["reset_options"] = _mapping(
        f"{path}.reset_options", out["reset_options"], RESET_OPTION_KEYS
    )
    out["duration"] = _checked(path, "duration", real_scalar, out["duration"], positive=True)
    out["n_seeds"] = _checked(path, "n_seeds", integer, out["n_seeds"], 1, MAX_SEEDS)
    out["seed_base"] = _checked(path, "seed_base", integer, out["seed_base"], 0)
    out["keep_traces"] = _checked(path, "keep_traces", integer, out["keep_traces"], 0)
    positive = _optional(lambda k, v: real_scalar(k, v, positive=True))
    nonneg = _optional(lambda k, v: real_scalar(k, v, nonneg=True))
    out["period"] = _checked(path, "period", positive, out["period"])
    out["event_time"] = _checked(path, "event_time", nonneg, out["event_time"])
    return out


def _plugin_run(path: str, key: str, value: str) -> PolicyRun:
    """The run of ``factory: module:callable`` or ``sb3: ALGO:PATH``, resolved by
    :func:`~phantom_mmac.evaluate.policy_sources.resolve` (nothing imported or loaded here;
    :func:`_check_policy` builds it); its label the spec."""
    spec, kind = (value, IMPORTED) if key == "factory" else (f"{SB3_PREFIX}:{value}", SB3)
    try:
        source = resolve(spec)
    except PolicySpecError as err:
        raise _AtKey(path, err.cause) from None
    if source.kind != kind:  # e.g. factory: pd, a built-in name: that is policy's
        raise _AtKey(
            path, f"expected module:callable (a policy object or a zero-argument factory), "
            f"got {value!r}; a built-in name or learned agent goes under policy"
        )
    return source.run(spec)


def _run(path: str, raw: Any) -> PolicyRun:
    """One run: the policy by name or ``kind:PATH`` (as ``--policy``), by ``factory`` or by
    ``sb3``, checked but not built."""
    raw = _mapping(path, raw, RUN_KEYS)
    named = [k for k in POLICY_KEYS if k in raw]
    if len(named) != 1:
        given = f"; got {', '.join(named)}" if named else ""
        raise _AtKey(path, f"needs exactly one of {', '.join(POLICY_KEYS)}{given}")
    key = named[0]
    spec = _string(f"{path}.{key}", raw[key])
    if key == "policy":
        try:
            (run,) = parse_policies([spec])
        except CliError as err:  # "--policy SPEC: ...": the same rules as on the command line
            raise _AtKey(f"{path}.policy", str(err).removeprefix("--policy ")) from None
    else:
        run = _plugin_run(f"{path}.{key}", key, spec)
    label = _string(f"{path}.label", raw.get("label", run.label))
    overrides = _mapping(f"{path}.overrides", raw.get("overrides", {}))
    if overrides and key != "policy":
        raise _AtKey(f"{path}.overrides", f"a {key} policy takes no overrides")
    if overrides and run.model_path is not None:
        raise _AtKey(f"{path}.overrides", "a learned agent takes no overrides")
    env_options = _mapping(f"{path}.env_options", raw.get("env_options", {}), RESET_OPTION_KEYS)
    # overrides as written: no default added (--policy computed_torque adds the nominal θ)
    return dataclasses.replace(run, label=label, overrides=overrides, env_options=env_options)


# --------------------------------------------------------------------------------------------
# Semantics: the env and the policies check their own arguments.
# --------------------------------------------------------------------------------------------
def _culprit(
    message: str, given: Mapping[str, Any], attempt: Callable[[dict[str, Any]], Any]
) -> tuple[str | None, str]:
    """The key of ``given`` an error ``message`` is about: the one it names, else the first
    whose value alone makes ``attempt`` fail where ``attempt({})`` does not (with that
    failure's message); else None."""
    key, rest = _split(message, list(given))
    if key is not None:
        return key, rest
    try:
        attempt({})
    except _BAD_VALUE:
        return None, message  # it fails without any of them: no key to blame
    for key, value in given.items():
        try:
            attempt({key: value})
        except _BAD_VALUE as err:
            return key, _split(str(err), [key])[1]
    return None, message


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


def _built_env(path: str, sc: Scenario) -> Any:
    """The scenario's env as the runner builds it; its errors at the key they are about."""
    try:
        env = _make_env(sc, sc.env_kwargs)
    except _BAD_VALUE as err:
        if not sc.env_kwargs:  # the env was given only its duration
            raise _AtKey(f"{path}.duration", str(err)) from None
        key, rest = _culprit(str(err), sc.env_kwargs, lambda one: _make_env(sc, one).close())
        raise _AtKey(f"{path}.env_kwargs" + (f".{key}" if key else ""), rest) from None
    try:
        # the period as the policies check it (the plant lets dt: true through as 1 s)
        dt = _checked(f"{path}.env_kwargs", "dt", real_scalar, env.dt, positive=True)
        if sc.duration < dt:
            raise _AtKey(f"{path}.duration", f"must be >= one control period {dt:g} s")
    except StudyError:
        env.close()
        raise
    return env


def _check_options(path: str, j: int, sc: Scenario, env: Any) -> None:
    """Reset ``env`` with run ``j``'s options (the scenario's, the run's on top) on the
    scenario's first seed; an error at the option's key, in the run or the scenario."""
    run = sc.runs[j]
    options = {**sc.reset_options, **run.env_options}
    try:
        env.reset(seed=[sc.seed_base], options=options or None)
    except _BAD_VALUE as err:
        key, rest = _culprit(
            str(err), options, lambda one: env.reset(seed=[sc.seed_base], options=one)
        )
        root = key.split(".")[0] if key else None
        where = (
            f"{path}.runs[{j}].env_options"
            if root in run.env_options or (root is None and run.env_options)
            else f"{path}.reset_options"
        )
        raise _AtKey(where + (f".{key}" if key else ""), rest) from None


def _check_policy(path: str, run: PolicyRun, sc: Scenario, dt: float) -> None:
    """Build the policy of ``run`` once: a fixed one with its overrides, a ``factory`` or
    ``sb3`` one checked against the scenario's env too (learned agents: evaluate checks their
    files)."""
    if isinstance(run.factory, PolicySource):
        key = "sb3" if run.factory.kind == SB3 else "factory"
        try:
            checked_policy(run.factory, sc.env_id, sc.env_kwargs)
        except PolicySpecError as err:
            raise _AtKey(f"{path}.{key}", err.cause) from None
        return
    if run.model_path is not None:
        return
    accepted = sorted(ACCEPTED_OVERRIDES[run.policy])
    unknown = [k for k in run.overrides if k not in accepted]
    if unknown:
        raise _AtKey(
            f"{path}.overrides.{unknown[0]}",
            f"unknown override for policy {run.policy!r}; accepted: {', '.join(accepted)}",
        )
    try:
        make_policy(run.policy, dt=dt, **dict(run.overrides))
    except _BAD_VALUE as err:
        key, rest = _culprit(
            str(err), run.overrides, lambda one: make_policy(run.policy, dt=dt, **one)
        )
        raise _AtKey(f"{path}.overrides" + (f".{key}" if key else ""), rest) from None


def _scenario(path: str, raw: Any) -> Scenario:
    raw = _mapping(path, raw, SCENARIO_KEYS)
    if "runs" not in raw:
        raise _AtKey(f"{path}.runs", "missing: a scenario needs at least one run")
    fields = _scenario_fields(path, raw)
    if not isinstance(raw["runs"], list) or not raw["runs"]:
        raise _AtKey(f"{path}.runs", f"must be a non-empty list of runs, got {raw['runs']!r}")
    runs = tuple(_run(f"{path}.runs[{j}]", r) for j, r in enumerate(raw["runs"]))
    labels = [r.label for r in runs]
    for j, label in enumerate(labels):
        if label in labels[:j]:
            first = labels.index(label)
            raise _AtKey(f"{path}.runs[{j}].label", f"{label!r} is also runs[{first}]'s label")
    sc = Scenario(runs=runs, **fields)
    # a huge value (1e308) overflows inside the checks: their error says what is wrong, and
    # NumPy's warnings would break the one-line report
    with np.errstate(all="ignore"):
        env = _built_env(path, sc)
        try:
            for j, run in enumerate(runs):  # in the file's order: options, then the policy
                _check_options(path, j, sc, env)
                _check_policy(f"{path}.runs[{j}]", run, sc, env.dt)
        finally:
            env.close()
    return sc


def parse_study(data: Mapping[str, Any]) -> list[Scenario]:
    """The scenarios of a study mapping (what ``yaml.safe_load`` gives), checked: StudyError
    at the first bad key, its message starting with the key's path."""
    for key in data:
        if key != "scenarios":
            raise _AtKey(str(key), "unknown key; accepted: scenarios")
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, list) or not scenarios:
        raise _AtKey("scenarios", f"must be a non-empty list of scenarios, got {scenarios!r}")
    out: list[Scenario] = []
    for i, raw in enumerate(scenarios):
        sc = _scenario(f"scenarios[{i}]", raw)
        if sc.name in {s.name for s in out}:
            first = next(k for k, s in enumerate(out) if s.name == sc.name)
            raise _AtKey(f"scenarios[{i}].name", f"{sc.name!r} is also scenarios[{first}]'s")
        out.append(sc)
    return out


def load_study(path: str | Path) -> list[Scenario]:
    """The scenarios of the study file ``path``, every key and value checked (module docstring).

    Raises :class:`StudyError` (one line: the file, the key's path, the problem) for a missing
    or unreadable file, invalid YAML, an unknown key, a bad value, an unknown policy or env."""
    try:
        data = read_yaml(path, what="study")
    except ValueError as err:
        raise StudyError(str(err)) from None
    try:
        return parse_study(data)
    except StudyError as err:
        raise StudyError(f"study {path}: {err}") from None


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
def run_dict(run: PolicyRun) -> dict[str, Any]:
    """``run`` as its study mapping (empty overrides and options left out); ValueError for a
    run no study names (a learned agent with overrides, a policy object or entry point)."""
    if run.factory is not None:
        kind = getattr(run.factory, "kind", None)
        if kind not in (IMPORTED, SB3):
            raise ValueError(f"run {run.label!r}: only module:callable and sb3 plug-ins have a "
                             "study form")
        spec = run.factory.spec
        key, value = ("factory", spec) if kind == IMPORTED else ("sb3", spec.split(":", 1)[1])
    else:
        key = "policy"
        value = run.policy if run.model_path is None else f"{run.policy}:{run.model_path}"
    if run.model_path is not None and run.overrides:
        raise ValueError(f"run {run.label!r}: a learned agent with overrides has no study form")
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
