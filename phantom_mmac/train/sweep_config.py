"""The sweep file of ``phantom-mmac sweep``: base training config, search space, objective.

```yaml
task: residual                 # a train --task
algo: sac                      # a train --algo
config:                        # train config keys over the shipped <task>_<algo>.yaml
  total_timesteps: 50000
search:                        # train config key path -> distribution
  algo.learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  algo.batch_size: {type: int, low: 64, high: 512, log: true}
  algo.policy_kwargs.net_arch: {type: categorical, choices: [[64, 64], [256, 256]]}
objective: {metric: final.mean_reward, direction: maximize}
sampler: {name: tpe, seed: 0, n_startup_trials: 10}
vary_seed: false               # true: the k-th trial trains with seed + k
study_name: residual_sac       # default: the file's name without .yaml
```

Everything is checked here, before a study is opened or a trial runs: unknown keys, a
searched key the resolved train config (shipped file ⊕ ``config``) does not have, ``low >=
high``, ``log`` with ``low <= 0``, empty or repeated choices, each bound and choice against
the train config's own validation, the metric and the direction. A problem is a
:class:`~phantom_mmac.train.tasks.TrainError` whose message starts with the path of the bad key
(``search.algo.gamma.low: ...``). Optuna-free and torch-free except that the ``algo`` section is
checked against the Stable-Baselines3 class (as ``train`` does).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from phantom_mmac.train import config as cfg
from phantom_mmac.train.sb3_setup import check_algorithm
from phantom_mmac.train.tasks import TASKS, TrainError, get_task

KINDS = ("float", "int", "categorical")
DIRECTIONS = ("maximize", "minimize")
SAMPLERS = ("tpe", "random")
#: agents of final_eval.json a metric can name (the baseline does not depend on the trial)
METRIC_AGENTS = ("final", "best")
#: statistic -> the direction it defaults to; tracking_rms_rad is the mean over the 3 joints
METRIC_STATS = {"mean_reward": "maximize", "tracking_rms_rad": "minimize"}
DEFAULT_METRIC = "final.mean_reward"

_TOP_KEYS = ("task", "algo", "config", "search", "objective", "sampler", "vary_seed", "study_name")
_ENTRY_KEYS = {
    "float": ("type", "low", "high", "log", "step"),
    "int": ("type", "low", "high", "log", "step"),
    "categorical": ("type", "choices"),
}


@dataclasses.dataclass(frozen=True)
class Param:
    """One searched train config key: its dotted ``path`` and distribution (Optuna's
    ``suggest_float`` / ``suggest_int`` / ``suggest_categorical`` arguments). Categorical
    choices that are lists or mappings (a ``net_arch``) are offered to Optuna as their JSON
    text, which is what the study and the dashboard show."""

    path: str
    kind: str
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    step: float | int | None = None
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: Any) -> Any:
        """The value ``trial`` (an ``optuna.Trial``) draws for this key, as the config holds it."""
        if self.kind == "float":
            return trial.suggest_float(self.path, self.low, self.high, log=self.log, step=self.step)
        if self.kind == "int":
            step = 1 if self.step is None else self.step
            return trial.suggest_int(self.path, self.low, self.high, log=self.log, step=step)
        return self.decode(trial.suggest_categorical(self.path, self.encoded_choices()))

    def encoded_choices(self) -> list[Any]:
        return [_encode(c) for c in self.choices]

    def decode(self, value: Any) -> Any:
        """A stored parameter value back as the config value (JSON text -> list/mapping)."""
        if self.kind != "categorical":
            return value
        return self.choices[self.encoded_choices().index(value)]

    def extremes(self) -> list[Any]:
        """The values the train config's validation sees before the sweep: the bounds, or
        every choice."""
        return list(self.choices) if self.kind == "categorical" else [self.low, self.high]


def _encode(choice: Any) -> Any:
    if isinstance(choice, list | dict):
        return json.dumps(choice, sort_keys=True)
    return choice


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A checked sweep file.

    Attributes:
        task, algo: the train task and algorithm.
        config: the train config overlay every trial starts from (``config`` of the file,
            ``total_timesteps`` replaced by ``--timesteps``).
        params: the search space.
        metric: ``<agent>.<stat>`` of the run's ``final_eval.json`` (:data:`METRIC_AGENTS`,
            :data:`METRIC_STATS`).
        direction: ``maximize`` or ``minimize``.
        sampler, sampler_seed, n_startup_trials: the Optuna sampler (seeded).
        vary_seed: the trial in slot k trains with ``seed + k`` instead of the config's ``seed``.
        study_name: the Optuna study's name.
        base_seed: the resolved config's ``seed``.
        torch_threads: the resolved config's ``torch_threads``.
    """

    task: str
    algo: str
    config: dict[str, Any]
    params: tuple[Param, ...]
    metric: str
    direction: str
    sampler: str
    sampler_seed: int
    n_startup_trials: int
    vary_seed: bool
    study_name: str
    base_seed: int
    torch_threads: int

    def trial_config(self, values: Mapping[str, Any], slot: int) -> dict[str, Any]:
        """The train config overlay of the trial in ``slot`` (0, 1, ... in the order trials
        were first asked) with the drawn ``values`` (path -> config value); its ``seed`` (the
        trial's train seed) is ``base_seed + slot`` with ``vary_seed``, else the config's (or
        the searched) one."""
        out = copy.deepcopy(self.config)
        for path, value in values.items():
            set_path(out, path, value)
        out["seed"] = self.base_seed + slot if self.vary_seed else out.get("seed", self.base_seed)
        return out

    def objective(self, final_eval: Mapping[str, Any]) -> float:
        """The metric's value in a run's ``final_eval.json`` (KeyError if the agent is absent)."""
        agent, stat = self.metric.split(".")
        value = final_eval["agents"][agent][stat]
        if stat == "tracking_rms_rad":
            value = sum(value) / len(value)
        return float(value)

    def identity(self) -> dict[str, Any]:
        """What a study is made of: a resumed study must have been made with the same."""
        return {
            "task": self.task,
            "algo": self.algo,
            "config": self.config,
            "search": {p.path: dataclasses.asdict(p) for p in self.params},
            "metric": self.metric,
            "direction": self.direction,
            "sampler": {
                "name": self.sampler,
                "seed": self.sampler_seed,
                "n_startup_trials": self.n_startup_trials,
            },
            "vary_seed": self.vary_seed,
        }


