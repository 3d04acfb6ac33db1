"""Desired joint trajectories ``(q_des, dq_des, ddq_des)`` with exact (analytic) derivatives.

Units: rad, rad/s, rad/s², time in s. Joint order: q1 base yaw, q2 upper-arm elevation,
q3 forearm angle (absolute). Every reference is vectorised over time: ``ref(t)`` with ``t`` a
float or an array of any shape returns ``(q_des, dq_des, ddq_des)``, each float64 of shape
``np.shape(t) + (3,)``. Nothing is differentiated numerically.

The paper's reference (Islam et al., section 3) is :class:`FilteredSquareWave`: a square wave
of period 8 s and amplitude ±0.5 rad pre-filtered by a critically damped 2nd-order filter with
ω_n = 2 rad/s, evaluated in closed form as a superposition of filter step responses.

Every reference has ``describe() -> {"kind": ..., **params}`` (JSON-serialisable) and
``make_reference(**ref.describe())`` rebuilds it exactly.
"""

from __future__ import annotations

import inspect
import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

HOME_POSE = np.array([0.0, 0.0, 0.5])
"""Centre of the default trajectories [rad], shape ``(3,)``.

q1 = 0 faces forward and q2 = 0 puts the upper arm horizontal. q3 is centred at 0.5 rad, not 0,
because a −0.5 rad swing from 0 would break the limit q3 ≥ −29°; with q3 ∈ [0, 1.0] under
±0.5 rad motion the pose stays well inside q1 ±90°, q2 [−124°, 119°], q3 [−29°, 214°],
q2 − q3 ≤ 65° and q3 − q2 ≤ 55°.
"""

Trajectory = tuple[np.ndarray, np.ndarray, np.ndarray]

# Past square-wave jumps whose filter transient (1 + x) e^{-x}, x = ω_n τ, has x ≥ this are
# dropped: 51 e^{-50} ≈ 1e-20 is far below float64 resolution of the bounded output, so the
# result is still exact to rounding, and the cost per call does not grow with episode length.
_DECAYED_OMEGA_TAU = 50.0


def _param(name: str, value: Any, *, positive: bool = False) -> np.ndarray:
    """Validate a scalar-or-per-joint parameter into a float64 array of shape ``()`` or ``(3,)``.

    Raises ``ValueError`` naming ``name`` for non-numeric, wrongly shaped, non-finite or (with
    ``positive``) non-positive values.
    """
    arr = np.asarray(value)
    # Booleans and numeric strings would coerce silently; they are always a caller mistake.
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real number or a (3,) array of them, got {value!r}")
    arr = arr.astype(np.float64)
    if arr.shape not in ((), (3,)):
        raise ValueError(f"{name} must be a scalar or have shape (3,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not np.all(arr > 0.0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return arr


def _scalar(name: str, value: Any, *, positive: bool = False) -> float:
    """Validated scalar parameter (see :func:`_param`)."""
    arr = _param(name, value, positive=positive)
    if arr.shape != ():
        raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
    return float(arr)


def _joint_vector(name: str, value: Any) -> np.ndarray:
    """Validated parameter broadcast to shape ``(3,)``."""
    return np.broadcast_to(_param(name, value), (3,)).copy()


def _per_joint(values: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """``values[..., None] * gain`` as a fresh float64 array of shape ``values.shape + (3,)``."""
    return np.broadcast_to(values[..., None] * gain, values.shape + (3,)).copy()


class Reference(ABC):
    """A desired joint trajectory.

    Subclasses set ``kind`` (their :func:`make_reference` name) and implement ``__call__``,
    ``period_hint`` and ``_params``.
    """

    kind: str

    @property
    @abstractmethod
    def period_hint(self) -> float | None:
        """Characteristic duration [s] for "first reference period" metrics, or ``None``."""

    @abstractmethod
    def __call__(self, t: float | np.ndarray) -> Trajectory:
        """Return ``(q_des [rad], dq_des [rad/s], ddq_des [rad/s²])``, each
        ``np.shape(t) + (3,)``."""

    @abstractmethod
    def _params(self) -> dict[str, Any]:
        """Constructor keyword arguments that rebuild this reference exactly."""

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q_des(0) [rad], dq_des(0) [rad/s])``, each ``(3,)`` read-only: the start of every
        episode, computed once per reference (a reference is not changed after it is made)."""
        cached = self.__dict__.get("_initial_state")
        if cached is None:
            q_des0, dq_des0, _ = self(0.0)
            for a in (q_des0, dq_des0):
                a.setflags(write=False)
            cached = self.__dict__["_initial_state"] = (q_des0, dq_des0)
        return cached

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable ``{"kind": ..., **params}``; ``make_reference(**d)`` rebuilds it."""
        params = {
            k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in self._params().items()
        }
        return {"kind": self.kind, **params}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.describe().items() if k != "kind")
        return f"{type(self).__name__}({args})"


