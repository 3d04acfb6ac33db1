"""The one interface of every controller: Stable-Baselines3's ``predict``, with internal state.

A :class:`Policy` maps encoder-only observations ``obs (12,)`` or ``(n, 12)`` (layout in
:mod:`phantom_mmac.envs.observation`) to joint torques [N·m] of the same batch shape::

    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)

Controllers are stateful (velocity estimate, θ̂, active model, dwell timer, regression
integrals). Like SB3's non-recurrent models they keep that state inside and pass ``state``
through untouched, which is all ``stable_baselines3.common.evaluation.evaluate_policy`` needs
(it calls nothing but ``predict``). Per-env state is allocated on the first call and whenever
the batch size changes; env i is re-initialised when ``episode_start[i]`` is true.

The fixed controllers are one class, :class:`ControllerPolicy`, composed of parts
(velocity source × control law × optional supervisor, see :mod:`phantom_mmac.policies.registry`);
each part is batched over envs, holds its own per-env state and re-initialises envs by mask.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from phantom_mmac._validate import integer, real_scalar
from phantom_mmac.envs.dynamics import regressor_and_trig
from phantom_mmac.envs.observation import OBS_DIM, split_observation
from phantom_mmac.policies.observer import VelocitySource
from phantom_mmac.policies.presets import CONTROL_PERIOD

N_JOINTS = 3
N_THETA = 8

TAU_LIMITS: np.ndarray = np.array([0.38, 0.32, 0.32])
"""Published continuous joint torque limits [N·m], (3,): Maxon RE 25 nominal torque × cable
ratio (docs/model.md §6.1), the limits the env saturates at. A policy may know them (they are
on the data sheet); it uses them to know the torque that actually acted, never the env's info."""
TAU_LIMITS.setflags(write=False)

#: the entries of ``Policy.diagnostics`` that evaluation records at every step
#: (:meth:`Policy.recorded_diagnostics`)
RECORDED_DIAGNOSTICS = ("theta_hat", "active_candidate", "switch_count", "theta_ls_since")


class SymmetricGain:
    """A constant symmetric positive definite gain matrix ``(m, m)`` applied to ``(n, m)`` rows.

    A diagonal matrix (all the paper's gains) is applied elementwise: on small batches that
    avoids a matrix-product dispatch, on large ones it is a few times cheaper."""

    def __init__(self, matrix: ArrayLike) -> None:
        self.matrix = np.array(matrix, dtype=np.float64)
        self.matrix.setflags(write=False)
        d = np.diagonal(self.matrix).copy()
        self.diagonal: np.ndarray | None = d if np.all(self.matrix == np.diag(d)) else None
        self._inverse = None if self.diagonal is not None else np.linalg.inv(self.matrix)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """K x for every row of ``x (..., m)``."""
        return x * self.diagonal if self.diagonal is not None else x @ self.matrix

    def quadratic(self, x: np.ndarray) -> np.ndarray:
        """xᵀ K x over the last axis of ``x (..., m)``, shape ``(...)``."""
        return np.einsum("...i,...i->...", x, self.apply(x))

    def inverse_quadratic(self, x: np.ndarray) -> np.ndarray:
        """xᵀ K⁻¹ x over the last axis of ``x (..., m)``, shape ``(...)``."""
        kx = x / self.diagonal if self.diagonal is not None else x @ self._inverse
        return np.einsum("...i,...i->...", x, kx)

    @property
    def for_metric(self) -> np.ndarray:
        """The gain as candidate searches take Γ: its ``(m,)`` diagonal or the matrix."""
        return self.diagonal if self.diagonal is not None else self.matrix