def set_path(config: dict[str, Any], path: str, value: Any) -> None:
    """``config[a][b][c] = value`` for ``path`` ``a.b.c``, making the mappings on the way."""
    *parents, leaf = path.split(".")
    node = config
    for key in parents:
        node = node.setdefault(key, {})
    node[leaf] = copy.deepcopy(value)


def _get_path(config: Mapping[str, Any], path: str) -> tuple[bool, Any]:
    node: Any = config
    for key in path.split("."):
        if not isinstance(node, Mapping) or key not in node:
            return False, None
        node = node[key]
    return True, node


def _fail(path: str, message: str) -> TrainError:
    return TrainError(f"{path}: {message}")


def _unknown(where: str, mapping: Mapping[str, Any], known: tuple[str, ...]) -> None:
    for key in mapping:
        if key not in known:
            prefix = f"{where}.{key}" if where else str(key)
            raise _fail(prefix, f"unknown key; known: {', '.join(known)}")


def _number(path: str, value: Any, kind: str) -> float | int:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if kind == "int" and not isinstance(value, int):
        ok = False
    if not ok or not math.isfinite(value):
        what = "an integer" if kind == "int" else "a finite number"
        raise _fail(path, f"must be {what}, got {value!r}")
    return value


def _param(path: str, entry: Any) -> Param:
    where = f"search.{path}"
    if not isinstance(entry, Mapping):
        raise _fail(where, f"must be a mapping with a type ({', '.join(KINDS)}), got {entry!r}")
    kind = entry.get("type")
    if kind not in KINDS:
        raise _fail(f"{where}.type", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    _unknown(where, entry, _ENTRY_KEYS[kind])
    if kind == "categorical":
        choices = entry.get("choices")
        if not isinstance(choices, list) or not choices:
            raise _fail(f"{where}.choices", f"must be a non-empty list, got {choices!r}")
        encoded = [_encode(c) for c in choices]
        for i, c in enumerate(encoded):
            if encoded.index(c) != i:
                raise _fail(f"{where}.choices", f"{choices[i]!r} is listed twice")
        return Param(path, kind, choices=tuple(choices))
    for key in ("low", "high"):
        if key not in entry:
            raise _fail(f"{where}.{key}", "missing")
    low = _number(f"{where}.low", entry["low"], kind)
    high = _number(f"{where}.high", entry["high"], kind)
    if low >= high:
        raise _fail(where, f"low must be < high, got low {low!r} >= high {high!r}")
    log = entry.get("log", False)
    if not isinstance(log, bool):
        raise _fail(f"{where}.log", f"must be true or false, got {log!r}")
    if log and low <= 0:
        raise _fail(f"{where}.low", f"must be > 0 with log: true, got {low!r}")
    step = entry.get("step")
    if step is not None:
        step = _number(f"{where}.step", step, kind)
        if step <= 0:
            raise _fail(f"{where}.step", f"must be > 0, got {step!r}")
        if log:
            raise _fail(f"{where}.step", "cannot be combined with log: true")
    if kind == "float":
        low, high = float(low), float(high)
    return Param(path, kind, low=low, high=high, log=log, step=step)


def _objective(entry: Any) -> tuple[str, str]:
    if entry is None:
        entry = {}
    if not isinstance(entry, Mapping):
        raise _fail("objective", f"must be a mapping (metric, direction), got {entry!r}")
    _unknown("objective", entry, ("metric", "direction"))
    metric = entry.get("metric", DEFAULT_METRIC)
    known = [f"{a}.{s}" for a in METRIC_AGENTS for s in METRIC_STATS]
    if metric not in known:
        raise _fail("objective.metric", f"must be one of {', '.join(known)}, got {metric!r}")
    direction = entry.get("direction", METRIC_STATS[metric.split(".")[1]])
    if direction not in DIRECTIONS:
        raise _fail("objective.direction", f"must be maximize or minimize, got {direction!r}")
    return metric, direction


def _sampler(entry: Any) -> tuple[str, int, int]:
    if entry is None:
        entry = {}
    if not isinstance(entry, Mapping):
        raise _fail("sampler", f"must be a mapping (name, seed, n_startup_trials), got {entry!r}")
    _unknown("sampler", entry, ("name", "seed", "n_startup_trials"))
    name = entry.get("name", "tpe")
    if name not in SAMPLERS:
        raise _fail("sampler.name", f"must be one of {', '.join(SAMPLERS)}, got {name!r}")
    values = {}
    for key, default in (("seed", 0), ("n_startup_trials", 10)):
        value = entry.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise _fail(f"sampler.{key}", f"must be an integer >= 0, got {value!r}")
        values[key] = value
    return name, values["seed"], values["n_startup_trials"]


def load_sweep(path: str | Path, timesteps: int | None = None) -> Sweep:
    """The checked sweep file at ``path`` (module docstring); ``timesteps`` replaces every
    trial's ``total_timesteps``. TrainError (message: the file, then the bad key's path)."""
    try:
        return _load(Path(path), timesteps)
    except TrainError as err:
        raise TrainError(f"{path}: {err}") from None


def _load(path: Path, timesteps: int | None) -> Sweep:
    data = cfg.read_yaml(path)
    _unknown("", data, _TOP_KEYS)
    for key in ("task", "algo", "search"):
        if key not in data:
            raise _fail(key, "missing")
    task, algo = data["task"], data["algo"]
    try:
        spec = get_task(task)
    except (TrainError, TypeError):  # TypeError: an unhashable name
        raise _fail("task", f"unknown task {task!r}; known: {', '.join(TASKS)}") from None
    try:
        algo_class = cfg.algorithm_class(algo)
        check_algorithm(spec, algo)
    except TrainError as err:
        raise _fail("algo", str(err)) from None
    overlay = data.get("config") or {}
    if not isinstance(overlay, Mapping):
        raise _fail("config", f"must be a mapping of train config keys, got {overlay!r}")
    try:
        cfg.check_keys(overlay, "config")
    except TrainError as err:
        raise _fail("config", str(err)) from None
    overlay = copy.deepcopy(dict(overlay))
    if timesteps is not None:
        overlay["total_timesteps"] = timesteps
    shipped = cfg.read_yaml(cfg.shipped_config_path(task, algo))
    env_defaults = spec.env_defaults()

    def resolved(extra: Mapping[str, Any]) -> dict[str, Any]:
        return cfg.validate(
            cfg.merge(cfg.merge(shipped, overlay), extra), algo_class, algo, env_defaults
        )

    try:
        base = resolved({})
    except TrainError as err:
        raise _fail("config", str(err)) from None

    search = data["search"]
    if not isinstance(search, Mapping) or not search:
        raise _fail("search", f"must be a non-empty mapping of train config keys, got {search!r}")
    params = []
    for key, entry in search.items():
        if not isinstance(key, str) or not all(key.split(".")):
            raise _fail("search", f"keys must be dotted train config keys, got {key!r}")
        param = _param(key, entry)
        found, _ = _get_path(cfg.merge(shipped, overlay), key)
        if not found:
            raise _fail(
                f"search.{key}",
                "not a key of the train config (shipped config + config:); give it a base "
                "value under config: to search it",
            )
        for value in param.extremes():
            trial = {}
            set_path(trial, key, value)
            try:
                resolved(trial)
            except TrainError as err:
                raise _fail(f"search.{key}", f"{value!r}: {err}") from None
        params.append(param)
    searched = {p.path for p in params}
    if "total_timesteps" in searched and timesteps is not None:
        raise _fail("search.total_timesteps", "is searched: --timesteps cannot set it")
    if "seed" in searched and data.get("vary_seed", False) is True:
        raise _fail("search.seed", "cannot be searched with vary_seed: true")

    metric, direction = _objective(data.get("objective"))
    agent = metric.split(".")[0]
    if base["final_eval"]["n_episodes"] < 1:
        raise _fail("objective.metric", f"{metric} needs final_eval.n_episodes >= 1")
    if agent == "best" and base["eval"]["freq"] < 1:
        raise _fail("objective.metric", f"{metric} needs evaluations (eval.freq >= 1)")
    sampler, sampler_seed, n_startup = _sampler(data.get("sampler"))
    vary_seed = data.get("vary_seed", False)
    if not isinstance(vary_seed, bool):
        raise _fail("vary_seed", f"must be true or false, got {vary_seed!r}")
    name = data.get("study_name", path.stem)
    if not isinstance(name, str) or not name:
        raise _fail("study_name", f"must be a non-empty string, got {name!r}")
    return Sweep(
        task=task,
        algo=algo,
        config=overlay,
        params=tuple(params),
        metric=metric,
        direction=direction,
        sampler=sampler,
        sampler_seed=sampler_seed,
        n_startup_trials=n_startup,
        vary_seed=vary_seed,
        study_name=name,
        base_seed=base["seed"],
        torch_threads=base["torch_threads"],
    )
