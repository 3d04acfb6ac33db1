"""``PhantomResidual-v1``: learn a small torque added to a fixed controller's.

:class:`PhantomResidualEnv` (its docstring is the env's specification: spaces, reward, starting
state, episode end, arguments, version history) and the batched task behind it
(:class:`ResidualTask`, what SB3 trains on through :mod:`phantom_mmac.train.vec_env`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from phantom_mmac._validate import real_array, real_scalar
from phantom_mmac.envs.core import ERROR_SCALE
from phantom_mmac.envs.observation import DDQ_DES, DQ_DES, Q_DES, Q_ENC
from phantom_mmac.policies import TAU_LIMITS, Policy, make_policy
from phantom_mmac.policies.presets import THETA_BOUND
from phantom_mmac.train.task import BatchedTask, TaskEnv, TaskStep, TrackingTask

OBS_LAYOUT = "residual-v1"
OBS_DIM = 29
OBS_CLIP = 100.0
DEFAULT_BASE = "mm_instant"
DEFAULT_RESIDUAL_BOUND = 0.05  # N·m per joint
DEFAULT_RESIDUAL_WEIGHT = 0.1

VELOCITY_ERROR_SCALE = 0.1  # rad/s
REFERENCE_ACCELERATION_SCALE = 4.0  # rad/s²: the peak of the paper's filtered square wave
_SCALE = np.concatenate(
    [
        np.full(3, ERROR_SCALE),
        np.full(3, VELOCITY_ERROR_SCALE),
        np.ones(9),
        np.full(3, REFERENCE_ACCELERATION_SCALE),
        TAU_LIMITS,
        THETA_BOUND,
    ]
)


def residual_observation(
    obs: np.ndarray, tau_base: np.ndarray, diagnostics: Mapping[str, np.ndarray]
) -> np.ndarray:
    """The agent's observation ``(n, 29)`` float32 (layout: :class:`PhantomResidualEnv`) from the
    tracking observation ``obs (n, 12)``, the base torque ``tau_base (n, 3)`` [N·m] and the base
    policy's ``diagnostics()`` after that step (``dq_hat``, ``theta_hat``; NaN read as 0)."""
    raw = np.empty((obs.shape[0], OBS_DIM))
    raw[:, 0:3] = obs[:, Q_ENC] - obs[:, Q_DES]
    raw[:, 3:6] = diagnostics["dq_hat"] - obs[:, DQ_DES]
    raw[:, 6:9] = obs[:, Q_ENC]
    raw[:, 9:12] = obs[:, Q_DES]
    raw[:, 12:15] = obs[:, DQ_DES]
    raw[:, 15:18] = obs[:, DDQ_DES]
    raw[:, 18:21] = tau_base
    raw[:, 21:29] = diagnostics["theta_hat"]
    raw /= _SCALE
    raw[np.isnan(raw)] = 0.0
    return np.clip(raw, -OBS_CLIP, OBS_CLIP).astype(np.float32)


def as_residual_bound(value: Any) -> np.ndarray:
    """The residual bound as ``(3,)`` float64 [N·m] from a scalar or 3 numbers, all > 0."""
    arr = real_array("residual_bound", value, [(), (3,)], positive=True)
    return np.broadcast_to(arr, (3,)).copy()


