"""What one episode is: the plant, its payload schedule, the initial state, the reference, the
sensor and actuator imperfections — built from the env's defaults, the ``reset`` options and
the episode's random streams.

Randomness comes from three streams spawned from the episode's seed (plant, initial state,
sensor noise), so episode k has the same plant whatever policy runs and however much noise it
draws.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from phantom_mmac.envs.dynamics import PhantomParameters, point_mass_theta, validate_theta
from phantom_mmac.envs.plant import PlantConfig
from phantom_mmac.envs.reference import Reference, as_reference

RESET_OPTION_KEYS = (
    "theta",
    "parameters",
    "payload",
    "payload_schedule",
    "friction_schedule",
    "initial_state",
    "reference",
    "encoder_noise",
    "delay",
    "disturbance",
)


@dataclasses.dataclass(frozen=True)
class PlantRandomization:
    """Distribution of plants for ``PhantomTrackingRandomized-v1`` (all draws independent).

    Every mass and inertia of :class:`PhantomParameters` (and the COM offsets l5, l6) is scaled
    by U(1 − ``scale``, 1 + ``scale``); link lengths are kept (geometry is known well). The tip
    mass (gimbal + stylus) is drawn from U(``tip_mass``); a payload from U(``payload``); the
    friction coefficients are scaled by U(``friction_scale``). With probability
    ``payload_step_probability`` the payload then changes by U(``payload_step``) kg at a time
    drawn from U(``payload_step_time``) s.
    """

    scale: float = 0.2
    tip_mass: tuple[float, float] = (0.035, 0.065)
    payload: tuple[float, float] = (0.0, 0.05)
    friction_scale: tuple[float, float] = (0.5, 2.0)
    payload_step_probability: float = 0.5
    payload_step: tuple[float, float] = (0.0, 0.05)
    payload_step_time: tuple[float, float] = (6.0, 18.0)

    _SCALED = ("m_a", "m_c", "m_be", "m_df", "I_a", "I_c", "I_be", "I_df", "I_base_yy", "l5", "l6")

    def draw(self, base: PhantomParameters, rng: np.random.Generator) -> dict[str, Any]:
        """Draw one plant: returns ``parameters``, ``payload``, ``friction_scale`` and
        ``payload_schedule`` (a list of ``(t, payload)``, possibly empty)."""
        changes: dict[str, Any] = {}
        for name in self._SCALED:
            value = np.asarray(getattr(base, name), dtype=float)
            scaled = value * rng.uniform(1 - self.scale, 1 + self.scale, size=value.shape)
            changes[name] = tuple(scaled.tolist()) if value.ndim else float(scaled)
        changes["tip_mass"] = float(rng.uniform(*self.tip_mass))
        payload = float(rng.uniform(*self.payload))
        friction = rng.uniform(*self.friction_scale, size=2)
        schedule = []
        if rng.uniform() < self.payload_step_probability:
            t_step = float(rng.uniform(*self.payload_step_time))
            schedule.append((t_step, payload + float(rng.uniform(*self.payload_step))))
        return {
            "parameters": base.replace(**changes),
            "payload": payload,
            "friction_scale": friction,
            "payload_schedule": schedule,
        }


@dataclasses.dataclass
class EpisodeSpec:
    """Everything :meth:`PlantBatch.load` and the task need to start one env's episode."""

    theta: np.ndarray  # (8,) plant θ at t = 0
    schedule_t: np.ndarray  # (K,) times [s] of payload or friction changes
    schedule_theta: np.ndarray  # (K, 8) θ from each of those times on
    q0: np.ndarray  # (3,) [rad]
    dq0: np.ndarray  # (3,) [rad/s]
    viscous: np.ndarray  # (3,) [N·m·s/rad] at t = 0
    coulomb: np.ndarray  # (3,) [N·m] at t = 0
    schedule_viscous: np.ndarray  # (K, 3) viscous coefficients from schedule_t[k] on
    schedule_coulomb: np.ndarray  # (K, 3) Coulomb coefficients from schedule_t[k] on
    disturbance: np.ndarray  # (3,) constant external torque [N·m]
    delay: int  # actuation delay [samples]
    encoder_noise: float  # std [counts]
    reference: Reference
    noise_rng: np.random.Generator | None  # None when encoder_noise is 0 (nothing is drawn)


