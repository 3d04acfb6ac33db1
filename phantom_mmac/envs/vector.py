"""``PhantomTrackingVectorEnv``: N plants stepped by one compiled call, as a Gymnasium VectorEnv.

``gym.make_vec("PhantomTracking-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds it. Env i seeded with ``seed + i`` produces the same numbers as a single
``PhantomTrackingEnv`` reset with that seed. Autoreset follows Gymnasium's modes: ``next_step``
(default: the step after an episode ends returns the reset observation, reward 0) or
``same_step`` (the reset observation comes at once; the last one is in ``info["final_obs"]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from phantom_mmac.envs.tracking import build_core, episode_seed, spaces_for


class PhantomTrackingVectorEnv(VectorEnv):
    """The tracking task over ``num_envs`` plants; keyword arguments are those of the single env."""

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        mode = modes.get(autoreset_mode, autoreset_mode)  # the enum itself, or its snake name
        if mode not in modes.values():
            raise ValueError(
                f"autoreset_mode must be 'next_step' or 'same_step', got {autoreset_mode!r}"
            )
        if render_mode is not None:
            raise ValueError("the vector env does not render; render a single PhantomTrackingEnv")
        self.num_envs = int(num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self._core = build_core(self.num_envs, max_episode_steps=max_episode_steps, **kwargs)
        self.single_observation_space, self.single_action_space = spaces_for(self._core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.dt = self._core.plant.config.dt
        self._seqs: list[np.random.SeedSequence | None] = [None] * self.num_envs
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._options: dict[str, Any] | None = None

    @property
    def core(self):
        return self._core

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs; ``seed`` an int (env i gets ``seed + i``) or one seed per env."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds")
        super().reset(seed=seeds[0])
        for i, s in enumerate(seeds):
            if s is not None or self._seqs[i] is None:
                self._seqs[i] = episode_seed(s, self.np_random)
        self._options = options
        index = np.arange(self.num_envs)
        obs, info = self._reset_index(index)
        self._needs_reset[:] = False
        return obs, self._with_masks(info)

    def _reset_index(self, index: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        self._core.reset_envs(index, [self._seqs[i].spawn(1)[0] for i in index], self._options)
        obs, ref = self._core.observe(index)
        return obs, self._core.reset_info(index, ref)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._core.validate_action(actions)
        obs, reward, terminated, truncated, info = self._core.step(a)
        mode = self.metadata["autoreset_mode"]
        if mode is AutoresetMode.NEXT_STEP:
            idx = np.flatnonzero(self._needs_reset)
            if idx.size:
                obs[idx], reset_info = self._reset_index(idx)
                reward[idx] = 0.0
                terminated[idx] = False
                truncated[idx] = False
                for key, value in reset_info.items():
                    info[key][idx] = value
                for key in ("tracking_cost", "torque_cost"):
                    info[key][idx] = 0.0
                if "termination_reason" in info:
                    info["termination_reason"][idx] = ""
            self._needs_reset = terminated | truncated
        else:
            idx = np.flatnonzero(terminated | truncated)
            if idx.size:
                final_obs = np.full(self.num_envs, None, dtype=object)
                final_info = np.full(self.num_envs, None, dtype=object)
                for i in idx:
                    final_obs[i] = obs[i].copy()
                    final_info[i] = {k: np.copy(v[i]) for k, v in info.items()}
                obs[idx], reset_info = self._reset_index(idx)
                for key, value in reset_info.items():
                    info[key][idx] = value
                info["final_obs"] = final_obs
                info["final_info"] = final_info
        return obs, reward, terminated, truncated, self._with_masks(info)

    def _with_masks(self, info: dict[str, Any]) -> dict[str, Any]:
        # Gymnasium's vector info convention: every key k has a boolean mask "_k".
        everywhere = np.ones(self.num_envs, dtype=bool)
        out = dict(info)
        for key, value in info.items():
            if key == "termination_reason":
                out["_" + key] = value != ""
            elif key in ("final_obs", "final_info"):
                out["_" + key] = np.array([v is not None for v in value], dtype=bool)
            else:
                out["_" + key] = everywhere
        return out
