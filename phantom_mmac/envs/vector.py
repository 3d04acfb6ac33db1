"""``PhantomTrackingVectorEnv``: N plants stepped by one compiled call, as a Gymnasium VectorEnv
(its docstring is the specification: spaces, reward, autoreset, arguments, version history)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from phantom_mmac.envs.core import TrackingCore
from phantom_mmac.envs.episode import EpisodeSeeds
from phantom_mmac.envs.tracking import (
    ArmFrames,
    EpisodeLengthSpec,
    build_core,
    check_render_mode,
    episode_seed,
    frame_rate,
    spaces_for,
)

AUTORESET_MODES = {
    "same_step": AutoresetMode.SAME_STEP,
    "next_step": AutoresetMode.NEXT_STEP,
    "disabled": AutoresetMode.DISABLED,
}


class PhantomTrackingVectorEnv(EpisodeLengthSpec, VectorEnv):
    r"""``PhantomTracking-v1`` over ``num_envs`` plants, stepped by one compiled call.

    ## Description
    The task of :class:`~phantom_mmac.envs.tracking.PhantomTrackingEnv` (the same plant,
    reference, reward and episode end) for N envs at once, the batch axis first:
    ``gym.make_vec("PhantomTracking-v1", num_envs=N, vectorization_mode="vector_entry_point")``
    builds it (``PhantomTrackingRandomized-v1`` with ``randomize=True``). The same functions run
    for n = 1 and n = N, so env i seeded with ``seed + i`` produces the same numbers as a
    single ``PhantomTrackingEnv`` reset with that seed, to the bit. From 256 envs on, the plant
    step runs in parallel over numba's threads.

    ## Action Space
    ``Box(-tau_max, tau_max, (N, 3), float64)``: row i the joint torques [N·m] of env i, as the
    single env's action (``single_action_space`` is its ``(3,)`` box).

    ## Observation Space
    ``Box(-inf, inf, (N, 12), float64)``: row i the single env's encoder-only observation
    ``[q_enc, q_des, dq_des, ddq_des]`` (``single_observation_space``).

    ## Rewards
    ``(N,)`` float64, env i's reward as the single env's (``min(Σ_j (e_j / error_scale)², c_max)
    + torque_weight · Σ_j (τ_j / τ_max,j)²`` negated, and the terminal cost of a divergence).
    ``info`` holds the single env's keys as arrays with one row per env (``q (N, 3)``, ``dq``,
    ``tau``, ``theta (N, 8)``, ``tracking_error``, ``t (N,)``, ``tracking_cost``,
    ``torque_cost``, ``terminal_cost``, ``termination_reason`` when an env terminated: ``""``
    for the others), each key ``k`` with Gymnasium's boolean mask ``"_k"``.

    ## Starting State
    As the single env's, per env: ``reset(seed=s)`` seeds env i with ``s + i`` (or takes a list
    of N seeds), and ``reset(options=...)`` takes the single env's options for every env reset.
    ``options={"reset_mask": mask}`` (bool ``(N,)``) resets only the envs of ``mask`` (after
    the first reset, which starts all); the others keep their state and return their last
    observation (their encoders are not read again, so noisy ones draw nothing).

    ## Episode End
    Per env, as the single env's: terminated on divergence, truncated after ``duration`` or
    ``max_episode_steps``. What follows depends on ``autoreset_mode``:

    - ``same_step`` (default): an env whose episode ends is reset in the same step; the returned
      observation is the new episode's first, the last one is in ``info["final_obs"]`` (an object
      array, None for the envs that go on) and its info in ``info["final_info"]`` (Gymnasium's
      layout: a dict of arrays over all envs, each key ``k`` with its mask ``"_k"``). This is
      SB3's convention, so the loop ``episode_start = terminated | truncated`` (of the previous
      step) gives a stateful controller every episode exactly as a fresh single env does.
    - ``next_step``: the step after an episode ends only resets that env (its action is ignored,
      reward 0) and returns the new episode's first observation. A stateful controller then
      needs ``episode_start`` on the observation that step returns: ``episode_start = done`` of
      the step *before* the previous one.
    - ``disabled``: nothing is reset by ``step``; the caller resets ended envs with
      ``reset(options={"reset_mask": mask})`` before stepping again (``step`` raises
      ``RuntimeError`` until then).

    ## Arguments
    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `num_envs` | **int** | `1` | N, the plants simulated together, ≥ 1 |
    | `max_episode_steps` | **int or None** | `None` | a limit [steps] shorter than `duration` |
    | `autoreset_mode` | **AutoresetMode or str** | `AutoresetMode.SAME_STEP` | see Episode End |
    | `render_mode` | **str or None** | `None` | `"rgb_array"`: one frame per env |
    | `**kwargs` | | | every other argument of `PhantomTracking-v1`, with its default |

    ``autoreset_mode`` also takes the names ``"same_step"``, ``"next_step"`` and
    ``"disabled"``. ``render()`` then returns a tuple of N RGB frames ``(H, W, 3)`` uint8, each
    the single env's drawing. The other arguments are the table of
    :class:`~phantom_mmac.envs.tracking.PhantomTrackingEnv` (all of it but ``render_mode``,
    whose ``"human"`` the vector env does not offer).

    ## Version History
    The id is ``PhantomTracking-v1``'s (its Version History); for this class:

    * v1: the plant's portable math (as ``PhantomTracking-v1``'s); every lane equals a
      single env bit for bit at every batch size.
    * v0: ``next_step`` and ``same_step`` autoreset, later ``same_step`` by default,
      ``disabled`` and ``render_mode="rgb_array"``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.SAME_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        mode = AUTORESET_MODES.get(autoreset_mode, autoreset_mode)  # the enum, or its name
        if mode not in AUTORESET_MODES.values():
            raise ValueError(
                f"autoreset_mode must be one of {list(AUTORESET_MODES)}, got {autoreset_mode!r}"
            )
        check_render_mode(render_mode, ("rgb_array",))
        self.num_envs = int(num_envs)
        self._core = build_core(self.num_envs, max_episode_steps=max_episode_steps, **kwargs)
        self.dt = self._core.plant.config.dt
        self.metadata = {
            "autoreset_mode": mode,
            "render_modes": ["rgb_array"],
            "render_fps": frame_rate(self.dt),
        }
        self.render_mode = render_mode
        self._frames = ArmFrames(self._core) if render_mode else None
        self.single_observation_space, self.single_action_space = spaces_for(self._core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeds = EpisodeSeeds(self.num_envs)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._options: dict[str, Any] | None = None
        self._started = False
        self._last_obs: np.ndarray | None = None  # see _remember

    @property
    def autoreset_mode(self) -> AutoresetMode:
        """How ended episodes restart (Episode End in the class docstring)."""
        return self.metadata["autoreset_mode"]

    def _episode_steps(self) -> int | None:
        return self._core.max_steps

    @property
    def core(self) -> TrackingCore:
        """The batched task (n = ``num_envs``) behind the env: plant, references, costs."""
        return self._core

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs, or those of ``options["reset_mask"]`` ``(num_envs,)`` bool; ``seed``
        an int (env i gets ``seed + i``) or one seed per env."""
        options = dict(options) if options else {}
        mask = self._reset_mask(options.pop("reset_mask", None))
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds")
        super().reset(seed=seeds[0])
        # the first reset starts every env; a later one those of the mask (with their seeds)
        index = np.flatnonzero(mask) if self._started else np.arange(self.num_envs)
        for i in index:
            if seeds[i] is not None or not self._seeds.has_root(i):
                self._seeds.reseed(i, episode_seed(seeds[i], self.np_random))
        self._options = options or None
        obs, info = self._reset_index(index)
        self._needs_reset[index] = False
        self._started = True
        if index.size < self.num_envs:  # a partial reset: the others' last observation
            others = np.flatnonzero(~mask)
            full = np.empty((self.num_envs, obs.shape[1]))
            full[index] = obs
            if self._last_obs is None:  # no encoder was noisy: reading the others draws nothing
                full[others] = self._core.observe(others)[0]
            else:
                full[others] = self._last_obs[others]
            obs = full
            info = {k: _scatter(self.num_envs, index, v) for k, v in info.items()}
        return self._remember(obs), self._with_masks(info)

    def _remember(self, obs: np.ndarray) -> np.ndarray:
        """``obs``, kept for a later partial reset if some encoder is noisy: reading the envs
        it does not reset again would draw from their noise streams (without noise, reading
        again gives the same observation, and nothing is kept)."""
        self._last_obs = obs.copy() if self._core.plant.has_noise else None
        return obs

    def _reset_mask(self, mask: Any) -> np.ndarray:
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        m = np.asarray(mask)
        if m.dtype != np.bool_ or m.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), "
                f"got {m.dtype} {m.shape}"
            )
        return m

    def _reset_index(self, index: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        self._core.reset_envs(index, self._seeds.next(index), self._options)
        obs, ref = self._core.observe(index)
        return obs, self._core.reset_info(index, ref)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply joint torques ``actions (num_envs, 3)`` [N·m] for one control period:
        ``(observations (num_envs, 12), rewards, terminations, truncations (num_envs,),
        info)``, each env as the single env's step, ended envs reset by the autoreset mode."""
        if not self._started:
            raise RuntimeError("PhantomTrackingVectorEnv.step() before reset(): call reset()")
        mode = self.metadata["autoreset_mode"]
        if mode is AutoresetMode.DISABLED and self._needs_reset.any():
            ended = np.flatnonzero(self._needs_reset).tolist()
            raise RuntimeError(
                f"envs {ended} ended their episodes (autoreset_mode=disabled): reset them with "
                "reset(options={'reset_mask': mask}) first"
            )
        a = self._core.validate_action(actions)
        obs, reward, terminated, truncated, info = self._core.step(a)
        if mode is AutoresetMode.NEXT_STEP:
            if self._needs_reset.any():  # rare: the common step pays one check
                idx = np.flatnonzero(self._needs_reset)
                obs[idx], reset_info = self._reset_index(idx)
                reward[idx] = 0.0
                terminated[idx] = False
                truncated[idx] = False
                for key, value in reset_info.items():
                    info[key][idx] = value
                for key in ("tracking_cost", "torque_cost", "terminal_cost"):
                    info[key][idx] = 0.0
                if "termination_reason" in info:
                    info["termination_reason"][idx] = ""
            self._needs_reset = terminated | truncated
        elif mode is AutoresetMode.SAME_STEP:
            done = terminated | truncated
            if done.any():
                idx = np.flatnonzero(done)
                final_obs = np.full(self.num_envs, None, dtype=object)
                # each ended env's row, an array of its own (rows of one copy: no Python loop)
                final_obs[idx] = list(obs[idx])
                # Gymnasium's layout: the ended episodes' info as arrays over all envs, each key
                # with its mask (what SyncVectorEnv builds env by env, here in one copy per key)
                ended = np.zeros(self.num_envs, dtype=bool)
                ended[idx] = True
                final_info = {k: np.copy(v) for k, v in info.items()}
                final_info.update({"_" + k: ended for k in info})
                obs[idx], reset_info = self._reset_index(idx)
                for key, value in reset_info.items():
                    info[key][idx] = value
                info["final_obs"] = final_obs
                info["final_info"] = final_info
        else:
            self._needs_reset = terminated | truncated
        return self._remember(obs), reward, terminated, truncated, self._with_masks(info)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame ``(H, W, 3)`` uint8 per env (``render_mode="rgb_array"``)."""
        if self._frames is None:
            return None
        return self._frames.draw_all()

    def close_extras(self, **kwargs: Any) -> None:
        """Close the rendering's figure, if one is open (called by ``close``)."""
        if self._frames is not None:
            self._frames.close()

    def _with_masks(self, info: dict[str, Any]) -> dict[str, Any]:
        # Gymnasium's vector info convention: every key k has a boolean mask "_k", all true
        # but for the keys of some envs only (their masks replace the first ones in place)
        everywhere = np.ones(self.num_envs, dtype=bool)
        out = dict(info)
        for key in info:
            out["_" + key] = everywhere
        if "termination_reason" in info:
            out["_termination_reason"] = info["termination_reason"] != ""
        if "final_obs" in info:
            out["_final_obs"] = np.array([v is not None for v in info["final_obs"]], dtype=bool)
        if "final_info" in info:
            out["_final_info"] = info["final_info"]["_q"]
        return out


def _scatter(n: int, index: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` of envs ``index`` in an array of n rows (zeros, or "" for strings, elsewhere)."""
    out = np.zeros((n, *values.shape[1:]), dtype=values.dtype)
    out[index] = values
    return out
