"""An SB3 ``VecEnv`` over a batched task: N plants per call instead of N Python envs.

Stable-Baselines3 does not accept Gymnasium vector envs; :class:`TaskVecEnv` speaks SB3's
protocol over a :class:`~phantom_mmac.train.task.BatchedTask` stepped as one batch:
``reset()`` returns the observations only; ``step_wait()`` returns
``(obs, rewards float32, dones, infos)`` with SB3's autoreset (the next episode starts in the
same step; ``infos[i]["terminal_observation"]`` holds the last observation and
``infos[i]["TimeLimit.truncated"]`` whether the episode was cut by time). Seeds from
``seed(s)`` (env i gets s + i) and options from ``set_options`` apply at the next ``reset()``
only, as in ``DummyVecEnv``; with the same seeds the numbers equal those of a ``DummyVecEnv``
of single envs bit for bit (observations, rewards, dones, infos).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from phantom_mmac.train.residual import ResidualTask
from phantom_mmac.train.task import BatchedTask, TrackingTask, info_rows


class TaskVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``task`` (all its ``task.num_envs`` envs).

    ``get_attr``/``set_attr``/``env_method`` act on the one task object (the attribute is the
    same for every env index); ``env_is_wrapped`` is False (no Gymnasium wrappers inside).
    """

    def __init__(self, task: BatchedTask) -> None:
        self.task = task
        super().__init__(task.num_envs, task.observation_space, task.action_space)
        self._obs_dtype = task.observation_space.dtype
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        options = self._options[0]
        if any(o != options for o in self._options[1:]):
            raise ValueError("TaskVecEnv: all envs must get the same reset options")
        self.task.seed(self._seeds)
        obs, info = self.task.reset(options or None)
        self.reset_infos = info_rows(info)
        self._reset_seeds()
        self._reset_options()
        return obs.astype(self._obs_dtype, copy=False)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        step = self.task.step(self._actions, autoreset=True)
        self._actions = None
        dones = step.terminated | step.truncated
        infos = info_rows(step.info)
        for info, cut in zip(infos, (step.truncated & ~step.terminated).tolist(), strict=True):
            info["TimeLimit.truncated"] = cut
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = step.final_obs[i].astype(self._obs_dtype)
        return (
            step.obs.astype(self._obs_dtype, copy=False),
            step.reward.astype(np.float32),
            dones,
            infos,
        )

    def close(self) -> None:
        """Nothing to release (no subprocesses, no renderer)."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.task, attr_name)
        return [value] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if indices is not None and len(self._get_indices(indices)) != self.num_envs:
            raise ValueError("TaskVecEnv.set_attr sets the attribute of all envs (one task)")
        setattr(self.task, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        if indices is not None and len(self._get_indices(indices)) != self.num_envs:
            raise ValueError("TaskVecEnv.env_method calls the method once, on all envs (one task)")
        return [getattr(self.task, method_name)(*method_args, **method_kwargs)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices: VecEnvIndices) -> Sequence[int]:
        return list(super()._get_indices(indices))


def tracking_vec_env(num_envs: int, seed: int | None = None, **env_kwargs: Any) -> TaskVecEnv:
    """``PhantomTracking-v1`` over ``num_envs`` plants as an SB3 VecEnv (seeded if ``seed``)."""
    venv = TaskVecEnv(TrackingTask(num_envs, **env_kwargs))
    if seed is not None:
        venv.seed(seed)
    return venv


def residual_vec_env(num_envs: int, seed: int | None = None, **env_kwargs: Any) -> TaskVecEnv:
    """``PhantomResidual-v1`` over ``num_envs`` plants as an SB3 VecEnv (seeded if ``seed``)."""
    venv = TaskVecEnv(ResidualTask(num_envs, **env_kwargs))
    if seed is not None:
        venv.seed(seed)
    return venv
