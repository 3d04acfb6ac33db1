"""Training configuration: the YAML files shipped in ``configs/``, user overlays, validation.

A run's configuration is ``configs/<task>_<algo>.yaml`` (complete, commented), deep-merged
with the user's ``--config FILE.yaml`` (any subset of the keys), then with the command-line
flags. The result is checked against the algorithm's model of :mod:`phantom_mmac.schemas.train`
(``phantom-mmac schema train`` prints it); a problem is a
:class:`~phantom_mmac.train.tasks.TrainError` of one line naming the file the bad key came
from, its key path, the value and what is accepted. The ``env`` section is checked by the
task's constructor when the run is built. Files are parsed with ``yaml.safe_load`` (no code
runs).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from pydantic import ValidationError

from phantom_mmac import _io
from phantom_mmac.schemas.errors import BAD_VALUE, Loc, culprit, line, problem
from phantom_mmac.schemas.train import CONFIGS
from phantom_mmac.train.tasks import TrainError, get_task

ALGORITHMS = tuple(CONFIGS)
DISCRETE_ONLY = ("dqn",)
CONTINUOUS_ONLY = ("sac", "td3")
OFF_POLICY = ("sac", "td3", "dqn")
COMMAND_LINE = "the command line"


def algorithm_class(name: Any) -> Any:
    """The Stable-Baselines3 class of algorithm ``name`` (imports SB3); TrainError if unknown."""
    if name not in ALGORITHMS:
        raise TrainError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    import stable_baselines3

    return getattr(stable_baselines3, name.upper())


def shipped_config_path(task: str, algo: str) -> Path:
    """The packaged default config of ``task`` with ``algo``; TrainError if there is none."""
    if algo not in ALGORITHMS:
        raise TrainError(f"unknown algorithm {algo!r}; known: {', '.join(ALGORITHMS)}")
    path = Path(str(resources.files("phantom_mmac.train") / "configs" / f"{task}_{algo}.yaml"))
    if not path.is_file():
        raise TrainError(f"no shipped config for task {task!r} with algorithm {algo!r}")
    return path


def read_yaml(path: str | Path, what: str = "config") -> dict[str, Any]:
    """:func:`phantom_mmac._io.read_yaml`, its ValueError a TrainError (one line, exit 2)."""
    try:
        return _io.read_yaml(path, what)
    except ValueError as err:
        raise TrainError(str(err)) from None


def merge(base: Mapping[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge: mappings merge key by key, anything else in ``overlay`` replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in overlay.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


class Source(NamedTuple):
    """What a config is merged from: a file (or the command line) by ``name``, its ``data``,
    and where in that file the data sits (``at``: e.g. a sweep file's ``config`` section)."""

    name: str
    data: Mapping[str, Any]
    at: Loc = ()


class Problem(TrainError):
    """A problem at key path ``loc`` of a merged config (``cause``: what is wrong there), before
    the file it came from is named."""

    def __init__(self, loc: Loc, cause: str) -> None:
        super().__init__(line("the config", loc, cause))
        self.loc, self.cause = loc, cause


def blamed(problem: Problem, sources: Sequence[Source]) -> TrainError:
    """``problem`` as the one line naming the last of ``sources`` that gives its key (for a
    missing key: the key's mapping; else the first source)."""
    for path in (problem.loc, problem.loc[:-1]):
        for source in reversed(sources):
            node: Any = source.data
            for part in path:
                node = node.get(part, KeyError) if isinstance(node, Mapping) else KeyError
            if path and node is not KeyError:
                return TrainError(line(source.name, source.at + problem.loc, problem.cause))
    first = sources[0]
    return TrainError(line(first.name, first.at + problem.loc, problem.cause))


def schema_checked(config: Mapping[str, Any], algo: str) -> dict[str, Any]:
    """A complete config checked against the model of ``algo``, as plain data in the order of
    ``config``'s keys (algo keys left out stay out: SB3's defaults apply); :class:`Problem`
    at the first bad key."""
    model = CONFIGS[algo]
    try:
        checked = model.model_validate(config)
    except ValidationError as err:
        raise Problem(*problem(err, model, config)) from None
    return _in_order(checked.model_dump(exclude_unset=True), config)


def _in_order(checked: Any, given: Any) -> Any:
    # the model lists its fields in its own order; config.yaml keeps the files'
    if isinstance(checked, dict) and isinstance(given, Mapping):
        return {k: _in_order(checked[k], given[k]) for k in given if k in checked}
    return checked


def env_checked(env: Mapping[str, Any], task: str) -> None:
    """Build the task's env on one plant with the config's ``env`` section: :class:`Problem`
    (the constructor's own message) at the key it refuses."""
    spec = get_task(task)
    try:
        spec.make_task(1, **env)
    except BAD_VALUE as err:
        key = culprit(env, lambda kwargs: spec.make_task(1, **kwargs))
        raise Problem(("env",) if key is None else ("env", key), str(err)) from None


def validate(config: Mapping[str, Any], algo: str, sources: Sequence[Source]) -> dict[str, Any]:
    """:func:`schema_checked`, its problem a TrainError naming the one of ``sources`` (what
    ``config`` was merged from, in order) the bad key came from."""
    try:
        return schema_checked(config, algo)
    except Problem as found:
        raise blamed(found, sources) from None


def checked(
    config: Mapping[str, Any], task: str, algo: str, sources: Sequence[Source]
) -> dict[str, Any]:
    """:func:`validate`, then :func:`env_checked` with the task's env."""
    out = validate(config, algo, sources)
    try:
        env_checked(out["env"], task)
    except Problem as found:
        raise blamed(found, sources) from None
    return out


def shipped_source(task: str, algo: str) -> Source:
    """The shipped config of ``task`` with ``algo`` as a :class:`Source`."""
    path = shipped_config_path(task, algo)
    return Source(str(path), read_yaml(path))


def merged(sources: Sequence[Source]) -> dict[str, Any]:
    """The data of ``sources`` deep-merged in order."""
    config: dict[str, Any] = {}
    for source in sources:
        config = merge(config, source.data)
    return config


def resolve(
    task: str,
    algo: str,
    user_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The checked config of a new run: shipped ⊕ ``user_file`` ⊕ ``overrides`` (the
    command-line flags)."""
    sources = [shipped_source(task, algo)]
    if user_file is not None:
        sources.append(Source(str(user_file), read_yaml(user_file)))
    sources.append(Source(COMMAND_LINE, dict(overrides or {})))
    return checked(merged(sources), task, algo, sources)


def dump(config: Mapping[str, Any]) -> str:
    """The config as YAML text (tuples as lists, so ``safe_load`` reads it back)."""

    def plain(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [plain(v) for v in x]
        return x

    return yaml.safe_dump(plain(config), sort_keys=False)