def _float_array(key: str, value: Any, expected: str) -> np.ndarray:
    """``value`` as a float64 array, or ``ValueError`` naming the reset option ``key`` (numpy's
    own TypeError/ValueError for a dict or a string would not say which option was wrong)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"reset option {key!r} must be {expected}, got {value!r}") from None


def _is_real(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _vector3(key: str, value: Any) -> np.ndarray:
    arr = _float_array(key, value, "a finite scalar or shape (3,)")
    if arr.shape == ():
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"reset option {key!r} must be a finite scalar or shape (3,), got {value!r}"
        )
    return arr


def reference_option(value: Any) -> Reference:
    """The ``reference`` reset option as a Reference, or ``ValueError`` naming the key."""
    try:
        return as_reference(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reset option 'reference': {exc}") from None


def _nonneg_float(key: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"reset option {key!r} must be a number >= 0, got {value!r}") from None
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"reset option {key!r} must be a finite number >= 0, got {value!r}")
    return v


def _schedule_option(key: str, value: Any, unit: str) -> list[tuple[float, float]]:
    """A schedule reset option as ``[(t [s], value), ...]``: times finite, >= 0 and
    increasing, values finite and >= 0 (``unit``: kg for payloads, "" for friction factors);
    else ``ValueError`` naming ``key``."""
    what = f"value [{unit}]" if unit else "factor"
    try:
        pairs = [(float(t), float(v)) for t, v in value]
    except (TypeError, ValueError):
        raise ValueError(f"reset option {key!r} must be a list of (t [s], {what}) pairs") from None
    times = [t for t, _ in pairs]
    if any(not np.isfinite(t) or t < 0 for t in times) or any(
        b <= a for a, b in zip(times, times[1:], strict=False)
    ):
        raise ValueError(f"reset option {key!r} times must be finite, >= 0, increasing")
    if any(not np.isfinite(v) or v < 0 for _, v in pairs):
        raise ValueError(f"reset option {key!r} values must be finite and >= 0 ({what})")
    return pairs


def _value_at(schedule: list[tuple[float, float]], t: float, initial: float) -> float:
    """The value a schedule ``[(t_k, v_k), ...]`` (increasing t_k) holds at time ``t``."""
    held = [v for t_k, v in schedule if t_k <= t]
    return held[-1] if held else initial


# The schedule arrays of an episode without schedules (shared: they are only ever read).
_NO_THETAS = np.zeros((0, 8))
_NO_COEFS = np.zeros((0, 3))
for _empty in (_NO_THETAS, _NO_COEFS):
    _empty.setflags(write=False)


class EpisodeSeed(NamedTuple):
    """An episode's seed as the numbers that define a ``SeedSequence`` (numpy's entropy, spawn
    key and pool size), made into one only when the episode draws: most episodes draw nothing
    (no randomization, no noise), and a ``SeedSequence`` costs more to make than the rest of
    a reset. The k-th episode of an env whose root sequence is ``root`` has
    :meth:`of_episode` ``(root, k)``: the sequence ``root.spawn`` makes k-th."""

    entropy: Any
    spawn_key: tuple[int, ...]
    pool_size: int

    @classmethod
    def of_episode(cls, root: np.random.SeedSequence, k: int) -> EpisodeSeed:
        """The seed of episode ``k`` (from 0) of an env whose root sequence is ``root``."""
        return cls(root.entropy, (*root.spawn_key, k), root.pool_size)


class EpisodeSeeds:
    """Each env's root seed sequence and the number of episodes it has started since: the k-th
    gets :meth:`EpisodeSeed.of_episode` ``(root, k)``, the seed ``root.spawn(1)`` would give at
    its k-th call, so that episode k of env i is the same in a single env and in every lane
    of a vector env."""

    def __init__(self, n: int) -> None:
        self._roots: list[np.random.SeedSequence | None] = [None] * n
        self._started = [0] * n  # a list: a single env's reset counts one, cheaper than numpy

    def has_root(self, i: int) -> bool:
        """Whether env ``i`` has a root sequence (it has been reset)."""
        return self._roots[i] is not None

    def reseed(self, i: int, root: np.random.SeedSequence) -> None:
        """Env ``i`` starts over from ``root`` (its next episode is root's first)."""
        self._roots[i] = root
        self._started[i] = 0

    def next(self, envs: Sequence[int] | np.ndarray) -> EpisodeSeedBatch:
        """The seeds of the next episode of each of ``envs`` (each env's count advances)."""
        envs = envs.tolist() if isinstance(envs, np.ndarray) else list(envs)
        roots = [self._roots[i] for i in envs]
        if None in roots:
            i = envs[roots.index(None)]
            raise RuntimeError(f"env {i} has no seed sequence: reset it first")
        episodes = [self._started[i] for i in envs]
        for i in envs:
            self._started[i] += 1
        return EpisodeSeedBatch(roots, episodes)


class EpisodeSeedBatch(Sequence[EpisodeSeed]):
    """The next episodes' seeds of several envs, each :class:`EpisodeSeed` made when it is read:
    a batch whose episodes draw nothing reads only its first (``EpisodeFactory.build_many``),
    and making 4096 of them was a third of a 4096-env reset."""

    __slots__ = ("_roots", "_episodes")

    def __init__(self, roots: list[np.random.SeedSequence], episodes: list[int]) -> None:
        self._roots = roots  # each env's root sequence
        self._episodes = episodes  # the episode each env starts, counted from 0

    def __len__(self) -> int:
        return len(self._roots)

    def __getitem__(self, k: int | slice) -> Any:
        if isinstance(k, slice):
            return EpisodeSeedBatch(self._roots[k], self._episodes[k])
        return EpisodeSeed.of_episode(self._roots[k], self._episodes[k])


def _child(seed: np.random.SeedSequence | EpisodeSeed, i: int) -> np.random.SeedSequence:
    """Child ``i`` of ``seed``, the one ``seed.spawn`` makes i-th (numpy's own definition),
    without making the others."""
    return np.random.SeedSequence(
        seed.entropy, spawn_key=(*seed.spawn_key, i), pool_size=seed.pool_size
    )


class EpisodeFactory:
    """Builds :class:`EpisodeSpec` from the env's defaults and per-reset ``options``.

    Defaults come from the env constructor; every key of ``options`` (see
    ``RESET_OPTION_KEYS``) overrides one of them for that episode only.
    """

    def __init__(
        self,
        plant_config: PlantConfig,
        parameters: PhantomParameters,
        reference: Any = None,
        payload: float = 0.0,
        encoder_noise: float = 0.0,
        delay: int = 0,
        disturbance: Any = 0.0,
        initial_state_noise: float = 0.0,
        randomization: PlantRandomization | None = None,
    ) -> None:
        self.plant_config = plant_config
        self.parameters = parameters
        self.reference = as_reference(reference)
        self.payload = _nonneg_float("payload", payload)
        self.encoder_noise = _nonneg_float("encoder_noise", encoder_noise)
        self.delay = self._check_delay(delay)
        self.disturbance = _vector3("disturbance", disturbance)
        self.initial_state_noise = _nonneg_float("initial_state_noise", initial_state_noise)
        self.randomization = randomization
        # What every episode without plant options shares, computed (and validated) once: an
        # episode then costs only what depends on its options and seed.
        on = 1.0 if plant_config.friction else 0.0
        self._viscous = on * np.asarray(plant_config.viscous, dtype=np.float64)
        self._coulomb = on * np.asarray(plant_config.coulomb, dtype=np.float64)
        self._base_theta = self._payload_free_theta(parameters)
        self._theta0 = None
        if randomization is None:
            theta0 = self._theta_with(self._base_theta, parameters, self.payload)
            self._theta0 = validate_theta(theta0, name="plant theta")

    def _check_delay(self, value: Any) -> int:
        max_delay = self.plant_config.max_delay
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"reset option 'delay' must be an integer in [0, {max_delay}]")
        if not 0 <= int(value) <= max_delay:
            raise ValueError(
                f"reset option 'delay' must be in [0, {max_delay}] samples, got {value}"
            )
        return int(value)

    @staticmethod
    def _payload_free_theta(parameters: PhantomParameters) -> np.ndarray:
        """θ (8,) of ``parameters`` without their payload (it is added with the episode's)."""
        if parameters.payload == 0.0:
            return parameters.theta()
        return parameters.replace(payload=0.0).theta()

    @staticmethod
    def _theta_with(
        base_theta: np.ndarray, parameters: PhantomParameters, mass: float
    ) -> np.ndarray:
        """θ (8,) of the plant ``base_theta`` carrying ``mass`` + ``parameters.payload`` [kg]."""
        total = mass + parameters.payload
        return base_theta + point_mass_theta(total, parameters.l1, parameters.l2, parameters.g)

    def build_many(
        self, options: Mapping[str, Any] | None, seeds: Sequence[EpisodeSeed]
    ) -> list[EpisodeSpec]:
        """:meth:`build` for each of ``seeds``, their plants' θ checked in one vectorized call
        (the check costs as much for one θ as for hundreds). Where the episodes draw nothing
        from their seeds (:meth:`draws` of the first is False), one spec object serves them all:
        specs are only read."""
        first = self.build(options, seeds[0], check=False)
        if self.draws(first):
            distinct = [first] + [self.build(options, s, check=False) for s in seeds[1:]]
        else:
            distinct = [first]
        fresh = [s.theta for s in distinct if s.theta is not self._theta0]
        if fresh:
            validate_theta(np.array(fresh), name="plant theta")
        scheduled = [s.schedule_theta for s in distinct if len(s.schedule_theta)]
        if scheduled:
            validate_theta(
                np.concatenate(scheduled), name="reset option 'payload_schedule' theta"
            )
        return distinct if len(distinct) == len(seeds) else distinct * len(seeds)

    def draws(self, spec: EpisodeSpec) -> bool:
        """Whether an episode like ``spec`` draws from its seed: a randomized plant, a noisy
        initial state or a noisy encoder (else every seed gives the same spec)."""
        return (
            self.randomization is not None
            or self.initial_state_noise > 0
            or spec.noise_rng is not None
        )

    def build(
        self,
        options: Mapping[str, Any] | None,
        seed: EpisodeSeed | np.random.SeedSequence,
        *,
        check: bool = True,
    ) -> EpisodeSpec:
        """One episode's spec; raises ``ValueError`` naming any unknown or invalid option.

        The streams are the children 0 (plant), 1 (initial state) and 2 (sensor noise) of
        ``seed``, as ``seed.spawn(3)`` makes them; each is made only if the episode draws from
        it (a stream that is never drawn from changes no number). ``check=False`` leaves the
        check of the plant's θ (M(q) > 0) to the caller (:meth:`build_many`)."""
        options = options or {}
        unknown = sorted(set(options) - set(RESET_OPTION_KEYS))
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; accepted: {list(RESET_OPTION_KEYS)}"
            )
        parameters = self.parameters
        payload = self.payload  # the env's payload; PhantomParameters.payload adds to it
        friction_scale = None
        schedule: list[tuple[float, float]] = []
        if self.randomization is not None:
            drawn = self.randomization.draw(parameters, np.random.default_rng(_child(seed, 0)))
            parameters, payload = drawn["parameters"], drawn["payload"]
            friction_scale, schedule = drawn["friction_scale"], drawn["payload_schedule"]
        if "parameters" in options:
            parameters = self._parameters_option(options["parameters"], parameters)
        if "payload" in options:
            payload = _nonneg_float("payload", options["payload"])
        if "payload_schedule" in options:
            schedule = _schedule_option("payload_schedule", options["payload_schedule"], "kg")
        friction_steps: list[tuple[float, float]] = []
        if "friction_schedule" in options:
            friction_steps = _schedule_option("friction_schedule", options["friction_schedule"], "")

        if "theta" in options:
            base_theta = validate_theta(
                _float_array("theta", options["theta"], "8 finite numbers"),
                name="reset option 'theta'",
            )
            if base_theta.shape != (8,):
                raise ValueError(
                    f"reset option 'theta' must have shape (8,), got {base_theta.shape}"
                )
        elif parameters is self.parameters:
            base_theta = self._base_theta
        else:
            base_theta = self._payload_free_theta(parameters)

        if self._theta0 is not None and not {"parameters", "theta", "payload"} & options.keys():
            theta0 = self._theta0  # the constructor's plant, validated once
        else:
            theta0 = self._theta_with(base_theta, parameters, payload)
            if check:
                validate_theta(theta0, name="plant theta")
        if friction_scale is None:
            viscous, coulomb = self._viscous, self._coulomb
        else:
            on = 1.0 if self.plant_config.friction else 0.0
            viscous = on * friction_scale[0] * np.asarray(self.plant_config.viscous)
            coulomb = on * friction_scale[1] * np.asarray(self.plant_config.coulomb)
        # one timeline for both schedules: at each change time, the whole (θ, friction) state
        times = sorted({t for t, _ in schedule} | {t for t, _ in friction_steps})
        if times:
            masses = [_value_at(schedule, t, payload) for t in times]
            factors = np.array([_value_at(friction_steps, t, 1.0) for t in times])[:, None]
            schedule_theta = np.array([self._theta_with(base_theta, parameters, m) for m in masses])
            if check:
                validate_theta(schedule_theta, name="reset option 'payload_schedule' theta")
            schedule_viscous, schedule_coulomb = factors * viscous, factors * coulomb
        else:
            schedule_theta, schedule_viscous, schedule_coulomb = _NO_THETAS, _NO_COEFS, _NO_COEFS

        reference = self.reference
        if "reference" in options:
            reference = reference_option(options["reference"])
        q_des0, dq_des0 = reference.initial_state()
        q0, dq0 = q_des0.copy(), dq_des0.copy()
        if self.initial_state_noise > 0:
            init_rng = np.random.default_rng(_child(seed, 1))
            q0 = q0 + self.initial_state_noise * init_rng.standard_normal(3)
        if "initial_state" in options:
            q0, dq0 = self._initial_state_option(options["initial_state"], q0, dq0)

        disturbance = self.disturbance
        if "disturbance" in options:
            disturbance = _vector3("disturbance", options["disturbance"])
        delay = self._check_delay(options["delay"]) if "delay" in options else self.delay
        encoder_noise = self.encoder_noise
        if "encoder_noise" in options:
            encoder_noise = _nonneg_float("encoder_noise", options["encoder_noise"])
        return EpisodeSpec(
            theta=theta0,
            schedule_t=np.array(times, dtype=np.float64),
            schedule_theta=schedule_theta,
            q0=q0,
            dq0=dq0,
            viscous=viscous,
            coulomb=coulomb,
            schedule_viscous=schedule_viscous,
            schedule_coulomb=schedule_coulomb,
            disturbance=disturbance,
            delay=delay,
            encoder_noise=encoder_noise,
            reference=reference,
            noise_rng=np.random.default_rng(_child(seed, 2)) if encoder_noise > 0 else None,
        )

    @staticmethod
    def _parameters_option(value: Any, base: PhantomParameters) -> PhantomParameters:
        if isinstance(value, PhantomParameters):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(
                "reset option 'parameters' must be a PhantomParameters or a dict of its fields"
            )
        for key, v in value.items():
            default = getattr(base, str(key), None)
            if isinstance(default, tuple):
                ok = isinstance(v, list | tuple | np.ndarray) and len(v) == 3
                ok = ok and all(_is_real(x) for x in v)
            else:
                ok = default is None or _is_real(v)  # an unknown name: replace() names it
            if not ok:
                kind = "3 numbers" if isinstance(default, tuple) else "a number"
                raise ValueError(f"reset option 'parameters.{key}' must be {kind}, got {v!r}")
        try:
            return base.replace(**value)
        except ValueError as exc:
            raise ValueError(f"reset option 'parameters': {exc}") from None

    @staticmethod
    def _initial_state_option(value: Any, q0: np.ndarray, dq0: np.ndarray):
        if not isinstance(value, Mapping) or set(value) - {"q", "dq"}:
            raise ValueError(
                "reset option 'initial_state' must be a dict with keys 'q' and/or 'dq'"
            )
        q = _vector3("initial_state.q", value["q"]) if "q" in value else q0
        dq = _vector3("initial_state.dq", value["dq"]) if "dq" in value else dq0
        return q, dq