class FilteredSquareWave(Reference):
    """Square wave pre-filtered by the critically damped filter ω_n² / (s + ω_n)².

    Per joint the wave is +A on [0, T/2), −A on [T/2, T), ... and 0 for t < 0; the filter
    starts at rest at 0, so ``q_des(0) = home`` and ``dq_des(0) = 0``. The output is the sum of the
    filter's step responses to the jumps of the wave (height A at t = 0, then ∓2A at t = k T/2),
    each h (1 − (1 + ω_n τ) e^{−ω_n τ}) for τ = t − t_k ≥ 0. q_des and dq_des are continuous;
    ddq_des jumps by h ω_n² at each switch instant, where it takes the value after the jump.

    Args:
        amplitude: A [rad], scalar or per-joint ``(3,)``; 0 holds a joint at ``home``.
        period: T [s] of the square wave, > 0.
        omega_n: filter bandwidth ω_n [rad/s], > 0.
        home: centre pose [rad], scalar or ``(3,)``.
        joints_amplitude: optional per-joint ``(3,)`` amplitude [rad] that replaces
            ``amplitude``; ``describe()`` reports it as ``amplitude``.
    """

    kind = "filtered_square"

    def __init__(
        self,
        amplitude: float | np.ndarray = 0.5,
        period: float = 8.0,
        omega_n: float = 2.0,
        home: float | np.ndarray = HOME_POSE,
        joints_amplitude: np.ndarray | None = None,
    ) -> None:
        if joints_amplitude is not None:
            amplitude = _param("joints_amplitude", joints_amplitude)
            if amplitude.shape != (3,):
                raise ValueError(
                    f"joints_amplitude must have shape (3,), got shape {amplitude.shape}"
                )
        self.amplitude = _param("amplitude", amplitude)
        self.period = _scalar("period", period, positive=True)
        self.omega_n = _scalar("omega_n", omega_n, positive=True)
        self.home = _joint_vector("home", home)
        # Most recent jumps whose transient has not yet decayed (see _DECAYED_OMEGA_TAU).
        self._n_live = math.ceil(_DECAYED_OMEGA_TAU / (self.omega_n * 0.5 * self.period)) + 1

    @property
    def period_hint(self) -> float:
        """The square wave's period T [s]."""
        return self.period

    def _params(self) -> dict[str, Any]:
        return {
            "amplitude": self.amplitude,
            "period": self.period,
            "omega_n": self.omega_n,
            "home": self.home,
        }

    def unit_response(self, t: float | np.ndarray) -> Trajectory:
        """Filtered unit-amplitude wave ``(y, y' [1/s], y'' [1/s²])``, each ``np.shape(t)``."""
        t = np.asarray(t, dtype=np.float64)
        w = self.omega_n
        half = 0.5 * self.period
        started = t >= 0.0
        # Index n of the last jump at or before t (-1 before the start) and the time since it.
        n = np.where(started, np.floor(t / half), -1.0)
        s = np.where(started, t - n * half, 0.0)
        sign_n = np.where(np.mod(n, 2.0) == 0.0, 1.0, -1.0)
        # The sum of all jump heights is the current wave level, so the filtered wave is that
        # level minus the still-decaying tails of the recent steps.
        y = np.where(started, sign_n, 0.0)
        yd = np.zeros_like(t)
        ydd = np.zeros_like(t)
        decay_since_last = np.exp(-w * s)
        for j in range(self._n_live):
            k = n - j
            # Jump k: +1 at t = 0, then -2, +2, ... (sign (-1)^k); jumps with k < 0 don't exist.
            h = np.where(k > 0.0, 2.0 * (-1.0) ** j * sign_n, np.where(k == 0.0, 1.0, 0.0))
            wtau = w * (s + j * half)
            decay = h * decay_since_last * math.exp(-w * j * half)
            y = y - decay * (1.0 + wtau)
            yd = yd + decay * w * wtau
            ydd = ydd + decay * (w * w) * (1.0 - wtau)
        return y, yd, ydd

    def __call__(self, t: float | np.ndarray) -> Trajectory:
        y, yd, ydd = self.unit_response(t)
        return (
            self.home + _per_joint(y, self.amplitude),
            _per_joint(yd, self.amplitude),
            _per_joint(ydd, self.amplitude),
        )


