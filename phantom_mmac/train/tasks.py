"""The trainable tasks, by name: what ``phantom-mmac train --task NAME`` builds.

A task is one :class:`TaskSpec` entry of :data:`TASKS`; a saved agent of a task is rebuilt as
a policy by :mod:`phantom_mmac.train.agents`.

Torch-free: Stable-Baselines3 is imported only inside the functions that need it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from phantom_mmac.envs.plant import PlantConfig
from phantom_mmac.envs.tracking import build_core
from phantom_mmac.train import RESIDUAL_ENV_ID
from phantom_mmac.train.residual import OBS_LAYOUT as RESIDUAL_OBS_LAYOUT
from phantom_mmac.train.residual import ResidualTask
from phantom_mmac.train.switching import ENV_ID as SWITCHING_ENV_ID
from phantom_mmac.train.switching import OBS_LAYOUT as SWITCHING_OBS_LAYOUT
from phantom_mmac.train.switching import SwitchingTask
from phantom_mmac.train.task import BatchedTask, argument_defaults


class TrainError(ValueError):
    """Bad input to training or loading (config, task, checkpoint, model file); the message is
    one line naming the problem (the CLI prints it and exits with status 2)."""


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """How to build, describe and reload one trainable task.

    Attributes:
        name: the ``--task`` name.
        env_id: the Gymnasium id of its single env.
        obs_layout: version tag of its observation layout (stored with every saved agent).
        discrete: whether its action space is discrete (which algorithms apply).
        make_task: ``(num_envs, **env_kwargs) -> BatchedTask``; the task's ``metadata()``
            is stored with every saved agent, for :mod:`phantom_mmac.train.agents` to rebuild
            it.
        baseline_name: what the zero-information agent of :meth:`baseline_action` is, for the
            final evaluation's comparison (e.g. "base controller").
        baseline_action: ``(n_envs) -> actions (n_envs, …)``: the action that leaves the base
            behaviour unchanged (zero residual), or None for no baseline.
        env_defaults: ``() -> {argument: default}`` of the env's keyword arguments, to check
            the types of a config's ``env`` section before anything is built.
    """

    name: str
    env_id: str
    obs_layout: str
    discrete: bool
    make_task: Callable[..., BatchedTask]
    baseline_name: str | None = None
    baseline_action: Callable[[int], np.ndarray] | None = None
    env_defaults: Callable[[], Mapping[str, Any]] = dict


RESIDUAL_TASK = TaskSpec(
    name="residual",
    env_id=RESIDUAL_ENV_ID,
    obs_layout=RESIDUAL_OBS_LAYOUT,
    discrete=False,
    make_task=ResidualTask,
    baseline_name="base controller (zero residual)",
    baseline_action=lambda n: np.zeros((n, 3), dtype=np.float32),
    env_defaults=lambda: argument_defaults(PlantConfig, build_core, ResidualTask),
)

SWITCHING_TASK = TaskSpec(
    name="switching",
    env_id=SWITCHING_ENV_ID,
    obs_layout=SWITCHING_OBS_LAYOUT,
    discrete=True,
    make_task=SwitchingTask,
    baseline_name="CAC (keep at every decision)",
    baseline_action=lambda n: np.zeros(n, dtype=np.int64),
    env_defaults=lambda: argument_defaults(PlantConfig, build_core, SwitchingTask),
)

TASKS: dict[str, TaskSpec] = {"residual": RESIDUAL_TASK, "switching": SWITCHING_TASK}


def get_task(name: str) -> TaskSpec:
    """The :class:`TaskSpec` of ``name``; :class:`TrainError` if unknown."""
    if name not in TASKS:
        raise TrainError(f"unknown task {name!r}; known: {', '.join(TASKS)}")
    return TASKS[name]