class Policy:
    """Base class: SB3 ``predict`` over a batch of envs, with per-env internal state.

    Subclasses implement ``_allocate(n)`` (fresh state for n envs), ``_reset_envs(mask, obs)``
    (re-initialise the envs where ``mask (n,)`` is true, ``obs (n, 12)`` being the episode's
    first observation) and ``_step(obs) -> (n, 3)`` (one control period).

    Args:
        dt: control period [s], > 0 (the env's step; the paper's 5 ms by default).

    A torque that comes out non-finite (an observation far outside the robot's range, or a
    diverged internal state) raises ``ValueError`` naming the envs; set ``check_finite`` to
    False to get it returned instead (evaluation does, to mark just that env as diverged).
    """

    check_finite: bool = True

    def __init__(self, dt: float = CONTROL_PERIOD) -> None:
        self._dt = real_scalar("dt", dt, positive=True)
        self._n_envs: int | None = None
        self._steps = np.zeros(0, dtype=np.int64)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def n_envs(self) -> int | None:
        """Batch size of the allocated state; ``None`` before the first call or after reset()."""
        return self._n_envs

    def step_index(self) -> np.ndarray:
        """Index k of the step last acted on in each env's episode, ``(n,)`` int (time k·dt).

        Time is kept as an integer step count, so equal intervals compare exactly."""
        return self._steps - 1

    def predict(
        self,
        observation: ArrayLike,
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Torques for ``observation (12,)`` or ``(n, 12)``: ``(action, state)``.

        ``action`` is float64 [N·m] of shape ``(3,)`` or ``(n, 3)``, unclipped (saturation is
        the plant's). ``state`` is returned as given (the state is internal). ``episode_start``:
        ``None``, a bool, or bool ``(n,)``; env i starts a new episode where it is true (and
        every env does on the first call or when n changes). ``deterministic`` is accepted for
        SB3 compatibility; fixed controllers are deterministic either way, a learned policy's
        ``_step`` reads it as ``self._deterministic``.
        """
        obs, batched = self._validate_observation(observation)
        starts = self._validate_episode_start(episode_start, obs.shape[0])
        action = self._predict_valid(obs, starts, deterministic)
        return (action if batched else action[0]), state

    def _predict_valid(
        self, obs: np.ndarray, starts: np.ndarray, deterministic: bool = True
    ) -> np.ndarray:
        """:meth:`predict` of inputs already validated: ``obs (n, 12)`` float64 and finite,
        ``starts (n,)`` bool (read, not kept); returns the torques ``(n, 3)``. A policy that
        acts through another calls this with its own validated inputs, so they are checked
        once, where they enter."""
        self._deterministic = bool(deterministic)
        self._begin_step(obs, starts)
        action = self._step(obs)
        if self.check_finite:
            bad = ~np.isfinite(action).all(axis=1)
            if bad.any():
                rows = np.flatnonzero(bad)
                raise ValueError(
                    f"the torque of env(s) {rows.tolist()[:10]} is not finite; their "
                    f"observations reach |obs| = {np.abs(obs[rows]).max():.3g} (angles in rad, "
                    "velocities in rad/s): outside what the controller can compute with"
                )
        return action

    def reset(self) -> None:
        """Forget all per-env state; the next ``predict`` starts every env afresh."""
        self._n_envs = None

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Per-env internals after the last step (copies), recorded by evaluation each step.

        Keys: ``theta_hat (n, 8)`` θ used by the control law (NaN where a policy has none),
        ``active_candidate (n,)`` int (−1: adapted θ̂ or none), ``switch_count (n,)`` int,
        ``theta_ls (n, 8)`` least-squares θ of Alg. 2 (NaN until available or when absent),
        ``delta_w (n,)`` most negative ΔW_i of Alg. 2 [J] (NaN likewise), ``theta_ls_since
        (n,)`` time [s since the episode start] θ_LS was first available (NaN until then and
        without Alg. 2), ``dq_hat (n, 3)`` velocity estimate [rad/s] (NaN without one).
        """
        n = self._require_state()
        return {
            "theta_hat": np.full((n, N_THETA), np.nan),
            "active_candidate": np.full(n, -1, dtype=np.int64),
            "switch_count": np.zeros(n, dtype=np.int64),
            "theta_ls": np.full((n, N_THETA), np.nan),
            "delta_w": np.full(n, np.nan),
            "theta_ls_since": np.full(n, np.nan),
            "dq_hat": np.full((n, N_JOINTS), np.nan),
        }

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        """The entries of :meth:`diagnostics` that evaluation records at every step
        (:data:`RECORDED_DIAGNOSTICS`), without the copies: the policy's own arrays, to be read
        before its next step and never written. An entry may be left out where it would hold
        only diagnostics' default in every env (NaN, −1 or 0). This one takes them from
        :meth:`diagnostics`, so a subclass that overrides that one is recorded right; the
        policies of this package override it to skip the copies."""
        out = self.diagnostics()
        return {k: out[k] for k in RECORDED_DIAGNOSTICS if k in out}

    def switch_times(self, i: int) -> list[float]:
        """Times [s since the episode start] of env ``i``'s switches in its current episode."""
        self._check_env_index(i)
        return []

    def _begin_step(self, obs: np.ndarray, starts: np.ndarray) -> None:
        """(Re)allocate, restart the envs that start an episode and count the step: everything
        :meth:`predict` does between validating ``obs (n, 12)``, ``starts (n,)`` and ``_step``."""
        n = obs.shape[0]
        if self._n_envs != n:
            self._allocate(n)
            self._n_envs = n
            self._steps = np.zeros(n, dtype=np.int64)
            starts = np.ones(n, dtype=bool)
        if starts.any():
            self._steps[starts] = 0
            self._reset_envs(starts, obs)
        self._steps += 1

    # ---- subclass hooks -------------------------------------------------------------------
    def _allocate(self, n: int) -> None:
        raise NotImplementedError

    def _reset_envs(self, mask: np.ndarray, obs: np.ndarray) -> None:
        raise NotImplementedError

    def _step(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # ---- validation -----------------------------------------------------------------------
    def _require_state(self) -> int:
        if self._n_envs is None:
            raise RuntimeError(f"{type(self).__name__}: no state yet; call predict() first")
        return self._n_envs

    def _check_env_index(self, i: int) -> int:
        return integer("env index i", i, 0, self._require_state() - 1)

    @staticmethod
    def _validate_observation(observation: ArrayLike) -> tuple[np.ndarray, bool]:
        try:
            obs = np.asarray(observation, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"observation must be a real array of shape ({OBS_DIM},) or (n, {OBS_DIM})"
            ) from None
        if obs.ndim not in (1, 2) or obs.shape[-1] != OBS_DIM or obs.shape[0] == 0:
            raise ValueError(
                f"observation must have shape ({OBS_DIM},) or (n, {OBS_DIM}) with n >= 1, "
                f"got {obs.shape}"
            )
        if not np.isfinite(obs).all():
            raise ValueError("observation must be finite (no NaN or inf)")
        return (obs, True) if obs.ndim == 2 else (obs[None], False)

    @staticmethod
    def _validate_episode_start(episode_start: ArrayLike | None, n: int) -> np.ndarray:
        if episode_start is None:
            return np.zeros(n, dtype=bool)
        arr = np.asarray(episode_start)
        if arr.dtype == np.bool_ and arr.shape == (n,):  # the common case: a copy, as below
            return arr.copy()
        if arr.dtype.kind not in "biu" or arr.shape not in ((), (n,)):
            raise ValueError(
                f"episode_start must be None, a bool or a bool array of shape ({n},), "
                f"got {episode_start!r}"
            )
        if arr.dtype.kind != "b" and not np.all((arr == 0) | (arr == 1)):
            raise ValueError(f"episode_start must hold booleans (or 0/1), got {episode_start!r}")
        return np.broadcast_to(arr.astype(bool), (n,)).copy()


@dataclasses.dataclass
class TrackingSignals:
    """The quantities of one control step for a batch of n envs (SI; every array ``(n, …)``).

    ``q``, ``dq``: position and velocity estimates from the velocity source [rad, rad/s];
    ``q_des``, ``dq_des``, ``ddq_des``: reference [rad, rad/s, rad/s²]; ``e1 = q − q_des``,
    ``e2 = q̇ − q̇_d``; ``lam = λ0/(1 + ‖e1‖)`` [1/s] ``(n,)``; ``s = e2 + λ e1`` [rad/s];
    ``dq_r = q̇_d − λ e1`` [rad/s]; ``step`` int ``(n,)``: index k of this step in the episode
    (time k·dt); ``y`` the CAC regressor Y(q, q̇_r, q̇_d, q̈_d) ``(n, 3, 8)`` and ``trig`` the
    sines and cosines of q it used ``(n, 6)`` (``dynamics.regressor_and_trig``; both None when
    no part needs the regressor).
    """

    q: np.ndarray
    dq: np.ndarray
    q_des: np.ndarray
    dq_des: np.ndarray
    ddq_des: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    lam: np.ndarray
    s: np.ndarray
    dq_r: np.ndarray
    step: np.ndarray
    y: np.ndarray | None = None
    trig: np.ndarray | None = None


class ControlLaw(Protocol):
    """τ from the tracking signals, per env; may hold per-env state (θ̂)."""

    needs_regressor: bool

    def allocate(self, n: int) -> None:
        """Make the per-env state of ``n`` envs, each at its initial value."""
        ...

    def reset(self, mask: np.ndarray) -> None:
        """Put the envs of ``mask (n,)`` bool back to their initial state (a new episode)."""
        ...

    def torque(self, sig: TrackingSignals, theta: np.ndarray | None = None) -> np.ndarray:
        """Joint torques ``(n, 3)`` [N·m] of this step, with ``theta (n, 8)`` if a supervisor
        chose it, else with the law's own θ (θ̂ for CAC)."""
        ...

    def adapt(self, sig: TrackingSignals, mask: np.ndarray | None = None) -> None:
        """Update the per-env state after the torque (CAC: one step of θ̂'s adaptation law),
        for every env or only where ``mask (n,)`` is true."""
        ...

    def theta_in_loop(self) -> np.ndarray | None:
        """θ ``(n, 8)`` the last torque used, or None for a law without θ (PD)."""
        ...


class Supervisor(Protocol):
    """Multiple-model logic around an adaptive law: chooses the θ the law uses each step."""

    def allocate(self, n: int) -> None:
        """Make the per-env state of ``n`` envs (active model, dwell timer, regression)."""
        ...

    def reset(self, mask: np.ndarray) -> None:
        """Put the envs of ``mask (n,)`` bool back to their initial state (a new episode)."""
        ...

    def update(self, sig: TrackingSignals, law: Any) -> None:
        """After the signals, before the choice: take in this step's measurement (Alg. 2: its
        regression, θ_LS, nearest candidate and ΔW). An external decider reads the result
        between :meth:`update` and :meth:`select` (see ``ControllerPolicy.prepare``)."""
        ...

    def select(self, sig: TrackingSignals, law: Any) -> tuple[np.ndarray, np.ndarray | None]:
        """Before the torque: (θ for the law ``(n, 8)``, envs whose θ̂ adapts or None = all)."""
        ...

    def observe(self, sig: TrackingSignals, tau: np.ndarray) -> None:
        """After the torque: the commanded torque ``(n, 3)`` [N·m] of this step."""
        ...

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The supervisor's per-env internals after the last step (copies), with the keys
        and shapes of :meth:`Policy.diagnostics` it owns (``active_candidate``, ``theta_ls``…)."""
        ...

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        """Those of the :meth:`diagnostics` entries in ``RECORDED_DIAGNOSTICS``, without the
        copies (``Policy.recorded_diagnostics``)."""
        ...

    def switch_times(self, i: int) -> list[float]:
        """Times [s since the episode start] of env ``i``'s switches in its current episode."""
        ...


class ControllerPolicy(Policy):
    """A fixed controller composed of a velocity source, a control law and a supervisor.

    Per step: (q̂, q̇̂) from the velocity source; the tracking signals (e1, e2, λ, S, q̇_r and,
    if a part needs it, Y); the supervisor (if any) takes in the measurement (``update``) and
    picks the θ the law uses (``select``); the law's torque; the law's adaptation; the
    supervisor sees the torque. ``lambda0`` [1/s] is the paper's λ0 in λ = λ0/(1 + ‖e1‖).
    ``name`` and ``config`` (the resolved settings, as
    :func:`~phantom_mmac.policies.registry.make_policy` records them) describe the policy.

    **Two-phase stepping** (for an external decider, e.g. the switching RL task):
    ``prepare(obs, episode_start)`` then ``act()`` is exactly one ``predict`` split where the
    supervisor's choice is made: ``prepare`` runs everything up to and including the
    supervisor's ``update`` (velocity estimate, signals, Alg. 2's regression and candidate
    search), so the decider can read ``supervisor`` and ``law`` state and, with Alg. 2 in
    external-decision mode, request resets (``InstantaneousSupervisor.request_reset``);
    ``act()`` then makes the choice, returns the torque and adapts.
    """

    def __init__(
        self,
        velocity: VelocitySource,
        law: ControlLaw,
        lambda0: float,
        supervisor: Supervisor | None = None,
        dt: float = CONTROL_PERIOD,
        name: str = "controller",
        config: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(dt)
        if abs(velocity.dt - self._dt) > 1e-12 * self._dt:
            raise ValueError(f"velocity source dt {velocity.dt} differs from the policy dt {dt}")
        self.velocity = velocity
        self.law = law
        self.supervisor = supervisor
        self.lambda0 = real_scalar("lambda0", lambda0, positive=True)
        self.name = name
        self.config = dict(config or {})
        self._needs_regressor = law.needs_regressor or supervisor is not None
        self._dq_hat = np.zeros((0, N_JOINTS))
        self._pending: tuple[TrackingSignals, bool] | None = None
        self._signals: TrackingSignals | None = None

    def __repr__(self) -> str:
        return f"ControllerPolicy(name={self.name!r}, dt={self._dt})"

    def _allocate(self, n: int) -> None:
        self.velocity.reset(n)
        self.law.allocate(n)
        if self.supervisor is not None:
            self.supervisor.allocate(n)
        self._dq_hat = np.zeros((n, N_JOINTS))

    def _reset_envs(self, mask: np.ndarray, obs: np.ndarray) -> None:
        q_enc, q_des, dq_des, _ = split_observation(obs)
        self.velocity.reset(len(mask), mask, q_meas=q_enc, q_des=q_des, dq_des=dq_des)
        self.law.reset(mask)
        if self.supervisor is not None:
            self.supervisor.reset(mask)
        self._dq_hat[mask] = 0.0

    def _step(self, obs: np.ndarray) -> np.ndarray:
        return self._act(self._sense(obs))

    def _sense(self, obs: np.ndarray) -> TrackingSignals:
        q_enc, q_des, dq_des, ddq_des = split_observation(obs)
        q, dq = self.velocity._advance(q_enc, q_des, dq_des)  # slices of a validated obs
        self._dq_hat = dq
        sig = tracking_signals(
            q, dq, q_des, dq_des, ddq_des, self.lambda0, self.step_index(), self._needs_regressor
        )
        if self.supervisor is not None:
            self.supervisor.update(sig, self.law)
        self._signals = sig
        return sig

    def _act(self, sig: TrackingSignals) -> np.ndarray:
        if self.supervisor is None:
            tau = self.law.torque(sig)
            self.law.adapt(sig)
            return tau
        theta, adapting = self.supervisor.select(sig, self.law)
        tau = self.law.torque(sig, theta)
        self.law.adapt(sig, adapting)
        self.supervisor.observe(sig, tau)
        return tau

    def prepare(self, observation: ArrayLike, episode_start: ArrayLike | None = None) -> None:
        """First phase of one :meth:`predict`: everything before the supervisor's choice.

        Same arguments and validation as :meth:`predict`. Afterwards the velocity estimate
        (``diagnostics()["dq_hat"]``), θ̂ (``law.theta_hat``) and the supervisor's state of this
        step (Alg. 2: θ_LS, the nearest candidate and its ΔW) can be read, and resets requested.
        Call :meth:`act` next; a second ``prepare`` before it would take in two measurements
        for one torque."""
        obs, batched = self._validate_observation(observation)
        starts = self._validate_episode_start(episode_start, obs.shape[0])
        self._prepare_valid(obs, starts, batched)

    def _prepare_valid(self, obs: np.ndarray, starts: np.ndarray, batched: bool = True) -> None:
        """:meth:`prepare` of inputs already validated (as for :meth:`_predict_valid`); the
        torque :meth:`act` then returns is ``(n, 3)`` if ``batched``, else ``(3,)``."""
        self._begin_step(obs, starts)
        self._pending = (self._sense(obs), batched)

    @property
    def signals(self) -> TrackingSignals | None:
        """The tracking signals (q̂, q̇̂, e1, e2, S, …) of the step last sensed (by ``predict`` or
        ``prepare``); None before the first. Read-only use: the arrays are the policy's."""
        return self._signals

    def act(self) -> np.ndarray:
        """Second phase: the supervisor's choice, the torque ``(3,)`` or ``(n, 3)`` [N·m] (as
        :meth:`predict` returns it) and the adaptation. ``RuntimeError`` without :meth:`prepare`."""
        pending = getattr(self, "_pending", None)
        if pending is None:
            raise RuntimeError("act() needs a prepare() of this step first")
        self._pending = None
        sig, batched = pending
        tau = self._act(sig)
        return tau if batched else tau[0]

    def diagnostics(self) -> dict[str, np.ndarray]:
        """:meth:`Policy.diagnostics` with the law's θ in the loop as ``theta_hat (n, 8)``, the
        velocity estimate ``dq_hat (n, 3)`` [rad/s] and the supervisor's entries."""
        out = super().diagnostics()
        theta = self.law.theta_in_loop()
        if theta is not None:
            out["theta_hat"] = theta.copy()
        out["dq_hat"] = self._dq_hat.copy()
        if self.supervisor is not None:
            out.update(self.supervisor.diagnostics())
        return out

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        """:meth:`Policy.recorded_diagnostics`: θ in the loop (none for a law without θ) and
        the supervisor's entries."""
        theta = self.law.theta_in_loop()
        out = {} if theta is None else {"theta_hat": theta}
        if self.supervisor is not None:
            out.update(self.supervisor.recorded_diagnostics())
        return out

    def switch_times(self, i: int) -> list[float]:
        """Times [s since the episode start] of env ``i``'s switches in its current episode
        (none without a supervisor)."""
        i = self._check_env_index(i)
        return [] if self.supervisor is None else self.supervisor.switch_times(i)


def tracking_signals(
    q: np.ndarray,
    dq: np.ndarray,
    q_des: np.ndarray,
    dq_des: np.ndarray,
    ddq_des: np.ndarray,
    lambda0: float,
    step: np.ndarray,
    with_regressor: bool = True,
) -> TrackingSignals:
    """The paper's CAC signals (section 2) for ``(n, 3)`` inputs; see :class:`TrackingSignals`.

    λ = λ0/(1 + ‖e1‖) shrinks the sliding-surface slope for large errors, so the reference
    velocity q̇_r = q̇_d − λ e1 stays bounded; the regressor, if asked for, is
    ``regressor(q, q̇_r, q̇_d, q̈_d)`` (Y θ = M(q) q̈_d + C(q, q̇_r) q̇_d + G(q)).
    """
    e1 = q - q_des
    e2 = dq - dq_des
    lam = lambda0 / (1.0 + np.sqrt(np.einsum("ni,ni->n", e1, e1)))
    lam_e1 = lam[:, None] * e1
    dq_r = dq_des - lam_e1
    y, trig = regressor_and_trig(q, dq_r, dq_des, ddq_des) if with_regressor else (None, None)
    return TrackingSignals(
        q, dq, q_des, dq_des, ddq_des, e1, e2, lam, e2 + lam_e1, dq_r, step, y, trig
    )