class Sinusoid(Reference):
    """``q_des = home + A sin(2π f t + φ)`` with exact derivatives.

    It does not start at rest unless ``phase`` (and ``home``) are chosen for that.

    Args:
        amplitude: A [rad], scalar or ``(3,)``.
        frequency_hz: f [Hz], scalar or ``(3,)``, > 0.
        phase: φ [rad], scalar or ``(3,)``.
        home: centre pose [rad], scalar or ``(3,)``.
    """

    kind = "sinusoid"

    def __init__(
        self,
        amplitude: float | np.ndarray,
        frequency_hz: float | np.ndarray,
        phase: float | np.ndarray = 0.0,
        home: float | np.ndarray = HOME_POSE,
    ) -> None:
        self.amplitude = _param("amplitude", amplitude)
        self.frequency_hz = _param("frequency_hz", frequency_hz, positive=True)
        self.phase = _param("phase", phase)
        self.home = _joint_vector("home", home)

    @property
    def period_hint(self) -> float:
        """1/f [s]; with per-joint frequencies the longest period, so every joint completes one."""
        return float(1.0 / np.min(self.frequency_hz))

    def _params(self) -> dict[str, Any]:
        return {
            "amplitude": self.amplitude,
            "frequency_hz": self.frequency_hz,
            "phase": self.phase,
            "home": self.home,
        }

    def __call__(self, t: float | np.ndarray) -> Trajectory:
        t = np.asarray(t, dtype=np.float64)[..., None]
        w = 2.0 * np.pi * self.frequency_hz
        arg = w * t + self.phase
        sin, cos = np.sin(arg), np.cos(arg)
        shape = t.shape[:-1] + (3,)
        return (
            np.broadcast_to(self.home + self.amplitude * sin, shape).copy(),
            np.broadcast_to(self.amplitude * w * cos, shape).copy(),
            np.broadcast_to(-self.amplitude * w * w * sin, shape).copy(),
        )


