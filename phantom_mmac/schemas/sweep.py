"""The sweep file of ``phantom-mmac sweep`` as pydantic models: the task and algorithm, the
train config overlay every trial starts from, the search space (train config key path →
Optuna distribution), the objective and the sampler.

What the models check is what the file says on its own. What needs the train config — that
a searched key is one of its keys, that each bound and choice passes its schema and the env,
that the metric's evaluations happen — :func:`phantom_mmac.train.sweep_config.load_sweep`
checks after them.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from phantom_mmac.schemas._base import FileModel
from phantom_mmac.schemas.train import CONFIGS
from phantom_mmac.schemas.train import file_json_schema as train_file_json_schema
from phantom_mmac.train.tasks import TASKS

#: agents of final_eval.json a metric can name (the baseline does not depend on the trial)
METRIC_AGENTS = ("final", "best")
#: statistic → the direction it defaults to; tracking_rms_rad is the mean over the 3 joints
METRIC_STATS = {"mean_reward": "maximize", "tracking_rms_rad": "minimize"}
METRICS = tuple(f"{agent}.{stat}" for agent in METRIC_AGENTS for stat in METRIC_STATS)
DEFAULT_METRIC = "final.mean_reward"


def encoded(choice: Any) -> Any:
    """A categorical choice as Optuna is offered it: a list or mapping (a ``net_arch``) as its
    JSON text, anything else as is."""
    return json.dumps(choice, sort_keys=True) if isinstance(choice, list | dict) else choice


class _Range(FileModel):
    """The bounds shared by the float and int distributions (Optuna's ``suggest_float`` /
    ``suggest_int`` arguments); ``low``, ``high`` and ``step`` are in the unit of the key.
    The fields are the subclasses' (in the order the checks read them: low, high, log, step)."""

    @field_validator("high", check_fields=False)
    @classmethod
    def _above_low(cls, high: float, info: ValidationInfo) -> float:
        low = info.data.get("low")
        if low is not None and not high > low:
            raise PydanticCustomError("range", "must be > low ({low})", {"low": low})
        return high

    @field_validator("log", check_fields=False)
    @classmethod
    def _positive_low(cls, log: bool, info: ValidationInfo) -> bool:
        low = info.data.get("low")
        if log and low is not None and not low > 0:
            raise PydanticCustomError("log_range", "needs low > 0 (low: {low})", {"low": low})
        return log

    @field_validator("step", check_fields=False)
    @classmethod
    def _not_with_log(cls, step: float | None, info: ValidationInfo) -> float | None:
        if step is not None and info.data.get("log"):
            raise PydanticCustomError("step_log", "a step cannot be combined with log: true")
        return step


class FloatParam(_Range):
    """A real value in [low, high]."""

    type: Literal["float"] = Field(description="the distribution")
    low: float = Field(description="lowest value")
    high: float = Field(description="highest value (> low)")
    log: bool = Field(False, description="sample the logarithm uniformly (needs low > 0)")
    step: float | None = Field(None, gt=0, description="grid spacing (> 0); null: continuous")


class IntParam(_Range):
    """An integer in [low, high]."""

    type: Literal["int"] = Field(description="the distribution")
    low: int = Field(description="lowest value")
    high: int = Field(description="highest value (> low)")
    log: bool = Field(False, description="sample the logarithm uniformly (needs low > 0)")
    step: int | None = Field(None, gt=0, description="spacing (integer > 0); null: 1")


class CategoricalParam(FileModel):
    """One of a list of values (any YAML value: numbers, strings, lists such as a
    ``net_arch``)."""

    type: Literal["categorical"] = Field(description="the distribution")
    choices: list[Any] = Field(min_length=1, description="the values, each once")

    @field_validator("choices")
    @classmethod
    def _each_once(cls, choices: list[Any]) -> list[Any]:
        seen = [encoded(c) for c in choices]
        twice = next((c for i, c in enumerate(choices) if seen.index(seen[i]) != i), None)
        if twice is not None:
            ctx = {"choice": repr(twice)}
            raise PydanticCustomError("repeated", "{choice} is listed twice", ctx)
        return choices


Distribution = Annotated[FloatParam | IntParam | CategoricalParam, Field(discriminator="type")]
KeyPath = Annotated[str, Field(pattern=r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")]


class Objective(FileModel):
    """What a trial is scored by: a statistic of its run's ``final_eval.json``."""

    metric: Literal[METRICS] = Field(  # type: ignore[valid-type]
        DEFAULT_METRIC,
        description="<agent>.<stat>: the final or best model's mean return, or its tracking "
        "RMS (rad, mean over the 3 joints)",
    )
    direction: Literal["maximize", "minimize"] | None = Field(
        None, description="null: maximize a return, minimize an RMS"
    )


class Sampler(FileModel):
    """The Optuna sampler (seeded: a sweep draws the same trials again)."""

    name: Literal["tpe", "random"] = Field("tpe", description="TPESampler or RandomSampler")
    seed: int = Field(0, ge=0, description="the sampler's seed (integer >= 0)")
    n_startup_trials: int = Field(
        10, ge=0, description="random trials before TPE models the results (integer >= 0)"
    )


class SweepFile(FileModel):
    """A sweep file (``phantom-mmac sweep --config FILE.yaml``)."""

    task: Literal[tuple(TASKS)] = Field(description="a train --task")  # type: ignore[valid-type]
    algo: Literal[tuple(CONFIGS)] = Field(description="a train --algo")  # type: ignore[valid-type]
    config: dict[str, Any] = Field(
        {}, description="train config keys over the shipped <task>_<algo>.yaml"
    )
    search: dict[KeyPath, Distribution] = Field(
        min_length=1, description="train config key path (e.g. algo.gamma) -> its distribution"
    )
    objective: Objective = Field(Objective(), description="what the trials are scored by")
    sampler: Sampler = Field(Sampler(), description="how the trials' values are drawn")
    vary_seed: bool = Field(
        False, description="the k-th trial trains with seed + k (else every one with seed)"
    )
    study_name: str | None = Field(
        None, min_length=1, description="the Optuna study's name; null: the file's stem"
    )

    @field_validator("vary_seed")
    @classmethod
    def _seed_not_searched(cls, vary_seed: bool, info: ValidationInfo) -> bool:
        if vary_seed and "seed" in info.data.get("search", {}):
            raise PydanticCustomError("vary_seed", "cannot be true while search has seed")
        return vary_seed


def file_json_schema() -> dict[str, Any]:
    """The JSON Schema of a sweep file, its ``config`` that of a train config file."""
    schema = SweepFile.model_json_schema()
    train = train_file_json_schema()
    schema["$defs"].update(train.pop("$defs"), TrainFile=train)
    described = schema["properties"]["config"]["description"]
    schema["properties"]["config"] = {"$ref": "#/$defs/TrainFile", "description": described}
    return schema
