"""``PhantomTracking-v0``: joint-space tracking on the simulated PHANToM Premium 1.5A.

## Description
The paper's experiment (Islam et al., section 3): the three joints of the PHANToM follow a
filtered square-wave reference while the controller sees only the encoders. The plant is the
8-parameter rigid-body model with the published parameters plus reflected rotor inertia and a
50 g gimbal/stylus tip mass, joint friction outside the model form, torque saturation at the
continuous limits and encoder quantization; it is integrated with RK4 sub-steps under a 5 ms
zero-order hold.

## Observation space — ``Box(-inf, inf, (12,), float64)``
| index | observation | unit |
|---|---|---|
| 0–2 | encoder joint angles q_enc (quantized, optional noise) | rad |
| 3–5 | reference angles q_d | rad |
| 6–8 | reference velocities q̇_d | rad/s |
| 9–11 | reference accelerations q̈_d | rad/s² |

No velocity is observed: a controller must estimate it (as on the real device).

## Action space — ``Box(-tau_max, tau_max, (3,), float64)``
Joint torques [N·m], default limits (0.38, 0.32, 0.32). Saturation is physics: larger values are
clipped, not rejected; a non-finite or wrongly shaped action raises ``ValueError``. RL code that
wants [−1, 1] wraps the env in ``gymnasium.wrappers.RescaleAction``.

## Reward
``r = −( Σ_j (e_j / 0.02 rad)² + 0.01 · Σ_j (τ_j / τ_max,j)² )`` per 5 ms step, e = q − q_d the
true tracking error after the step; the two terms are ``info["tracking_cost"]`` and
``info["torque_cost"]``.

## Episode end
Truncated after ``duration`` (default 24 s, three reference periods; the registered
``max_episode_steps`` is 4800). Terminated only on divergence — non-finite state (rejected,
the state stays finite), speed above 50 rad/s, or a joint more than 0.5 rad past its limits —
with ``info["termination_reason"]``.

## Info (privileged truth, for metrics only)
``q``, ``qd`` (true state), ``tau`` (applied torque after saturation), ``theta`` (plant θ during
the step), ``tracking_error`` (q − q_d), ``t`` [s], ``tracking_cost``, ``torque_cost``.

## Reset options
``theta`` (8,), ``parameters`` (dict of :class:`PhantomParameters` fields), ``payload`` [kg],
``payload_schedule`` [(t, kg), …], ``initial_state`` {"q", "qd"}, ``reference`` (dict, name or
:class:`Reference`), ``encoder_noise`` [counts], ``delay`` [samples], ``disturbance`` [N·m].
Unknown keys or impossible values raise ``ValueError`` naming the key.
"""

from __future__ import annotations

from numbers import Real
from typing import Any

import gymnasium as gym
import numpy as np

from phantom_mmac.envs.core import ERROR_SCALE, TORQUE_WEIGHT, TrackingCore
from phantom_mmac.envs.dynamics import NOMINAL_PARAMETERS, PhantomParameters
from phantom_mmac.envs.episode import EpisodeFactory, PlantRandomization
from phantom_mmac.envs.observation import OBS_DIM
from phantom_mmac.envs.plant import PlantConfig

PLANT_CONFIG_KEYS = tuple(f.name for f in PlantConfig.__dataclass_fields__.values())


def build_core(
    n: int,
    *,
    duration: float | None = 24.0,
    max_episode_steps: int | None = None,
    parameters: PhantomParameters | dict | None = None,
    reference: Any = None,
    payload: float = 0.0,
    encoder_noise: float = 0.0,
    delay: int = 0,
    disturbance: Any = 0.0,
    initial_state_noise: float = 0.0,
    randomize: bool | PlantRandomization | dict = False,
    error_scale: float = ERROR_SCALE,
    torque_weight: float = TORQUE_WEIGHT,
    **plant_kwargs: Any,
) -> TrackingCore:
    """The batched task behind both env classes; keyword arguments are the env's."""
    unknown = sorted(set(plant_kwargs) - set(PLANT_CONFIG_KEYS))
    if unknown:
        accepted = sorted(
            set(PLANT_CONFIG_KEYS)
            | {
                "duration",
                "parameters",
                "reference",
                "payload",
                "encoder_noise",
                "delay",
                "disturbance",
                "initial_state_noise",
                "randomize",
                "error_scale",
                "torque_weight",
            }
        )
        raise ValueError(f"unknown env argument(s) {unknown}; accepted: {accepted}")
    plant_config = PlantConfig(**plant_kwargs)
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, Real)):
        raise ValueError(f"duration must be a number of seconds or None, got {duration!r}")
    if not isinstance(randomize, (bool, PlantRandomization, dict)):
        raise ValueError(
            f"randomize must be a bool, a PlantRandomization or a dict of its fields, "
            f"got {randomize!r}"
        )
    if parameters is None:
        parameters = NOMINAL_PARAMETERS
    elif isinstance(parameters, dict):
        parameters = NOMINAL_PARAMETERS.replace(**parameters)
    if randomize is True:
        randomization: PlantRandomization | None = PlantRandomization()
    elif isinstance(randomize, dict):
        randomization = PlantRandomization(**randomize)
    else:
        randomization = randomize or None
    factory = EpisodeFactory(
        plant_config,
        parameters,
        reference=reference,
        payload=payload,
        encoder_noise=encoder_noise,
        delay=delay,
        disturbance=disturbance,
        initial_state_noise=initial_state_noise,
        randomization=randomization,
    )
    return TrackingCore(n, factory, duration, max_episode_steps, error_scale, torque_weight)


def spaces_for(core: TrackingCore) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """Single-env observation and action spaces."""
    tau_max = core.plant.tau_max
    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)
    act_space = gym.spaces.Box(-tau_max, tau_max, dtype=np.float64)
    return obs_space, act_space


def episode_seed(seed: int | None, fallback: np.random.Generator) -> np.random.SeedSequence:
    """The root seed sequence of an env: from ``seed``, or drawn from gymnasium's generator."""
    if seed is None:
        seed = int(fallback.integers(2**63))
    return np.random.SeedSequence(seed)


class PhantomTrackingEnv(gym.Env):
    """The single-env form of the task (see the module docstring for spaces, reward, options)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 25}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._core = build_core(1, **kwargs)
        self.observation_space, self.action_space = spaces_for(self._core)
        self.dt = self._core.plant.config.dt
        self._seed_seq: np.random.SeedSequence | None = None
        self._renderer = None

    @property
    def core(self) -> TrackingCore:
        return self._core

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or self._seed_seq is None:
            self._seed_seq = episode_seed(seed, self.np_random)
        index = np.zeros(1, dtype=np.int64)
        self._core.reset_envs(index, self._seed_seq.spawn(1), options)
        obs, ref = self._core.observe()
        info = {k: v[0] for k, v in self._core.reset_info(index, ref).items()}
        info["t"] = float(info["t"])
        return obs[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = self._core.validate_action(action)
        obs, reward, terminated, truncated, info = self._core.step(a)
        out = {k: v[0] for k, v in info.items()}
        out["t"] = float(out["t"])
        out["tracking_cost"] = float(out["tracking_cost"])
        out["torque_cost"] = float(out["torque_cost"])
        if not terminated[0]:
            out.pop("termination_reason", None)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), out

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        from phantom_mmac.envs.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(human=self.render_mode == "human")
        plant = self._core.plant
        q_d = self._core.references.lookup(plant.steps)[0, :3]
        return self._renderer.draw(plant.q[0], q_d, float(plant.t[0]))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
