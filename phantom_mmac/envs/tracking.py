"""``PhantomTracking-v1``: joint-space tracking on the simulated PHANToM Premium 1.5A.

:class:`PhantomTrackingEnv` (its docstring is the env's specification: spaces, reward, starting
state, episode end, arguments, version history) and what it shares with the vector env
(:mod:`phantom_mmac.envs.vector`): the batched task's construction (:func:`build_core`), the
spaces, seeding, the episode-length spec and rendering.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from numbers import Real
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from phantom_mmac.envs.core import ERROR_SCALE, TORQUE_WEIGHT, TrackingCore
from phantom_mmac.envs.dynamics import NOMINAL_PARAMETERS, PhantomParameters
from phantom_mmac.envs.episode import EpisodeFactory, EpisodeSeeds, PlantRandomization
from phantom_mmac.envs.observation import OBS_DIM
from phantom_mmac.envs.plant import PlantConfig

PLANT_CONFIG_KEYS = tuple(f.name for f in PlantConfig.__dataclass_fields__.values())
RENDER_MODES = ("rgb_array", "human")


class UnexpectedArgumentError(TypeError, ValueError):
    """An unknown keyword argument to an env, worded as Python words its own ``TypeError``.

    A ``TypeError``, as for any function called with a wrong keyword (clients such as torchrl
    probe optional arguments and expect one), and a ``ValueError`` for callers written against
    the first release, which raised that. It takes one message, as Gymnasium's ``make``
    re-raises it with the env id appended."""

    @classmethod
    def naming(cls, name: str, accepted: Iterable[str]) -> UnexpectedArgumentError:
        """The error for the unknown keyword ``name``, listing the ``accepted`` ones."""
        listed = ", ".join(sorted(accepted))
        return cls(f"got an unexpected keyword argument {name!r}; accepted: {listed}")


def check_render_mode(render_mode: str | None, modes: Iterable[str] = RENDER_MODES) -> None:
    """``render_mode`` is None or one of ``modes``; else ``ValueError`` naming the accepted."""
    modes = tuple(modes)
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be one of {list(modes)} or None, got {render_mode!r}")


def render_arm(core: TrackingCore, renderer: Any, env: int = 0) -> np.ndarray | None:
    """Draw env ``env`` of ``core`` (its arm, and the reference as a ghost) with ``renderer``."""
    plant = core.plant
    q_des = core.references.lookup(plant.steps)[env, :3]
    return renderer.draw(plant.q[env], q_des, float(plant.t[env]))


class ArmFrames:
    """RGB frames of every env of a core, one renderer reused (the vector env's render)."""

    def __init__(self, core: TrackingCore) -> None:
        self.core = core
        self._renderer = None

    def draw_all(self) -> tuple[np.ndarray, ...]:
        """One RGB frame ``(H, W, 3)`` uint8 per env of the core, in env order."""
        from phantom_mmac.envs.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer()
        return tuple(render_arm(self.core, self._renderer, i) for i in range(self.core.n))

    def close(self) -> None:
        """Close the renderer's figure (a later :meth:`draw_all` opens another)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def frame_rate(dt: float) -> int:
    """Frames per second of a video with one frame per control period ``dt`` [s]."""
    return max(1, round(1.0 / dt))


def spec_with_length(spec: EnvSpec | None, max_steps: int | None) -> EnvSpec | None:
    """``spec`` with ``max_episode_steps`` := ``max_steps``, the episode length [steps] the env
    itself enforces.

    The ids are registered without a ``TimeLimit`` (a registered one would cut a longer
    ``duration`` short); the env truncates at ``duration`` and reports that length here, so
    ``env.spec.max_episode_steps`` is true for every ``duration`` (wrappers such as
    sb3-contrib's TimeFeatureWrapper read it)."""
    if spec is None or spec.max_episode_steps is not None:
        return spec  # a TimeLimit of the caller's (gym.make(..., max_episode_steps=k)) stays
    return dataclasses.replace(spec, max_episode_steps=max_steps)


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
        accepted = set(PLANT_CONFIG_KEYS) | {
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
        raise UnexpectedArgumentError.naming(unknown[0], accepted)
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
    elif not isinstance(parameters, PhantomParameters):
        raise ValueError(
            f"parameters must be a PhantomParameters, a dict of its fields or None, "
            f"got {parameters!r}"
        )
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


class EpisodeLengthSpec:
    """Mixin of the envs: ``spec`` is the registration spec with the episode length the env
    itself enforces (:func:`spec_with_length`), which a subclass gives by ``_episode_steps``."""

    _spec: EnvSpec | None = None

    def _episode_steps(self) -> int | None:
        raise NotImplementedError

    @property
    def spec(self) -> EnvSpec | None:
        """The registration spec with ``max_episode_steps`` the env's own episode length."""
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self._spec = spec_with_length(value, self._episode_steps())


class PhantomTrackingEnv(EpisodeLengthSpec, gym.Env):
    r"""``PhantomTracking-v1``: joint-space tracking on the simulated PHANToM Premium 1.5A.

    ## Description
    The paper's experiment (Islam et al., section 3): the three joints of the PHANToM follow a
    filtered square-wave reference while the controller sees only the encoders. The plant is the
    8-parameter rigid-body model with the published parameters plus reflected rotor inertia and
    a 50 g gimbal/stylus tip mass, joint friction outside the model form, torque saturation at
    the continuous limits and encoder quantization (docs/model.md); it is integrated with
    ``n_substeps`` RK4 sub-steps under a zero-order hold of ``dt`` (5 sub-steps of 1 ms under
    5 ms by default). ``PhantomTrackingRandomized-v1`` is this env with ``randomize=True``;
    :class:`~phantom_mmac.envs.vector.PhantomTrackingVectorEnv` is N of them stepped together.

    ## Action Space
    The action space is a ``Box(-tau_max, tau_max, (3,), float64)``: the joint torques.

    | Num | Action | Control Min | Control Max | Unit |
    |---|---|---|---|---|
    | 0 | torque of joint 1 (base yaw) | −0.38 | 0.38 | N·m |
    | 1 | torque of joint 2 (upper-arm elevation) | −0.32 | 0.32 | N·m |
    | 2 | torque of joint 3 (forearm) | −0.32 | 0.32 | N·m |

    The limits are the default ``tau_max``. Saturation is physics: larger values are clipped,
    not rejected; a non-finite or wrongly shaped action raises ``ValueError``. RL code that
    wants [−1, 1] wraps the env in ``gymnasium.wrappers.RescaleAction``.

    ## Observation Space
    The observation space is a ``Box(-inf, inf, (12,), float64)``
    (:mod:`phantom_mmac.envs.observation`):

    | Num | Observation | Unit |
    |---|---|---|
    | 0–2 | encoder joint angles q_enc (quantized to ``encoder_resolution``, optional noise) | rad |
    | 3–5 | reference angles q_des | rad |
    | 6–8 | reference velocities dq_des | rad/s |
    | 9–11 | reference accelerations ddq_des | rad/s² |

    Joint order: q1 base yaw, q2 upper-arm elevation, q3 forearm angle (absolute). No velocity
    is observed: a controller must estimate it (as on the real device).

    ## Rewards
    Per control step, with e = q − q_des the true tracking error [rad] after the step and τ the
    applied torque [N·m]:
    ``r = −( min(Σ_j (e_j / error_scale)², c_max) + torque_weight · Σ_j (τ_j / τ_max,j)² )``,
    the two terms ``info["tracking_cost"]`` and ``info["torque_cost"]``. The cap
    c_max = 3 (0.25 rad / error_scale)², 468.75 by default, is every joint off by half the
    reference's amplitude, so a step costs at most c_max + 3 · torque_weight (468.78). When the
    episode ends by divergence the step also pays that bound for every step left to play
    (``info["terminal_cost"]``, else 0; 4800 steps are counted if the episode has no length):
    falling (the arm does, in 57 steps, under zero torque) never scores above a full episode.

    ``info`` holds the privileged truth, for metrics only: ``q`` [rad] and ``dq`` [rad/s] (the
    true state), ``tau`` (the applied torque after saturation; zeros at reset), ``theta`` (the
    plant's θ (8,) during the step), ``tracking_error`` (q − q_des [rad]), ``t`` [s]; after a
    step also ``tracking_cost``, ``torque_cost``, ``terminal_cost`` and, when the episode
    terminated, ``termination_reason``.

    ## Starting State
    At rest on the reference: q(0) = q_des(0) and dq(0) = dq_des(0), for the default reference
    (0, 0, 0.5) rad and 0 rad/s. With ``initial_state_noise`` σ > 0 each joint angle is drawn
    from N(q_des,j(0), σ²) (the velocities stay). The plant is ``parameters`` with ``payload``,
    or with ``randomize`` one drawn per episode (masses and inertias ±20 %, tip mass, payload,
    friction, a payload step; :class:`~phantom_mmac.envs.episode.PlantRandomization`). Each
    episode draws from three streams spawned from its seed (plant, initial state, sensor
    noise), so episode k is the same plant for every policy.

    ``reset(options=...)`` changes one episode: ``theta`` (8,), ``parameters`` (dict of
    :class:`PhantomParameters` fields), ``payload`` [kg], ``payload_schedule`` [(t, kg), …],
    ``friction_schedule`` [(t, factor), …] (from t on, the episode's viscous and Coulomb
    friction × factor), ``initial_state`` {"q", "dq"}, ``reference`` (dict, name or
    :class:`Reference`), ``encoder_noise`` [counts], ``delay`` [control steps],
    ``disturbance`` [N·m]. Unknown keys or impossible values raise ``ValueError`` naming the
    key.

    ## Episode End
    ### Termination
    Only on divergence, with ``info["termination_reason"]``: a non-finite state
    (``"non_finite_state"``; the step is rejected, the state stays finite), a joint speed above
    ``max_speed`` (50 rad/s, ``"runaway_speed"``), or a joint more than ``max_limit_excess``
    (0.5 rad) past its joint or coupling limits (``"joint_limit_exceeded"``).

    ### Truncation
    After ``duration`` (default 24 s, three reference periods: 4800 steps), or after
    ``max_episode_steps`` steps if that is fewer; never if both are None. The env owns its
    episode length: the ids are registered without a ``TimeLimit``, and
    ``env.spec.max_episode_steps`` reports the length the env enforces (6000 steps for
    ``duration=30.0``).

    ## Arguments
    The constructor's keyword arguments, which ``gymnasium.make`` passes on:

    ```python
    import gymnasium as gym
    import phantom_mmac
    env = gym.make("PhantomTracking-v1", duration=30.0, encoder_noise=1.0)
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `render_mode` | **str or None** | `None` | `"rgb_array"` or `"human"` (see below) |
    | `duration` | **float or None** | `24.0` | episode length [s]; None: unlimited |
    | `max_episode_steps` | **int or None** | `None` | a shorter limit [steps] |
    | `parameters` | **PhantomParameters, dict or None** | `None` | the plant (see below) |
    | `reference` | **Reference, dict, str or None** | `None` | the desired trajectory |
    | `payload` | **float** | `0.0` | point mass at the forearm end [kg] |
    | `encoder_noise` | **float** | `0.0` | std of Gaussian encoder noise [counts] |
    | `delay` | **int** | `0` | actuation delay [steps], 0 … `max_delay` |
    | `disturbance` | **float or (3,)** | `0.0` | constant external joint torque [N·m] |
    | `initial_state_noise` | **float** | `0.0` | std of q(0) about q_des(0) [rad] |
    | `randomize` | **bool, PlantRandomization or dict** | `False` | a plant per episode |
    | `error_scale` | **float** | `0.02` | error [rad] costing 1 per joint and step |
    | `torque_weight` | **float** | `0.01` | weight of the torque cost |
    | `dt` | **float** | `0.005` | control period [s] (the paper's 200 Hz) |
    | `n_substeps` | **int** | `5` | RK4 sub-steps per control period |
    | `tau_max` | **3 floats** | `(0.38, 0.32, 0.32)` | torque limits [N·m] |
    | `friction` | **bool** | `True` | False: no viscous or Coulomb friction |
    | `viscous` | **3 floats** | `(0.0005, 0.0005, 0.0005)` | viscous friction [N·m·s/rad] |
    | `coulomb` | **3 floats** | `(0.01, 0.01, 0.01)` | Coulomb friction [N·m] |
    | `coulomb_velocity` | **float** | `0.05` | width of its smooth (tanh) step [rad/s] |
    | `quantize` | **bool** | `True` | quantize the encoder angles |
    | `encoder_resolution` | **3 floats** | ≈ `(1.1534e-4, 1.3696e-4, 1.3696e-4)` | [rad/count] |
    | `max_delay` | **int** | `8` | the largest `delay` allowed [steps] |
    | `max_speed` | **float** | `50.0` | joint speed [rad/s] that terminates |
    | `max_limit_excess` | **float** | `0.5` | excess past the limits [rad] that terminates |

    ``render_mode="rgb_array"`` draws the arm and the reference as a ghost, one frame per step
    (``render_fps``: 1 / ``dt``, rounded); ``"human"`` shows them in a matplotlib window.
    ``parameters``: None is ``NOMINAL_PARAMETERS``, a dict replaces some of their fields.
    ``reference``: None is the paper's square wave, ±0.5 rad about (0, 0, 0.5) rad, period 8 s,
    filtered at ω_n = 2 rad/s; a name or a dict as ``make_reference`` takes them.
    ``randomize``: True is ``PlantRandomization()``, a dict its fields. ``tau_max``: the motors'
    continuous torque × cable ratio. ``encoder_resolution``: 2π / (4096 × the gear ratios 13.3,
    11.2, 11.2). The last 13 arguments are the fields of
    :class:`~phantom_mmac.envs.plant.PlantConfig`.

    An unknown keyword raises ``TypeError`` naming it (:class:`UnexpectedArgumentError`, also
    a ``ValueError``), a value out of range ``ValueError`` naming the argument.

    ## Version History
    * v1: one portable plant math. The RK4 runs on SIMD lanes of envs for every batch size
      (one env included), its sin, cos and tanh are
      :mod:`~phantom_mmac.envs.portable_math`'s (plain float64 arithmetic, the same bits on every
      IEEE-754 machine) instead of glibc's, and so are the sines and cosines of the
      controllers' regressors; the option ``plant_math`` is gone. Every trajectory changes at
      the rounding level (≤ 2 ulp per function call), and with it every reported number once
      (docs/model.md §6.5 gives the measured effect). ``PhantomTracking-v0`` and the other
      -v0 ids are no longer registered: Gymnasium raises ``DeprecatedEnv`` pointing to -v1,
      since the code that made v0's numbers is gone.
    * v0: the task as described above, with glibc's sin, cos and tanh in the plant (the
      option ``plant_math="simd"`` ran the RK4 on SIMD lanes with vectorizable ones). Within v0
      the API settled without changing the numbers: the joint velocity is ``dq`` everywhere
      (``info["dq"]``, the reset option ``initial_state={"q", "dq"}``), the env is registered
      without a ``TimeLimit`` (``duration`` owns the episode length, reported as
      ``env.spec.max_episode_steps``), an unknown keyword raises ``TypeError`` (also a
      ``ValueError``), stepping before ``reset()`` raises ``RuntimeError``, the vector env
      defaults to ``same_step`` autoreset; and one change of the reward: the error term is
      capped at 468.75 per step and a divergence pays the cap for every step left, so falling
      never beats a full episode.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 200}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        check_render_mode(render_mode)
        self.render_mode = render_mode
        self._core = build_core(1, **kwargs)
        self.observation_space, self.action_space = spaces_for(self._core)
        self.dt = self._core.plant.config.dt
        self.metadata = {**type(self).metadata, "render_fps": frame_rate(self.dt)}
        self._seeds = EpisodeSeeds(1)
        self._renderer = None

    def _episode_steps(self) -> int | None:
        return self._core.max_steps

    @property
    def core(self) -> TrackingCore:
        """The batched task (n = 1) behind the env: plant, references, costs."""
        return self._core

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: ``(observation (12,), info)``, at rest on the reference unless
        ``options`` say otherwise (the keys of "Starting State" above). A ``seed`` fixes the
        episode's plant, initial state and sensor noise; without one the env's own stream
        gives the next episode's."""
        super().reset(seed=seed)
        if seed is not None or not self._seeds.has_root(0):
            self._seeds.reseed(0, episode_seed(seed, self.np_random))
        index = np.zeros(1, dtype=np.int64)
        self._core.reset_envs(index, self._seeds.next(index), options)
        obs, ref = self._core.observe()
        info = {k: v[0] for k, v in self._core.reset_info(index, ref).items()}
        info["t"] = float(info["t"])
        return obs[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply joint torques ``action (3,)`` [N·m] for one control period (``dt``):
        ``(observation (12,), reward, terminated, truncated, info)`` as described above."""
        if not self._seeds.has_root(0):
            raise RuntimeError("PhantomTrackingEnv.step() before reset(): call reset() first")
        a = self._core.validate_action(action)
        obs, reward, terminated, truncated, info = self._core.step(a)
        out = {k: v[0] for k, v in info.items()}
        out["t"] = float(out["t"])
        out["tracking_cost"] = float(out["tracking_cost"])
        out["torque_cost"] = float(out["torque_cost"])
        out["terminal_cost"] = float(out["terminal_cost"])
        if not terminated[0]:
            out.pop("termination_reason", None)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), out

    def render(self) -> np.ndarray | None:
        """The arm and the reference as a ghost: an RGB frame ``(H, W, 3)`` uint8 for
        ``render_mode="rgb_array"``, a matplotlib window (and None) for ``"human"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        from phantom_mmac.envs.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(human=self.render_mode == "human")
        return render_arm(self._core, self._renderer)

    def close(self) -> None:
        """Close the rendering's figure, if one is open."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
