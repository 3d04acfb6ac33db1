"""The tracking task over a batch of plants: the one implementation behind both the single
``PhantomTrackingEnv`` (n = 1) and the native ``PhantomTrackingVectorEnv`` (n = N).

Reward (dense, per control step, higher is better)::

    r = −( min(Σ_j (e_j / error_scale)², c_max)  +  torque_weight · Σ_j (τ_j / τ_max,j)² )

with e = q − q_des the true tracking error [rad] after the step and τ the applied torque. The two
terms are returned in ``info`` as ``tracking_cost`` and ``torque_cost``. The error term is
capped at c_max = 3 (FAILURE_ERROR / error_scale)², the cost of every joint off by half the
reference's amplitude, so one step costs at most c_max + 3·torque_weight (a bounded scale for
value functions). An episode that ends by divergence is charged that bound for every step it
did not play (``info["terminal_cost"]``): falling can never score better than playing the whole
episode, whatever the controller does meanwhile.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT, PARALLEL_MIN_BATCH, variant
from phantom_mmac.envs.episode import EpisodeFactory, EpisodeSeed, EpisodeSpec, reference_option
from phantom_mmac.envs.observation import OBS_DIM
from phantom_mmac.envs.plant import (
    I_STEPS,
    OK,
    P_T,
    TERMINATION_REASONS,
    PlantBatch,
    encoder_reading,
)
from phantom_mmac.envs.reference import Reference

ERROR_SCALE = 0.02  # rad: an error of this size costs 1 per joint and step
TORQUE_WEIGHT = 0.01
FAILURE_ERROR = 0.25  # rad: half the reference amplitude; beyond it tracking has failed
# Remaining steps charged after a divergence when the episode has no length (duration=None):
# the default episode's (24 s at 5 ms).
UNBOUNDED_EPISODE_STEPS = 4800


# The step's compiled pass takes a few buffers, its constants in one array (the package's
# kernels take at most 20 parameters, tests/test_signatures.py), and fills a few fresh arrays
# whose rows are what the step returns (each row contiguous, a new array each step):
# constants (C_COLS,): torque weights (3), error scale², cost cap, episode length [steps] for
# the terminal cost, max steps (−1: none), cost bound per step, encoder resolution (3),
# quantize (0/1)
C_WEIGHTS, C_SCALE2, C_CAP, C_LENGTH, C_MAX_STEPS, C_STEP_COST, C_RESOLUTION, C_QUANTIZE = (
    0, 3, 4, 5, 6, 7, 8, 11,
)  # fmt: skip
C_COLS = 12
# scalars (S_ROWS, n): time [s], tracking cost, torque cost, reward, terminal cost
S_T, S_TRACKING, S_TORQUE, S_REWARD, S_TERMINAL, S_ROWS = 0, 1, 2, 3, 4, 5
# flags (2, n) bool: terminated, truncated; states (2, n, 3): q, q̇ (copies for info)
F_TERMINATED, F_TRUNCATED = 0, 1


@nb.njit(inline="always", **JIT)
def _env_costs(i, q, ref, tau, constants, error, scalars):
    """Env i's ``error[i] = q[i] − ref[i, :3]``, capped tracking cost Σ e² / error scale² (at
    most the cap), torque cost Σ weight τ² and reward −(sum of both), into ``scalars[:, i]``
    (as ten NumPy calls they were a third of a single env's step).

    Both sums run over the joints in order, left to right; a single env and every lane of the
    vector env run this code, so their rewards are the same bits (tests/test_vector_env.py)."""
    e0, e1, e2 = q[i, 0] - ref[i, 0], q[i, 1] - ref[i, 1], q[i, 2] - ref[i, 2]
    error[i, 0], error[i, 1], error[i, 2] = e0, e1, e2
    cap = constants[C_CAP]
    cost = (e0 * e0 + e1 * e1 + e2 * e2) / constants[C_SCALE2]
    cost = cost if cost < cap else cap
    t0, t1, t2 = tau[i, 0], tau[i, 1], tau[i, 2]
    effort = t0 * t0 * constants[C_WEIGHTS] + t1 * t1 * constants[C_WEIGHTS + 1]
    effort = effort + t2 * t2 * constants[C_WEIGHTS + 2]
    scalars[S_TRACKING, i] = cost
    scalars[S_TORQUE, i] = effort
    scalars[S_REWARD, i] = -(cost + effort)


def _step_outputs_py(observe, q, dq, params, ints, code, tau, slot, tables, noise_counts, noise,
                     constants, obs, states, error, scalars, flags):  # fmt: skip
    """Everything a step returns besides the plant's torque and θ, for every env in one pass
    (the NumPy calls and temporaries it replaces were a sixth of a 4096-env step): with
    ``observe``, the observation ``obs (n, 12)`` (:func:`~phantom_mmac.envs.plant.encoder_reading`
    of ``q``, with ``noise`` [counts] where ``noise_counts`` > 0, and the reference row
    ``tables[slot[i], steps[i]]``, with each env's time and steps from the plant's buffers
    ``params``, ``ints``), else ``obs`` as given; then the step's end against the
    reference in ``obs[:, 3:]`` (below). Returns the number of envs that terminated, or −1, with
    nothing written, when observing and an env is past the tables' horizon (the caller then
    fills ``obs`` from the references' closed forms and calls again without ``observe``).

    After the observation, per env: copies of its state for ``info``, :func:`_env_costs`,
    whether it terminated (``code`` not OK: then the cost bound per step for each step of the
    episode's length it did not play, subtracted from its reward) or was truncated (the max
    steps reached). (Written here, not as an inlined function of its own: numba's inlining
    made that loop five times slower.)"""
    n = q.shape[0]
    steps = ints[:, I_STEPS]
    if observe:
        horizon = tables.shape[1] - 1
        for i in range(n):
            if steps[i] > horizon:
                return -1
    resolution, quantize = constants[C_RESOLUTION : C_RESOLUTION + 3], constants[C_QUANTIZE] > 0
    length, max_steps = int(constants[C_LENGTH]), int(constants[C_MAX_STEPS])
    ref = obs[:, 3:]
    ended = 0
    for i in nb.prange(n):
        if observe:
            for c in range(3):
                obs[i, c] = encoder_reading(
                    q[i, c], resolution[c], noise, i, c, noise_counts[i] > 0.0, quantize
                )
            row = tables[slot[i], steps[i]]
            for c in range(9):
                ref[i, c] = row[c]
        for c in range(3):
            states[0, i, c], states[1, i, c] = q[i, c], dq[i, c]
        scalars[S_T, i] = params[i, P_T]
        _env_costs(i, q, ref, tau, constants, error, scalars)
        terminated = code[i] != OK
        flags[F_TERMINATED, i] = terminated
        flags[F_TRUNCATED, i] = not terminated and 0 <= max_steps <= steps[i]
        scalars[S_TERMINAL, i] = 0.0
        if terminated:
            scalars[S_TERMINAL, i] = max(length - steps[i], 0) * constants[C_STEP_COST]
            scalars[S_REWARD, i] -= scalars[S_TERMINAL, i]
            ended += 1
    return ended


# serial for a few envs, over numba's threads from PARALLEL_MIN_BATCH envs: two compilations
# (see _numba.PARALLEL_MIN_BATCH on why not one with a run-time flag); the divisors are > 0, so
# no zero-division branch (error_model "numpy")
_STEP_OUTPUTS = (
    nb.njit(**JIT, error_model="numpy")(variant(_step_outputs_py, "_serial")),
    nb.njit(**JIT, error_model="numpy", parallel=True)(variant(_step_outputs_py, "_parallel")),
)


# The termination reason of each plant code ("" for OK), indexed by the code; object dtype,
# as info["termination_reason"] has always had (a copy is made by the indexing).
_REASON_OF_CODE = np.array(
    [TERMINATION_REASONS.get(c, "") for c in range(max(TERMINATION_REASONS) + 1)], dtype=object
)


class ReferenceTables:
    """Per-env references, sampled once at the control instants k·dt of an episode.

    The references are exact closed forms; tabulating them at reset moves their cost out of
    the step. Envs sharing one reference object share one table (the usual case). The tables
    are the rows of one array, :attr:`stack` ``(tables, horizon + 1, 9)``, so that a compiled
    step reads env i's row as ``stack[slot[i], step]``."""

    MAX_CACHED = 8

    def __init__(self, n: int, dt: float, horizon_steps: int) -> None:
        self.dt = dt
        self.horizon = horizon_steps
        self.slot = np.full(n, -1, dtype=np.int64)  # env -> its table's index in the stack
        self.stack = np.empty((0, horizon_steps + 1, 9))  # grown as references come
        self._references: list[Reference] = []  # of the tables, in stack order
        self._users: list[int] = []

    def set(self, i: int, reference: Reference) -> None:
        """Env ``i`` follows ``reference`` from its next step on."""
        k = self._table_of(reference)
        old = int(self.slot[i])
        if old >= 0:
            self._users[old] -= 1
        self._users[k] += 1
        self.slot[i] = k

    def set_many(self, envs: np.ndarray, reference: Reference) -> None:
        """Envs ``envs (k,)`` follow ``reference`` (one table for them all)."""
        k = self._table_of(reference)
        old = self.slot[envs]
        leaving = np.bincount(old[old >= 0], minlength=len(self._users))
        for j in np.flatnonzero(leaving):
            self._users[j] -= int(leaving[j])
        self._users[k] += len(envs)
        self.slot[envs] = k

    def _table_of(self, reference: Reference) -> int:
        """The index of ``reference``'s table in the stack, tabulated there if it is new."""
        k = next((j for j, r in enumerate(self._references) if r is reference), -1)
        if k < 0:
            self._evict_unused()
            k = len(self._references)
            if k == len(self.stack):
                grown = np.empty((max(1, 2 * k), *self.stack.shape[1:]))
                grown[:k] = self.stack[:k]
                self.stack = grown
            t = np.arange(self.horizon + 1) * self.dt
            self.stack[k] = np.concatenate(reference(t), axis=-1)
            self._references.append(reference)
            self._users.append(0)
        return k

    def _evict_unused(self) -> None:
        # Unused tables stay cached (the next reset usually reuses the same reference) until
        # there are too many; then they are dropped and the slots renumbered.
        if len(self._references) < self.MAX_CACHED:
            return
        keep = [k for k, users in enumerate(self._users) if users > 0]
        renumber = np.full(len(self._references) + 1, -1, dtype=np.int64)
        renumber[keep] = np.arange(len(keep))
        self.slot = renumber[self.slot]
        self.stack[: len(keep)] = self.stack[keep]
        self._references = [self._references[k] for k in keep]
        self._users = [self._users[k] for k in keep]

    def lookup(self, steps: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """``(k, 9)``: ``[q_des, dq_des, ddq_des]`` of envs ``index`` (all if None) at
        ``steps·dt``; beyond the tables' horizon from the references' closed forms."""
        slots = self.slot if index is None else self.slot[index]
        if steps.max() <= self.horizon:
            return self.stack[slots, steps]
        rows = self.stack[slots, np.minimum(steps, self.horizon)]
        for j in np.flatnonzero(steps > self.horizon):
            reference = self._references[slots[j]]
            rows[j] = np.concatenate(reference(steps[j : j + 1] * self.dt), axis=-1)[0]
        return rows


class TrackingCore:
    """Batched reset/step of the tracking task. Arrays only; the env classes adapt the API."""

    def __init__(
        self,
        n: int,
        factory: EpisodeFactory,
        duration: float | None,
        max_episode_steps: int | None = None,
        error_scale: float = ERROR_SCALE,
        torque_weight: float = TORQUE_WEIGHT,
    ) -> None:
        cfg = factory.plant_config
        if duration is not None and not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"duration must be a finite number > 0 s or None, got {duration!r}")
        if error_scale <= 0 or torque_weight < 0:
            raise ValueError("error_scale must be > 0 rad and torque_weight >= 0")
        limits = []
        if duration is not None:
            limits.append(int(round(duration / cfg.dt)))
        if max_episode_steps is not None:
            limits.append(int(max_episode_steps))
        self.max_steps = min(limits) if limits else None
        self.n = n
        self.factory = factory
        self.plant = PlantBatch(n, cfg)
        horizon = self.max_steps if self.max_steps is not None else int(round(60.0 / cfg.dt))
        self.references = ReferenceTables(n, cfg.dt, horizon)
        self.error_scale = error_scale
        self.torque_weight = torque_weight
        self._torque_weights = torque_weight / self.plant.tau_max**2
        self.error_cost_cap = 3 * (FAILURE_ERROR / error_scale) ** 2
        self.max_step_cost = self.error_cost_cap + 3 * torque_weight
        length = self.max_steps if self.max_steps is not None else UNBOUNDED_EPISODE_STEPS
        self._step_constants = np.concatenate([
            self._torque_weights,
            [error_scale**2, self.error_cost_cap, length,
             -1 if self.max_steps is None else self.max_steps, self.max_step_cost],
            self.plant.resolution, [1.0 if cfg.quantize else 0.0],
        ])  # fmt: skip

    def reset_envs(
        self,
        index: np.ndarray,
        seeds: Sequence[EpisodeSeed],
        options: Mapping[str, Any] | None,
    ) -> None:
        """Start new episodes in envs ``index`` with one seed each."""
        if options and "reference" in options:
            # one object for all these envs, so they share one reference table
            options = {**options, "reference": reference_option(options["reference"])}
        specs: list[EpisodeSpec] = self.factory.build_many(options, seeds)
        # episodes that draw nothing share one spec (build_many): its rows made once
        shared = not self.factory.draws(specs[0])
        distinct = specs[:1] if shared else specs
        k_max = max(len(s.schedule_t) for s in distinct)
        sched_t = np.full((len(distinct), k_max), np.inf)
        sched_theta = np.zeros((len(distinct), k_max, 8))
        sched_visc = np.zeros((len(distinct), k_max, 3))
        sched_coul = np.zeros((len(distinct), k_max, 3))
        for j, s in enumerate(distinct):
            sched_t[j, : len(s.schedule_t)] = s.schedule_t
            sched_theta[j, : len(s.schedule_t)] = s.schedule_theta
            sched_visc[j, : len(s.schedule_t)] = s.schedule_viscous
            sched_coul[j, : len(s.schedule_t)] = s.schedule_coulomb

        def rows(values: Any) -> np.ndarray:
            a = np.asarray(values)
            return np.repeat(a, len(specs), axis=0) if len(distinct) < len(specs) else a

        self.plant.load(
            index,
            theta=rows([s.theta for s in distinct]),
            q0=rows([s.q0 for s in distinct]),
            dq0=rows([s.dq0 for s in distinct]),
            viscous=rows([s.viscous for s in distinct]),
            coulomb=rows([s.coulomb for s in distinct]),
            disturbance=rows([s.disturbance for s in distinct]),
            delay=rows([s.delay for s in distinct]),
            noise_counts=rows([s.encoder_noise for s in distinct]),
            noise_rngs=[s.noise_rng for s in specs],
            schedule_t=rows(sched_t),
            schedule_theta=rows(sched_theta),
            schedule_viscous=rows(sched_visc),
            schedule_coulomb=rows(sched_coul),
        )
        if shared and len(specs) > 1:
            self.references.set_many(np.asarray(index, dtype=np.int64), specs[0].reference)
        else:
            for i, s in zip(index, specs, strict=True):
                self.references.set(int(i), s.reference)

    def validate_action(self, action: Any) -> np.ndarray:
        """Return the action as ``(n, 3)`` float64 or raise ``ValueError`` (shape, finiteness)."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape not in ((self.n, 3),) and not (self.n == 1 and a.shape == (3,)):
            expected = "(3,)" if self.n == 1 else f"({self.n}, 3)"
            raise ValueError(
                f"action must have shape {expected} (joint torques N·m), got {a.shape}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite (joint torques N·m), got {a}")
        return a.reshape(self.n, 3)

    def observe(
        self, index: np.ndarray | None = None, noise: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(obs (k, 12), reference (k, 9))`` now, for envs ``index`` (all when None), with
        the encoder noise ``noise`` if already drawn (see :meth:`PlantBatch.measure`)."""
        steps = self.plant.steps if index is None else self.plant.steps[index]
        ref = self.references.lookup(steps, index)
        obs = np.empty((len(steps), OBS_DIM))
        obs[:, :3] = self.plant.measure(index, noise)
        obs[:, 3:] = ref
        return obs, ref

    def reset_info(self, index: np.ndarray, ref: np.ndarray) -> dict[str, np.ndarray]:
        """Truth at the start of the episodes of envs ``index`` (zero torque so far)."""
        q = self.plant.q[index]
        return {
            "q": q.copy(),
            "dq": self.plant.dq[index].copy(),
            "tau": np.zeros_like(q),
            "theta": self.plant.theta[index].copy(),
            "tracking_error": q - ref[:, :3],
            "t": self.plant.t[index].copy(),
        }

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One control period for all envs: ``(obs, reward, terminated, truncated, info)``."""
        tau, theta, code = self.plant.step(action)
        plant, n = self.plant, self.n
        obs, states, error = np.empty((n, OBS_DIM)), np.empty((2, n, 3)), np.empty((n, 3))
        scalars, flags = np.empty((S_ROWS, n)), np.empty((2, n), dtype=bool)
        noise = plant.encoder_noise(plant.rows)
        params, ints = plant.clock_buffers  # t and steps as the plant keeps them
        args = (
            plant.q, plant.dq, params, ints, code, tau, self.references.slot,
            self.references.stack, plant.noise_counts, noise, self._step_constants, obs, states,
            error, scalars, flags,
        )  # fmt: skip
        kernel = _STEP_OUTPUTS[n >= PARALLEL_MIN_BATCH]  # the plant step started the threads
        ended = kernel(True, *args)
        if ended < 0:  # past the tables: the references' closed forms
            obs[:] = self.observe(noise=noise)[0]
            ended = kernel(False, *args)
        info = {  # the privileged truth, for metrics (never for a controller)
            "q": states[0],
            "dq": states[1],
            "tau": tau,
            "theta": theta,
            "tracking_error": error,
            "t": scalars[S_T],
            "tracking_cost": scalars[S_TRACKING],
            "torque_cost": scalars[S_TORQUE],
            "terminal_cost": scalars[S_TERMINAL],
        }
        if ended:  # one lookup for all envs (a Python loop took 1.6 ms for 4096)
            info["termination_reason"] = _REASON_OF_CODE[code]
        reward, terminated, truncated = scalars[S_REWARD], flags[F_TERMINATED], flags[F_TRUNCATED]
        return obs, reward, terminated, truncated, info
