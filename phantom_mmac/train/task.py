"""Batched tasks: N envs stepped together by array code, the one implementation behind both a
single Gymnasium env (N = 1, :class:`TaskEnv`) and the SB3 VecEnv
(:class:`~phantom_mmac.train.vec_env.TaskVecEnv`), so the two give the same numbers.

A task holds one root seed per env, exactly like ``PhantomTrackingEnv``: ``seed`` sets it
(:class:`numpy.random.SeedSequence` of the integer) and every new episode of that env spawns
the next child of it. Env i seeded with s therefore plays the same episodes as a single env
reset with ``seed=s`` and then reset without a seed.

No torch here: the registered Gymnasium ids import this module.
"""

from __future__ import annotations

import dataclasses
import inspect
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from phantom_mmac._validate import integer
from phantom_mmac.envs.core import TrackingCore
from phantom_mmac.envs.tracking import (
    ArmFrames,
    EpisodeLengthSpec,
    build_core,
    check_render_mode,
    frame_rate,
    spaces_for,
)


@dataclasses.dataclass
class TaskStep:
    """One step of all N envs of a task.

    ``obs (N, …)`` (after the autoreset, if any), ``reward (N,)`` float64, ``terminated`` and
    ``truncated`` bool ``(N,)``, ``info``: arrays with one row per env (see the task), and
    ``final_obs (N, …)`` or None: the last observation of the episodes that ended in this step
    (rows of envs that did not end are unspecified); None when nothing ended or without autoreset.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, np.ndarray]
    final_obs: np.ndarray | None = None


class BatchedTask(ABC):
    """N envs of one task. Subclasses set ``observation_space``, ``action_space`` (of one env),
    ``dt`` [s], and implement :meth:`reset` and :meth:`step`."""

    observation_space: gym.spaces.Space
    action_space: gym.spaces.Space
    dt: float
    render_mode: str | None = None  # tasks do not render (SB3 asks every VecEnv)

    def __init__(self, num_envs: int) -> None:
        self.num_envs = integer("num_envs", num_envs)

    @abstractmethod
    def seed(self, seeds: Sequence[int | None]) -> None:
        """Set the root seed of every env whose entry is an int; None leaves that env's."""

    @abstractmethod
    def reset(self, options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start a new episode in every env: ``(obs (N, …), info arrays)``."""

    @abstractmethod
    def step(self, actions: Any, autoreset: bool = False) -> TaskStep:
        """One control period of all envs. With ``autoreset`` an env whose episode ended starts
        the next one at once (without reset options) and its last observation goes to
        ``final_obs``; without, the caller resets."""

    @property
    def tracking_core(self) -> TrackingCore:
        """The batched tracking task these envs run on (episode length, rendering)."""
        return self.tracking.core

    @property
    def episode_steps(self) -> int | None:
        """Steps of this task in one episode (None: unbounded): the tracking task's."""
        return self.tracking_core.max_steps

    def metadata(self) -> dict[str, Any]:
        """What a saved agent of this task records next to the model to rebuild its inputs
        (JSON-able; subclasses add theirs): control period ``dt`` [s], observation size."""
        return {"dt": self.dt, "obs_dim": int(np.prod(self.observation_space.shape))}


class TrackingTask(BatchedTask):
    """``PhantomTracking-v1`` over N plants (keyword arguments are that env's), with the seeding
    of :class:`~phantom_mmac.envs.tracking.PhantomTrackingEnv`. Info arrays: the env's truth
    (``q``, ``dq``, ``tau``, ``theta``, ``tracking_error``, ``t``), after a step also
    ``tracking_cost``, ``torque_cost`` and, when some env terminated, ``termination_reason``."""

    def __init__(self, num_envs: int = 1, **env_kwargs: Any) -> None:
        super().__init__(num_envs)
        self.core = build_core(self.num_envs, **env_kwargs)
        self.observation_space, self.action_space = spaces_for(self.core)
        self.dt = self.core.plant.config.dt
        self._roots: list[np.random.SeedSequence | None] = [None] * self.num_envs

    @property
    def tracking_core(self) -> TrackingCore:
        return self.core

    def seed(self, seeds: Sequence[int | None]) -> None:
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds (int or None), got {len(seeds)}")
        for i, s in enumerate(seeds):
            if s is not None:
                self._roots[i] = np.random.SeedSequence(int(s))

    def start(
        self, index: np.ndarray, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """New episodes in envs ``index``: their ``(obs (k, 12), info arrays (k, …))``."""
        children = []
        for i in index:
            if self._roots[i] is None:  # never seeded: fresh OS entropy, like gymnasium
                self._roots[i] = np.random.SeedSequence()
            children.append(self._roots[i].spawn(1)[0])
        self.core.reset_envs(index, children, options)
        obs, ref = self.core.observe(index)
        return obs, self.core.reset_info(index, ref)

    def reset(self, options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        return self.start(np.arange(self.num_envs), options)

    def step(self, actions: Any, autoreset: bool = False) -> TaskStep:
        a = self.core.validate_action(actions)
        obs, reward, terminated, truncated, info = self.core.step(a)
        result = TaskStep(obs, reward, terminated, truncated, info)
        done = np.flatnonzero(terminated | truncated)
        if autoreset and done.size:
            result.final_obs = obs.copy()
            obs[done], _ = self.start(done)
        return result


def argument_defaults(*functions: Any) -> dict[str, Any]:
    """Keyword defaults of ``functions`` (later ones win), for type-checking config files."""
    out: dict[str, Any] = {}
    for function in functions:
        for name, p in inspect.signature(function).parameters.items():
            if p.default is not inspect.Parameter.empty:
                out[name] = p.default
    return out


def info_rows(info: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
    """Per-env info dicts from a task's info arrays, as the single env returns them: scalars
    as Python floats, vectors as arrays (row views), ``termination_reason`` only where set."""
    keys = [key for key in info if key != "termination_reason"]
    # tolist() turns a whole column into Python floats in one call
    columns = [info[k].tolist() if info[k].ndim == 1 else list(info[k]) for k in keys]
    rows = [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]
    for row, reason in zip(rows, info.get("termination_reason", ()), strict=False):
        if reason:
            row["termination_reason"] = reason
    return rows


class TaskEnv(EpisodeLengthSpec, gym.Env):
    """A single Gymnasium env over a :class:`BatchedTask` of one env (subclasses set
    ``task_class``; keyword arguments go to it). Seeding as ``PhantomTrackingEnv``; renders the
    arm as it does (``render_mode="rgb_array"``)."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 200}
    task_class: type[BatchedTask]

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self.task = self.task_class(1, **kwargs)
        self.observation_space = self.task.observation_space
        self.action_space = self.task.action_space
        self.dt = self.task.dt
        self.metadata = {**type(self).metadata, "render_fps": frame_rate(self.dt)}
        self._seeded = False
        self._started = False
        self._frames = ArmFrames(self.task.tracking_core) if render_mode else None

    def _episode_steps(self) -> int | None:
        return self.task.episode_steps

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            root = seed if seed is not None else int(self.np_random.integers(2**63))
            self.task.seed([root])
            self._seeded = True
        obs, info = self.task.reset(options)
        self._started = True
        return obs[0], info_rows(info)[0]

    def render(self) -> np.ndarray | None:
        if self._frames is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        return self._frames.draw_all()[0]

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise RuntimeError(f"{type(self).__name__}.step() before reset(): call reset() first")
        step = self.task.step(np.asarray(action)[None], autoreset=False)
        return (
            step.obs[0],
            float(step.reward[0]),
            bool(step.terminated[0]),
            bool(step.truncated[0]),
            info_rows(step.info)[0],
        )