class QuinticMove(Reference):
    """Point-to-point move with zero velocity and acceleration at both ends.

    ``q_des = start + (goal − start) p(t / duration)`` with p(s) = 10s³ − 15s⁴ + 6s⁵; ``start``
    for t ≤ 0 and ``goal`` for t ≥ ``duration``. Peak speed 15/8 |goal − start| / duration at
    the midpoint.

    Args:
        start: initial pose [rad], scalar or ``(3,)``.
        goal: final pose [rad], scalar or ``(3,)``.
        duration: move time [s], > 0.
    """

    kind = "quintic"

    def __init__(
        self, start: float | np.ndarray, goal: float | np.ndarray, duration: float
    ) -> None:
        self.start = _joint_vector("start", start)
        self.goal = _joint_vector("goal", goal)
        self.duration = _scalar("duration", duration, positive=True)

    @property
    def period_hint(self) -> float:
        """The move duration [s]."""
        return self.duration

    def _params(self) -> dict[str, Any]:
        return {"start": self.start, "goal": self.goal, "duration": self.duration}

    def __call__(self, t: float | np.ndarray) -> Trajectory:
        d = self.duration
        s = np.clip(np.asarray(t, dtype=np.float64) / d, 0.0, 1.0)
        # p' and p'' vanish at s = 0 and 1, so clipping s also yields the constant end segments.
        p = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
        dp = s**2 * (30.0 + s * (-60.0 + 30.0 * s)) / d
        ddp = s * (60.0 + s * (-180.0 + 120.0 * s)) / (d * d)
        delta = self.goal - self.start
        # Blending start (1 − p) + goal p hits both end poses bit-exactly, unlike start + Δ p.
        q = _per_joint(1.0 - p, self.start) + _per_joint(p, self.goal)
        return q, _per_joint(dp, delta), _per_joint(ddp, delta)


class SetPoint(Reference):
    """Constant pose ``position`` [rad] (scalar or ``(3,)``) with zero derivatives."""

    kind = "setpoint"

    def __init__(self, position: float | np.ndarray = HOME_POSE) -> None:
        self.position = _joint_vector("position", position)

    @property
    def period_hint(self) -> None:
        """``None``: a set-point has no characteristic period."""
        return None

    def _params(self) -> dict[str, Any]:
        return {"position": self.position}

    def __call__(self, t: float | np.ndarray) -> Trajectory:
        shape = np.shape(t) + (3,)
        return np.broadcast_to(self.position, shape).copy(), np.zeros(shape), np.zeros(shape)


REFERENCE_KINDS: dict[str, type[Reference]] = {
    cls.kind: cls for cls in (FilteredSquareWave, Sinusoid, QuinticMove, SetPoint)
}
"""Accepted ``kind`` names of :func:`make_reference` and their classes."""


def make_reference(kind: str | Reference = "filtered_square", **params: Any) -> Reference:
    """Build a reference by ``kind`` name (a key of :data:`REFERENCE_KINDS`) and parameters.

    A :class:`Reference` passed as ``kind`` (with no ``params``) is returned unchanged.
    Raises ``ValueError`` naming ``kind`` for an unknown kind, or naming the parameter for an
    unknown, missing or invalid one.
    """
    if isinstance(kind, Reference):
        if params:
            raise ValueError(f"params {sorted(params)} cannot be combined with a Reference kind")
        return kind
    if not isinstance(kind, str) or kind not in REFERENCE_KINDS:
        raise ValueError(f"unknown reference kind={kind!r}; accepted: {sorted(REFERENCE_KINDS)}")
    cls = REFERENCE_KINDS[kind]
    signature = inspect.signature(cls)
    unknown = sorted(set(params) - set(signature.parameters))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {unknown} for kind={kind!r}; "
            f"accepted: {list(signature.parameters)}"
        )
    missing = [
        name
        for name, p in signature.parameters.items()
        if p.default is inspect.Parameter.empty and name not in params
    ]
    if missing:
        raise ValueError(f"missing required parameter(s) {missing} for kind={kind!r}")
    return cls(**params)


def as_reference(spec: Reference | dict[str, Any] | str | None) -> Reference:
    """Coerce ``spec`` to a :class:`Reference`.

    Accepts a Reference (returned as is), a ``describe()``-style dict (``"kind"`` defaults to
    ``"filtered_square"``), a kind name, or ``None`` for the paper's default
    :class:`FilteredSquareWave`. Raises ``TypeError`` for any other type of ``spec``.
    """
    if spec is None:
        return FilteredSquareWave()
    if isinstance(spec, (Reference, str)):
        return make_reference(spec)
    if isinstance(spec, dict):
        return make_reference(**spec)
    raise TypeError(f"spec must be a Reference, dict, str or None, got {type(spec).__name__}")