def validate_residual_action(action: Any, n: int) -> np.ndarray:
    """The residual action as ``(n, 3)`` float64 clipped to [−1, 1]; ValueError if malformed."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (n, 3):
        raise ValueError(f"residual action must have shape ({n}, 3) in [-1, 1], got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"residual action must be finite, got {a}")
    return np.clip(a, -1.0, 1.0)


def make_base_policy(name: str, dt: float, overrides: Mapping[str, Any] | None) -> Policy:
    """The base controller ``name`` with ``overrides`` (``ValueError`` naming a bad one)."""
    if not isinstance(name, str):
        raise ValueError(f"base must be a policy name, got {name!r}")
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ValueError(f"base_overrides must be a mapping, got {overrides!r}")
    return make_policy(name, dt=dt, **dict(overrides or {}))


class ResidualTask(BatchedTask):
    """The residual task over N plants (spaces, reward: :class:`PhantomResidualEnv`).

    Args:
        num_envs: N.
        base: name of the fixed base controller.
        base_overrides: keyword overrides of the base controller (see ``make_policy``).
        residual_bound: b [N·m], scalar or (3,).
        residual_weight: penalty weight on Σ a², ≥ 0.
        randomize: plant randomization (default on); the tracking env's argument.
        **env_kwargs: the other ``PhantomTracking-v1`` arguments.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        base: str = DEFAULT_BASE,
        base_overrides: Mapping[str, Any] | None = None,
        residual_bound: Any = DEFAULT_RESIDUAL_BOUND,
        residual_weight: float = DEFAULT_RESIDUAL_WEIGHT,
        randomize: Any = True,
        **env_kwargs: Any,
    ) -> None:
        super().__init__(num_envs)
        self.tracking = TrackingTask(self.num_envs, randomize=randomize, **env_kwargs)
        self.dt = self.tracking.dt
        self.base_name = base
        self.base_overrides = dict(base_overrides or {})
        self.base = make_base_policy(base, self.dt, base_overrides)
        self.bound = as_residual_bound(residual_bound)
        self.residual_weight = real_scalar("residual_weight", residual_weight, nonneg=True)
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._tau_base = np.zeros((self.num_envs, 3))

    def seed(self, seeds: Sequence[int | None]) -> None:
        """Set the root seed of every env whose entry is an int; None leaves that env's."""
        self.tracking.seed(seeds)

    def reset(self, options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode in every env (``options``: the tracking env's reset options):
        ``(obs (N, 29) float32, info)``, the base controller restarted."""
        obs, info = self.tracking.reset(options)
        return self._observe(obs, np.ones(self.num_envs, dtype=bool)), info

    def step(self, actions: Any, autoreset: bool = False) -> TaskStep:
        """Apply ``actions (N, 3)`` in [−1, 1] as residual torques ``actions · residual_bound``
        [N·m] on top of the base controller's for one control period; the reward pays the
        residual's cost too. ``info`` adds ``tau_base``, ``residual_torque`` (N, 3) [N·m] and
        ``residual_cost`` (N,)."""
        a = validate_residual_action(actions, self.num_envs)
        residual = a * self.bound
        tau_base = self._tau_base
        step = self.tracking.step(tau_base + residual, autoreset=False)
        residual_cost = self.residual_weight * np.einsum("ij,ij->i", a, a)
        step.reward = step.reward - residual_cost
        step.info.update(tau_base=tau_base, residual_torque=residual, residual_cost=residual_cost)
        done = step.terminated | step.truncated
        if autoreset and done.any():
            # The last observation needs the base controller's output at the final state with
            # its running state, the next one the same controller freshly reset; one batched
            # policy cannot do both in one call, so a copy (cheap, once per episode) does the first.
            step.final_obs = self._observe(step.obs, None, copy.deepcopy(self.base))
            index = np.flatnonzero(done)
            step.obs[index], _ = self.tracking.start(index)
            step.obs = self._observe(step.obs, done)
        else:
            step.obs = self._observe(step.obs, None)
        return step

    def _observe(
        self, obs: np.ndarray, starts: np.ndarray | None, base: Policy | None = None
    ) -> np.ndarray:
        # Runs the base controller on the tracking observation and keeps its torque for the step.
        base = base or self.base
        tau_base, _ = base.predict(obs, episode_start=starts)
        if base is self.base:
            self._tau_base = tau_base
        return residual_observation(obs, tau_base, base.diagnostics())

    def metadata(self) -> dict[str, Any]:
        """Also the base controller (name, overrides) and the residual bound [N·m]."""
        return {
            **super().metadata(),
            "base": self.base_name,
            "base_overrides": self.base_overrides,
            "residual_bound": self.bound.tolist(),
        }


class PhantomResidualEnv(TaskEnv):
    r"""``PhantomResidual-v1``: learn a small torque added to a fixed controller's.

    ## Description
    Each step the base controller (default ``mm_instant``, Algorithm 2; any fixed policy of
    :func:`~phantom_mmac.policies.make_policy` by name, with overrides) computes its torque
    τ_base from the encoder-only observation; the agent adds a residual, and the sum goes to
    the plant (``PhantomTracking-v1``), which saturates it at τ_max:
    ``τ = sat(τ_base + b ⊙ a)``, a ∈ [−1, 1]³, b the residual bound [N·m]. The default plant
    is the randomized one (``randomize=True``), so an agent must generalise;
    ``randomize=False`` gives the nominal plant. The batched form, N envs as arrays, is
    :class:`ResidualTask` (:func:`~phantom_mmac.train.vec_env.residual_vec_env`: as SB3 VecEnv).

    ## Action Space
    The action space is a ``Box(-1, 1, (3,), float32)``: the residual torque per joint in units
    of ``residual_bound`` (default 0.05 N·m per joint, 13–16 % of the torque limits 0.38, 0.32,
    0.32 N·m). Values outside [−1, 1] are clipped; a non-finite or wrongly shaped action raises
    ``ValueError``.

    ## Observation Space
    The observation space is a ``Box(-100, 100, (29,), float32)``: only what the real
    controller can compute (no plant truth), each entry scaled to order one and clipped to ±100:

    | Num | Observation | Scale |
    |---|---|---|
    | 0–2 | encoder tracking error q_enc − q_des | / 0.02 rad |
    | 3–5 | base controller's velocity-estimate error dq̂ − dq_des | / 0.1 rad/s |
    | 6–8 | encoder angles q_enc | / 1 rad |
    | 9–11 | reference angles q_des | / 1 rad |
    | 12–14 | reference velocities dq_des | / 1 rad/s |
    | 15–17 | reference accelerations ddq_des | / 4 rad/s² |
    | 18–20 | base torque τ_base (before saturation) | / τ_max (0.38, 0.32, 0.32 N·m) |
    | 21–28 | θ̂ the base control law uses (0 if it has none) | / ``presets.THETA_BOUND`` |

    The layout is versioned (:data:`OBS_LAYOUT`, ``"residual-v1"``); a saved agent records it
    and a different layout is refused when loading.

    ## Rewards
    ``r = r_tracking − residual_weight · Σ_j a_j²``, r_tracking the tracking env's reward of
    the step (its capped error term, its torque term of the applied torque, and the terminal
    cost of a divergence; ``PhantomTrackingEnv``'s Rewards) and ``residual_weight`` default
    0.1: a full residual on all joints costs as much as a 0.011 rad error on one joint.
    ``info`` has the tracking env's keys and ``tau_base``, ``residual_torque`` (b ⊙ a, N·m)
    and ``residual_cost`` (residual_weight · Σ_j a_j²).

    ## Starting State
    The tracking env's (at rest on the reference, the plant drawn per episode by default), and
    the base controller restarted: the first observation holds its torque and θ̂ at the first
    measurement. ``reset(options=...)`` takes the tracking env's options.

    ## Episode End
    As ``PhantomTracking-v1``: terminated on divergence; truncated after ``duration`` (default
    24 s, 4800 steps) or ``max_episode_steps``, the length ``env.spec.max_episode_steps``
    reports.

    ## Arguments
    ```python
    import gymnasium as gym
    import phantom_mmac.train
    env = gym.make("PhantomResidual-v1", base="cac", residual_bound=0.1)
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `render_mode` | **str or None** | `None` | `"rgb_array"`: the arm, as the tracking env |
    | `base` | **str** | `"mm_instant"` | the base controller, a `make_policy` name |
    | `base_overrides` | **Mapping or None** | `None` | its keyword overrides |
    | `residual_bound` | **float or (3,)** | `0.05` | b [N·m], > 0 |
    | `residual_weight` | **float** | `0.1` | weight of Σ a² in the reward, ≥ 0 |
    | `randomize` | **bool, PlantRandomization or dict** | `True` | as the tracking env's |
    | `**kwargs` | | | every other argument of `PhantomTracking-v1`, with its default |

    ## Version History
    * v1: the plant's portable math (``PhantomTracking-v1``'s Version History): every
      trajectory changes at the rounding level, the task does not.
    * v0: the task as described above (observation layout ``"residual-v1"``); within v0, without
      changing a number: ``info["dq"]`` (was ``qd``), ``render_mode="rgb_array"``,
      ``env.spec.max_episode_steps`` reports the episode length the env enforces,
      ``RuntimeError`` for stepping before ``reset()``, ``TypeError`` for an unknown keyword;
      and one change of the reward: the tracking error term is capped and a divergence pays
      the cap for every step left.
    """

    task_class = ResidualTask
