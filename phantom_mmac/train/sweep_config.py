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

Everything is checked here, before a study is opened or a trial runs: the file against
:class:`~phantom_mmac.schemas.sweep.SweepFile` (``phantom-mmac schema sweep``), then what
needs the train config — the algorithm against the task, the resolved train config (shipped
file ⊕ ``config``), that each searched key is one of its keys and that each bound and choice
passes its schema and the env, that the metric's evaluations happen. A problem is a
:class:`~phantom_mmac.train.tasks.TrainError` of one line naming the file and the bad key's
path (``FILE: search.algo.gamma.low: ...``).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from phantom_mmac.schemas.errors import line, validated
from phantom_mmac.schemas.sweep import METRIC_STATS, CategoricalParam, SweepFile, encoded
from phantom_mmac.train import config as cfg
from phantom_mmac.train.sb3_setup import check_algorithm
from phantom_mmac.train.tasks import TrainError, get_task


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
        return [encoded(c) for c in self.choices]

    def decode(self, value: Any) -> Any:
        """A stored parameter value back as the config value (JSON text -> list/mapping)."""
        if self.kind != "categorical":
            return value
        return self.choices[self.encoded_choices().index(value)]


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A checked sweep file.

    Attributes:
        task, algo: the train task and algorithm.
        config: the train config overlay every trial starts from (``config`` of the file,
            ``total_timesteps`` replaced by ``--timesteps``).
        params: the search space.
        metric: ``<agent>.<stat>`` of the run's ``final_eval.json``
            (:data:`~phantom_mmac.schemas.sweep.METRICS`).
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


def _param(path: str, entry: Any) -> Param:
    if isinstance(entry, CategoricalParam):
        return Param(path, entry.type, choices=tuple(entry.choices))
    return Param(path, entry.type, low=entry.low, high=entry.high, log=entry.log, step=entry.step)


def load_sweep(path: str | Path, timesteps: int | None = None) -> Sweep:
    """The checked sweep file at ``path`` (module docstring); ``timesteps`` replaces every
    trial's ``total_timesteps``. TrainError (one line: the file, the bad key's path, the
    value and what is accepted)."""
    path = Path(path)
    spec = validated(SweepFile, cfg.read_yaml(path), path, TrainError)

    def fail(loc: tuple[str | int, ...], message: str) -> TrainError:
        return TrainError(line(path, loc, message))

    try:
        check_algorithm(get_task(spec.task), spec.algo)
    except TrainError as err:
        raise fail(("algo",), str(err)) from None
    if timesteps is not None and "total_timesteps" in spec.search:
        raise fail(("search", "total_timesteps"), "is searched: --timesteps cannot set it")
    overlay = copy.deepcopy(spec.config)
    if timesteps is not None:
        overlay["total_timesteps"] = timesteps
    shipped = cfg.shipped_source(spec.task, spec.algo)
    sources = [shipped, cfg.Source(str(path), overlay, ("config",))]
    merged = cfg.merged(sources)
    base = cfg.checked(merged, spec.task, spec.algo, sources)

    params = []
    for key, entry in spec.search.items():
        if not _get_path(merged, key)[0]:
            raise fail(
                ("search", key),
                "not a key of the train config (shipped config + config:); give it a base "
                "value under config: to search it",
            )
        param = _param(key, entry)
        for where, value in _extremes(param):
            trial = copy.deepcopy(merged)
            set_path(trial, key, value)
            try:
                cfg.env_checked(cfg.schema_checked(trial, spec.algo)["env"], spec.task)
            except cfg.Problem as found:
                raise fail(("search", key, *where), found.cause) from None
        params.append(param)

    metric = spec.objective.metric
    if base["final_eval"]["n_episodes"] < 1:
        raise fail(("objective", "metric"), f"{metric} needs final_eval.n_episodes >= 1")
    if metric.startswith("best.") and base["eval"]["freq"] < 1:
        raise fail(("objective", "metric"), f"{metric} needs evaluations (eval.freq >= 1)")
    return Sweep(
        task=spec.task,
        algo=spec.algo,
        config=overlay,
        params=tuple(params),
        metric=metric,
        direction=spec.objective.direction or METRIC_STATS[metric.split(".")[1]],
        sampler=spec.sampler.name,
        sampler_seed=spec.sampler.seed,
        n_startup_trials=spec.sampler.n_startup_trials,
        vary_seed=spec.vary_seed,
        study_name=spec.study_name or path.stem,
        base_seed=base["seed"],
        torch_threads=base["torch_threads"],
    )


def _extremes(param: Param) -> list[tuple[tuple[str | int, ...], Any]]:
    """(where in the search entry, value) of the values the train config's checks see before
    the sweep: the bounds, or every choice."""
    if param.kind == "categorical":
        return [(("choices", i), c) for i, c in enumerate(param.choices)]
    return [(("low",), param.low), (("high",), param.high)]
