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
from typing import Any

import yaml
from pydantic import ValidationError

from phantom_mmac import _io
from phantom_mmac.schemas.errors import BAD_VALUE, culprit, first_problem, key_path, shown
from phantom_mmac.schemas.train import CONFIGS
from phantom_mmac.train.tasks import TaskSpec, TrainError, get_task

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


def _source_of(loc: Sequence[str | int], sources: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """The last of ``sources`` (name, data) that gives the key at ``loc`` (else, for a
    missing key, its parent mapping); the first one if none does."""
    for path in (loc, loc[:-1]):
        for name, data in reversed(sources):
            node: Any = data
            for part in path:
                node = node.get(part, KeyError) if isinstance(node, Mapping) else KeyError
            if path and node is not KeyError:
                return name
    return sources[0][0]


def validate(
    config: Mapping[str, Any],
    algo: str,
    sources: Sequence[tuple[str, Mapping[str, Any]]] = (),
) -> dict[str, Any]:
    """A complete config checked against the model of ``algo``, as plain data (algo keys
    left out stay out: SB3's defaults apply). ``sources``: (name, data) of the files and
    flags ``config`` was merged from, in order; an error names the one its key came from.
    TrainError (one line) for a bad key or value."""
    model = CONFIGS[algo]
    try:
        checked = model.model_validate(config)
    except ValidationError as err:
        loc, message = first_problem(err, model, config)
        source = _source_of(loc, sources) if sources else "the config"
        raise TrainError(f"{source}: {key_path(loc) or '(top level)'}: {message}") from None
    return _in_order(checked.model_dump(exclude_unset=True), config)


def _in_order(checked: Any, given: Any) -> Any:
    """``checked`` with the keys of every mapping in the order ``given`` has them (the model
    lists its fields in its own order; config.yaml keeps the files')."""
    if isinstance(checked, dict) and isinstance(given, Mapping):
        return {k: _in_order(checked[k], given[k]) for k in given if k in checked}
    return checked


def check_env(
    env: Mapping[str, Any], spec: TaskSpec, sources: Sequence[tuple[str, Mapping[str, Any]]]
) -> None:
    """Build the task's env on one plant with the config's ``env`` section: TrainError (one
    line, the file and key the constructor's error is about) if it refuses them."""
    try:
        spec.make_task(1, **env)
    except BAD_VALUE as err:
        key = culprit(env, lambda kwargs: spec.make_task(1, **kwargs))
        loc = ("env", key) if key is not None else ("env",)
        value = env[key] if key is not None else dict(env)
        raise TrainError(
            f"{_source_of(loc, sources)}: {key_path(loc)}: got {shown(value)}; "
            + " ".join(str(err).split())
        ) from None


def checked(
    config: Mapping[str, Any],
    task: str,
    algo: str,
    sources: Sequence[tuple[str, Mapping[str, Any]]],
) -> dict[str, Any]:
    """:func:`validate`, then :func:`check_env` with the task's env."""
    out = validate(config, algo, sources)
    check_env(out["env"], get_task(task), sources)
    return out


def sources_of(
    task: str, algo: str, user_file: str | Path | None, overrides: Mapping[str, Any] | None
) -> list[tuple[str, dict[str, Any]]]:
    """(name, data) of what a run's config is merged from, in order: the shipped file, the
    user's file (if any), the command-line flags."""
    shipped_path = shipped_config_path(task, algo)
    sources = [(str(shipped_path), read_yaml(shipped_path))]
    if user_file is not None:
        sources.append((str(user_file), read_yaml(user_file)))
    sources.append((COMMAND_LINE, dict(overrides or {})))
    return sources


def merged(sources: Sequence[tuple[str, Mapping[str, Any]]]) -> dict[str, Any]:
    """The data of ``sources`` deep-merged in order."""
    config: dict[str, Any] = {}
    for _, data in sources:
        config = merge(config, data)
    return config


def resolve(
    task: str,
    algo: str,
    user_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The checked config of a new run: shipped ⊕ ``user_file`` ⊕ ``overrides`` (the
    command-line flags)."""
    sources = sources_of(task, algo, user_file, overrides)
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
