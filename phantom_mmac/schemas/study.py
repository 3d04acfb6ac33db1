"""A study file (``phantom-mmac evaluate --study FILE.yaml``) as pydantic models: a list of
scenarios, each the fields of :class:`~phantom_mmac.evaluate.scenarios.Scenario` (its defaults)
with its runs.

What the models check is what the file says on its own. The env's arguments and reset options
and a controller's overrides are checked by the env and the controller themselves (the env
built and reset, the controller built once), a ``factory`` or ``sb3`` policy by being built
and checked against the scenario's env, and that labels and names are unique, by
:func:`phantom_mmac.evaluate.study.parse_study` after them.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, Literal

import gymnasium as gym
from pydantic import AfterValidator, ConfigDict, Discriminator, Field, Tag, model_validator
from pydantic_core import PydanticCustomError

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac.envs.episode import RESET_OPTION_KEYS
from phantom_mmac.evaluate.scenarios import LEARNED_KINDS, MAX_SEEDS, Scenario
from phantom_mmac.policies.registry import POLICY_NAMES
from phantom_mmac.schemas._base import FileModel
from phantom_mmac.schemas.train import CONFIGS

#: a scenario's name is part of file names in the run folder (traces/<name>__<label>.npz)
NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$"
#: env arguments evaluate sets itself: one env per seed, played once to the scenario's duration
#: (max_episode_steps too: the scenario's duration is the episode length)
RUNNER_ENV_ARGS = (
    "duration",
    "max_episode_steps",
    "num_envs",
    "vectorization_mode",
    "autoreset_mode",
)
#: the registered ids the runner can play (its native vector env)
ENV_IDS = tuple(
    name
    for name, spec in gym.registry.items()
    if spec.vector_entry_point == "phantom_mmac.envs.vector:PhantomTrackingVectorEnv"
)
_DEFAULT = {
    f.name: f.default for f in dataclasses.fields(Scenario) if f.default is not dataclasses.MISSING
}

ResetOptions = Annotated[
    dict[Literal[RESET_OPTION_KEYS], Any],  # type: ignore[valid-type]
    Field(description="reset options, checked by the env's reset (docs/studies.md)"),
]


def _policy_form(value: Any) -> str:
    """The member of :data:`Policy` ``value`` is: a learned agent's KIND:PATH (a controller's
    name has no colon), else a name."""
    return "path" if isinstance(value, str) and ":" in value else "name"


Policy = Annotated[
    Annotated[Literal[POLICY_NAMES], Tag("name")]  # type: ignore[valid-type]
    | Annotated[str, Field(pattern=rf"^({'|'.join(LEARNED_KINDS)}):.+$"), Tag("path")],
    Discriminator(_policy_form),
    Field(
        description="a fixed controller by name or a learned agent KIND:PATH, as --policy "
        "takes them (" + "|".join(LEARNED_KINDS) + ")"
    ),
]
#: a run names its policy by exactly one of these keys
POLICY_KEYS: tuple[str, ...] = ("policy", "factory", "sb3")


def _set_by_evaluate(key: str) -> str:
    if key in RUNNER_ENV_ARGS:
        raise PydanticCustomError(
            "runner_arg",
            "evaluate sets {key}: one env per seed, played once to the scenario's duration",
            {"key": key},
        )
    return key


class Run(FileModel):
    """One run of a scenario: a policy (by exactly one of policy, factory, sb3), its label and
    settings, options of its own."""

    model_config = ConfigDict(
        json_schema_extra={"oneOf": [{"required": [key]} for key in POLICY_KEYS]}
    )

    label: str = Field(
        None,
        pattern=r"\S",
        description="the run's name in tables and figures, unique in its scenario; default: "
        "what --policy calls it (the controller's name, kind:<file stem> for an agent)",
    )
    policy: Policy = None
    factory: str = Field(
        None,
        pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$",
        description="module:callable: an importable policy object (SB3's predict), or a "
        "zero-argument callable returning one; checked against the scenario's env",
    )
    sb3: str = Field(
        None,
        pattern=r"^[^:]+:.+$",
        description="ALGO:PATH: a plain Stable-Baselines3 zip on the torque env, ALGO one of "
        + ", ".join(CONFIGS)
        + " in any case; checked against the scenario's env",
    )
    overrides: dict[str, Any] = Field(
        {},
        description="a fixed controller's settings as written, checked by make_policy (keys: "
        "ACCEPTED_OVERRIDES; units: docs/controllers.md); other policies take none",
    )
    env_options: ResetOptions = Field(
        {}, description="reset options of this run only, on top of the scenario's"
    )

    @model_validator(mode="after")
    def _one_policy(self) -> Run:
        given = [key for key in POLICY_KEYS if key in self.model_fields_set]
        if len(given) != 1:
            raise PydanticCustomError(
                "one_policy",
                "needs exactly one of {keys}; it has {given}",
                {"keys": ", ".join(POLICY_KEYS), "given": ", ".join(given) or "none"},
            )
        return self


class ScenarioEntry(FileModel):
    """A scenario: the env, its options, the episodes' length and seeds, the runs."""

    name: str = Field(
        pattern=NAME_PATTERN,
        description="unique in the study; it names files in the run folder",
    )
    description: str = Field("", description="one paragraph for report.md and summary.json")
    env_id: Literal[ENV_IDS] = Field(  # type: ignore[valid-type]
        _DEFAULT["env_id"], description="the env every episode plays"
    )
    env_kwargs: dict[Annotated[str, AfterValidator(_set_by_evaluate)], Any] = Field(
        {},
        description="keyword arguments of the env's constructor, checked by it (not "
        + ", ".join(RUNNER_ENV_ARGS)
        + ": evaluate sets them)",
    )
    reset_options: ResetOptions = Field({}, description="reset options of every run")
    duration: float = Field(_DEFAULT["duration"], gt=0, description="episode length (s, > 0)")
    n_seeds: int = Field(
        _DEFAULT["n_seeds"], ge=1, le=MAX_SEEDS, description="episodes per run (seeds)"
    )
    seed_base: int = Field(
        _DEFAULT["seed_base"], ge=0, description="episode seeds: seed_base, seed_base + 1, ..."
    )
    period: float | None = Field(
        _DEFAULT["period"],
        gt=0,
        description="the reference's period (s, > 0) of the transient and last-period "
        "metrics; null: the whole episode",
    )
    event_time: float | None = Field(
        _DEFAULT["event_time"],
        ge=0,
        description="a sudden plant change (s, >= 0): the *_after_event metrics; null: none",
    )
    keep_traces: int = Field(
        _DEFAULT["keep_traces"], ge=0, description="episodes per run whose traces are saved"
    )
    runs: list[Run] = Field(min_length=1, description="what plays the episodes")


class StudyFile(FileModel):
    """A study file: a non-empty list of scenarios."""

    scenarios: list[ScenarioEntry] = Field(min_length=1, description="the scenarios")


def file_json_schema() -> dict[str, Any]:
    """The JSON Schema of a study file."""
    return StudyFile.model_json_schema()
