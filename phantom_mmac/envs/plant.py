"""A batch of simulated PHANToM robots: what the hardware "is", independent of the task.

State per env: joint angles ``q (n, 3)`` [rad], velocities ``dq (n, 3)`` [rad/s], time ``t (n,)``
[s] and the plant parameters ``theta (n, 8)``. One :meth:`PlantBatch.step` is one control period:
saturate the commanded torque (physics), delay it by whole samples if asked, add the external
disturbance, integrate with fixed-step RK4 under zero-order hold, and check for divergence.
The encoder (:meth:`PlantBatch.measure`) quantizes the true angle, with optional noise.
"""

from __future__ import annotations

import dataclasses
import math
from numbers import Real

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT, PARALLEL_MIN_BATCH, start_threads, variant
from phantom_mmac.envs.dynamics import COULOMB_WIDTH_RANGE, coulomb_width_ok
from phantom_mmac.envs.integrator import rk4_lanes
from phantom_mmac.envs.kinematics import (
    COUPLING_MAX_Q2_MINUS_Q3,
    COUPLING_MAX_Q3_MINUS_Q2,
    JOINT_LOWER,
    JOINT_UPPER,
)
from phantom_mmac.envs.lane_block import (
    BLOCK_SIZE,
    LANE_JIT,
    LANES,
    lane_of,
    lane_state,
    load_lane,
)

# HEDM-5500 encoders, 1024 CPR (4096 counts/rev in quadrature), cable ratios 13.3 / 11.2 / 11.2
ENCODER_RESOLUTION = tuple(2.0 * math.pi / (4096.0 * r) for r in (13.3, 11.2, 11.2))  # rad/count
# Continuous joint torque limits: Maxon RE 25 nominal torque × cable ratio (docs/model.md §6.1)
TAU_MAX_CONTINUOUS = (0.380, 0.320, 0.320)  # N·m
TAU_MAX_STALL = (1.716, 1.445, 1.445)  # N·m

# Divergence codes returned by PlantBatch.step.
OK, NON_FINITE, RUNAWAY_SPEED, JOINT_LIMIT = 0, 1, 2, 3
TERMINATION_REASONS = {
    NON_FINITE: "non_finite_state",
    RUNAWAY_SPEED: "runaway_speed",
    JOINT_LIMIT: "joint_limit_exceeded",
}


SCALAR_FIELDS = (
    "dt", "n_substeps", "coulomb_velocity", "max_delay", "max_speed", "max_limit_excess"
)


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """Fixed properties of the simulated hardware and its integration (SI units).

    ``viscous`` [N·m·s/rad] and ``coulomb`` [N·m] are the MAHI-lab simulation placeholders
    (docs/model.md §6.4: not identified values); ``friction=False`` removes both.
    """

    dt: float = 0.005  # control period [s] (the paper's 200 Hz)
    n_substeps: int = 5  # RK4 sub-steps per control period
    tau_max: tuple[float, float, float] = TAU_MAX_CONTINUOUS
    friction: bool = True
    viscous: tuple[float, float, float] = (5e-4, 5e-4, 5e-4)
    coulomb: tuple[float, float, float] = (0.01, 0.01, 0.01)
    # [rad/s] width of the smooth (tanh) Coulomb term: its time constant M/(coulomb/width)
    # ≈ 12 ms spans many 1 ms RK4 sub-steps, so the default integration is accurate near rest
    coulomb_velocity: float = 0.05
    quantize: bool = True
    encoder_resolution: tuple[float, float, float] = ENCODER_RESOLUTION
    max_delay: int = 8  # largest actuation delay [samples] an episode may ask for
    max_speed: float = 50.0  # [rad/s] beyond this the episode is a runaway
    max_limit_excess: float = 0.5  # [rad] beyond the joint/coupling limits the episode ends

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, accepted: str) -> None:
            if not ok:
                raise ValueError(f"{name} must be {accepted}, got {getattr(self, name)!r}")

        for name in SCALAR_FIELDS:  # booleans are ints to Python, not durations or counts
            value = getattr(self, name)
            check(name, isinstance(value, Real) and not isinstance(value, bool), "a number")
        check("dt", self.dt > 0 and math.isfinite(self.dt), "a finite number > 0 s")
        check("n_substeps", int(self.n_substeps) == self.n_substeps >= 1, "an integer >= 1")
        for name in ("tau_max", "encoder_resolution"):
            v = np.asarray(getattr(self, name), dtype=float)
            check(
                name,
                v.shape == (3,) and bool(np.all(v > 0) and np.all(np.isfinite(v))),
                "3 finite numbers > 0",
            )
        for name in ("viscous", "coulomb"):
            v = np.asarray(getattr(self, name), dtype=float)
            check(
                name,
                v.shape == (3,) and bool(np.all(v >= 0) and np.all(np.isfinite(v))),
                "3 finite numbers >= 0",
            )
        check("coulomb_velocity", coulomb_width_ok(self.coulomb_velocity), COULOMB_WIDTH_RANGE)
        check("max_delay", int(self.max_delay) == self.max_delay >= 0, "an integer >= 0")
        check("max_speed", self.max_speed > 0, "> 0 rad/s")
        check("max_limit_excess", self.max_limit_excess > 0, "> 0 rad")


# The plant step's per-env data in a few buffers (:class:`PlantBatch`'s named arrays are views
# into them), the columns named here: numba's dispatcher costs about 0.1 µs per array argument,
# 19 arrays cost a single env about 1.5 µs per step more than these 9.
# per-env floats (n, P_COLS): θ (8), viscous (3), Coulomb (3), disturbance (3), t
P_THETA, P_VISCOUS, P_COULOMB, P_DISTURBANCE, P_T, P_COLS = 0, 8, 11, 14, 17, 18
# per-env integers (n, I_COLS): control periods so far, next schedule entry, delay [samples]
I_STEPS, I_SCHED_NEXT, I_DELAY, I_COLS = 0, 1, 2, 3
# schedule entries (n, K, S_COLS): switch time [s], θ (8), viscous (3), Coulomb (3)
S_T, S_THETA, S_VISCOUS, S_COULOMB, S_COLS = 0, 1, 9, 12, 15
# constants (L_COLS,): τ_max (3), joint limits (8), Coulomb width, dt, max speed, max excess
L_TAU_MAX, L_JOINT, L_VEPS, L_DT, L_SPEED, L_EXCESS, L_COLS = 0, 3, 11, 12, 13, 14, 15


@nb.njit(inline="always", **JIT)
def _actuate(
    n, tau_cmd, tau_max, delay_buf, delay, steps, t, sched_t, sched_theta, sched_visc,
    sched_coul, sched_next, theta, visc, coul, tau_out,
):  # fmt: skip
    """Env n's torque of this period into ``tau_out[n]`` (saturated, delayed) and its θ and
    friction (the schedule's entry in force)."""
    n_slots = delay_buf.shape[1]
    n_sched = sched_t.shape[1]
    for j in range(3):
        tau_sat = min(max(tau_cmd[n, j], -tau_max[j]), tau_max[j])  # saturation is physics
        if delay[n] > 0:
            delay_buf[n, steps[n] % n_slots, j] = tau_sat
            if steps[n] >= delay[n]:
                tau_sat = delay_buf[n, (steps[n] - delay[n]) % n_slots, j]
            else:
                tau_sat = 0.0  # nothing has reached the motors yet
        tau_out[n, j] = tau_sat
    # parameter changes take effect at the first control period starting at/after t_switch
    # element by element: a slice assignment compiles numba's shape-mismatch error message,
    # string formatting that was a fifth of a single env's cold compile
    while sched_next[n] < n_sched and t[n] + 1e-12 >= sched_t[n, sched_next[n]]:
        k = sched_next[n]
        for p in range(8):
            theta[n, p] = sched_theta[n, k, p]
        for j in range(3):
            visc[n, j] = sched_visc[n, k, j]
            coul[n, j] = sched_coul[n, k, j]
        sched_next[n] += 1


@nb.njit(inline="always", **JIT)
def _accept(
    n, x0, x1, x2, v0, v1, v2, q, dq, steps, t, dt, limits, max_speed, max_excess, code_out
):  # fmt: skip
    """Env n after the period: its clock, and its new state ``x0 … v2`` kept and checked
    (``code_out[n]``), or rejected if not finite."""
    steps[n] += 1
    t[n] = steps[n] * dt  # not a running sum: no drift over long episodes
    finite = math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2)
    if not (finite and math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2)):
        code_out[n] = NON_FINITE  # rejected: the state keeps its last finite value
        return
    q[n, 0], q[n, 1], q[n, 2] = x0, x1, x2
    dq[n, 0], dq[n, 1], dq[n, 2] = v0, v1, v2
    speed = max(abs(v0), abs(v1), abs(v2))
    excess = max(
        0.0,
        max(limits[0] - x0, x0 - limits[3]),
        max(limits[1] - x1, x1 - limits[4]),
        max(limits[2] - x2, x2 - limits[5]),
    )
    excess += max(x1 - x2 - limits[6], 0.0) + max(x2 - x1 - limits[7], 0.0)
    if speed > max_speed:
        code_out[n] = RUNAWAY_SPEED
    elif excess > max_excess:
        code_out[n] = JOINT_LIMIT
    else:
        code_out[n] = OK


def _plant_step_py(tau_cmd, q, dq, ints, params, delay_buf, sched, limits, n_substeps, tau_out,
                   theta_out, code_out):  # fmt: skip
    """One control period of every env under ``tau_cmd (n, 3)`` [N·m], fused, block by block
    of :data:`~.lane_block.LANES` envs: saturation, whole-sample delay, payload and friction
    schedule, disturbance, RK4 under zero-order hold (:func:`~.integrator.rk4_lanes`),
    divergence checks (see :meth:`PlantBatch.step`), on :class:`PlantBatch`'s buffers: ``q,
    dq (n, 3)`` [rad, rad/s], ``ints (n, I_COLS)``, ``params (n, P_COLS)``, ``delay_buf (n,
    max_delay + 1, 3)`` (a ring of saturated torques [N·m]), ``sched (n, K, S_COLS)`` (the
    schedule, inf-padded), ``limits (L_COLS,)`` (the column constants above say what each
    holds), ``n_substeps`` RK4 sub-steps per period; out: ``tau_out (n, 3)`` the torque that
    acted [N·m] (saturated, delayed), ``theta_out (n, 8)`` the plant θ during the period,
    ``code_out (n,)`` int8 OK or a key of TERMINATION_REASONS.

    The buffers' columns are named here, as views, before the loop; the kernel takes no
    records, which a parallel kernel cannot make itself (see ``_numba.PARALLEL_MIN_BATCH``):
    made in a compiled entry, they cost a second of a single env's cold compile."""
    t, steps, theta = params[:, P_T], ints[:, I_STEPS], params[:, P_THETA:P_VISCOUS]
    visc, coul = params[:, P_VISCOUS:P_COULOMB], params[:, P_COULOMB:P_DISTURBANCE]
    disturbance = params[:, P_DISTURBANCE:P_T]
    sched_next, delay = ints[:, I_SCHED_NEXT], ints[:, I_DELAY]
    sched_t, sched_theta = sched[:, :, S_T], sched[:, :, S_THETA:S_VISCOUS]
    sched_visc, sched_coul = sched[:, :, S_VISCOUS:S_COULOMB], sched[:, :, S_COULOMB:]
    tau_max, bounds = limits[L_TAU_MAX:L_JOINT], limits[L_JOINT:L_VEPS]
    v_eps, dt = limits[L_VEPS], limits[L_DT]
    max_speed, max_excess = limits[L_SPEED], limits[L_EXCESS]
    n_envs = q.shape[0]
    for k in nb.prange((n_envs + LANES - 1) // LANES):
        block = np.empty(BLOCK_SIZE)
        start = k * LANES
        m = min(LANES, n_envs - start)
        for b in range(m):
            _actuate(
                start + b, tau_cmd, tau_max, delay_buf, delay, steps, t, sched_t, sched_theta,
                sched_visc, sched_coul, sched_next, theta, visc, coul, tau_out,
            )  # fmt: skip
            for p in range(8):
                theta_out[start + b, p] = theta[start + b, p]
        for b in range(LANES):
            n = lane_of(start, b, n_envs)
            load_lane(
                block, b, q[n], dq[n], tau_out[n, 0] + disturbance[n, 0],
                tau_out[n, 1] + disturbance[n, 1], tau_out[n, 2] + disturbance[n, 2], theta[n],
                visc[n], coul[n],
            )  # fmt: skip
        rk4_lanes(block, v_eps, dt, n_substeps)
        for b in range(m):
            x0, x1, x2, v0, v1, v2 = lane_state(block, b)
            _accept(start + b, x0, x1, x2, v0, v1, v2, q, dq, steps, t, dt, bounds, max_speed,
                    max_excess, code_out)  # fmt: skip


# the plant step serially (up to PARALLEL_MIN_BATCH envs) or over blocks on all cores: two
# compilations (see _numba.PARALLEL_MIN_BATCH on why not one with a run-time flag)
_PLANT_STEPS = {
    "serial": nb.njit(**LANE_JIT)(variant(_plant_step_py, "_serial")),
    "parallel": nb.njit(parallel=True, **LANE_JIT)(variant(_plant_step_py, "_parallel")),
}


_VIEW_NAMES = ("theta", "viscous", "coulomb", "disturbance", "t", "steps", "delay")


class PlantBatch:
    """``n`` independent robots stepped together by one compiled kernel call."""

    def __init__(self, n: int, config: PlantConfig) -> None:
        self.n = n
        self.config = config
        self.tau_max = np.asarray(config.tau_max, dtype=np.float64)
        self.resolution = np.asarray(config.encoder_resolution, dtype=np.float64)
        self.q = np.zeros((n, 3))
        self.dq = np.zeros((n, 3))
        # the compiled step's buffers (see P_COLS); the named arrays below are views into them
        self._params = np.zeros((n, P_COLS))
        self._ints = np.zeros((n, I_COLS), dtype=np.int64)
        self._bind_views()
        self.noise_counts = np.zeros(n)  # encoder noise std [counts]
        self._any_noise = False
        self._noise_rngs: list[np.random.Generator | None] = [None] * n
        self._delay_buf = np.zeros((n, config.max_delay + 1, 3))
        self._sched = np.zeros((n, 1, S_COLS))  # the payload/friction schedule (see S_COLS)
        self._sched[:, :, S_T] = np.inf
        self.rows = np.arange(n)  # every env's index
        self._limits = np.concatenate(
            [
                self.tau_max, JOINT_LOWER, JOINT_UPPER,
                [COUPLING_MAX_Q2_MINUS_Q3, COUPLING_MAX_Q3_MINUS_Q2, config.coulomb_velocity,
                 config.dt, config.max_speed, config.max_limit_excess],
            ]
        ).astype(np.float64)  # fmt: skip
        self._n_substeps = int(config.n_substeps)

    @property
    def clock_buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """``(params (n, P_COLS), ints (n, I_COLS))``: the compiled step's buffers, for a
        kernel that reads each env's time (column ``P_T``) [s] and step count (``I_STEPS``)
        there: ``t`` and ``steps`` are views of them whose numba layout is contiguous for one
        env and strided for more (one more compilation), the buffers are C arrays always."""
        return self._params, self._ints

    def _bind_views(self) -> None:
        """The named per-env arrays as views into the step's buffers (see ``P_COLS``)."""
        self.theta = self._params[:, P_THETA:P_VISCOUS]  # (n, 8)
        self.viscous = self._params[:, P_VISCOUS:P_COULOMB]  # (n, 3) [N·m·s/rad]
        self.coulomb = self._params[:, P_COULOMB:P_DISTURBANCE]  # (n, 3) [N·m]
        self.disturbance = self._params[:, P_DISTURBANCE:P_T]  # (n, 3) [N·m]
        self.t = self._params[:, P_T]  # (n,) [s]
        self.steps = self._ints[:, I_STEPS]  # (n,) control periods
        self.delay = self._ints[:, I_DELAY]  # (n,) [samples]

    # pickle and deepcopy copy every array on its own, so views would come back as arrays
    # the step no longer writes (a training checkpoint pickles the env): they are left out
    # and bound again
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in _VIEW_NAMES}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def load(
        self,
        index: np.ndarray,
        *,
        theta: np.ndarray,
        q0: np.ndarray,
        dq0: np.ndarray,
        viscous: np.ndarray,
        coulomb: np.ndarray,
        disturbance: np.ndarray,
        delay: np.ndarray,
        noise_counts: np.ndarray,
        noise_rngs: list[np.random.Generator | None],
        schedule_t: np.ndarray,
        schedule_theta: np.ndarray,
        schedule_viscous: np.ndarray,
        schedule_coulomb: np.ndarray,
    ) -> None:
        """Start new episodes in the envs ``index (k,)``; each argument has leading dim k.

        ``schedule_t (k, K)`` (inf-padded) and ``schedule_theta (k, K, 8)``: from time
        ``schedule_t[i, j]`` on, the plant of env ``index[i]`` has θ = ``schedule_theta[i, j]``,
        and the friction coefficients ``schedule_viscous (k, K, 3)`` [N·m·s/rad] and
        ``schedule_coulomb (k, K, 3)`` [N·m] of entry j (they replace ``viscous``, ``coulomb``)."""
        index = np.asarray(index, dtype=np.int64)
        self.theta[index] = theta
        self.q[index] = q0
        self.dq[index] = dq0
        self.t[index] = 0.0
        self.steps[index] = 0
        self.viscous[index] = viscous
        self.coulomb[index] = coulomb
        self.disturbance[index] = disturbance
        self.delay[index] = delay
        self.noise_counts[index] = noise_counts
        self._any_noise = bool(np.any(self.noise_counts > 0))
        for i, rng in zip(index, noise_rngs, strict=True):
            self._noise_rngs[i] = rng
        self._delay_buf[index] = 0.0
        k_new = schedule_t.shape[1]
        if k_new > self._sched.shape[1]:
            pad = k_new - self._sched.shape[1]
            self._sched = np.pad(self._sched, ((0, 0), (0, pad), (0, 0)))
            self._sched[:, -pad:, S_T] = np.inf
        self._sched[index, :, S_T] = np.inf
        self._sched[index, :k_new, S_T] = schedule_t
        self._sched[index, :k_new, S_THETA:S_VISCOUS] = schedule_theta
        self._sched[index, :k_new, S_VISCOUS:S_COULOMB] = schedule_viscous
        self._sched[index, :k_new, S_COULOMB:] = schedule_coulomb
        self._ints[index, I_SCHED_NEXT] = 0

    def step(self, tau_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every env by one control period under the commanded torque ``(n, 3)`` [N·m].

        Returns ``(tau_applied (n, 3), theta_used (n, 8), code (n,))``: the saturated (and
        delayed) torque that acted, the plant θ during the period, and a divergence code
        (``OK`` or a key of ``TERMINATION_REASONS``). A non-finite result is rejected: those
        envs keep their previous state, so NaN never enters the state."""
        tau_cmd = np.ascontiguousarray(tau_cmd, dtype=np.float64)
        kind = "parallel" if self.n >= PARALLEL_MIN_BATCH else "serial"
        if kind == "parallel":
            start_threads()
        # fresh arrays, every entry written by the kernel: returned as they are, not copied
        tau, theta, code = np.empty((self.n, 3)), np.empty((self.n, 8)), np.empty(self.n, np.int8)
        _PLANT_STEPS[kind](
            tau_cmd, self.q, self.dq, self._ints, self._params, self._delay_buf, self._sched,
            self._limits, self._n_substeps, tau, theta, code,
        )  # fmt: skip
        return tau, theta, code

    @property
    def has_noise(self) -> bool:
        """Whether some env's encoder reading is noisy (each reading then draws)."""
        return self._any_noise

    def encoder_noise(self, envs: np.ndarray) -> np.ndarray:
        """This reading's encoder noise [counts] of envs ``envs (k,)``, ``(k, 3)``, drawn from
        each noisy env's own stream (so a batch equals single envs); ``(0, 3)`` when no env has
        noise (nothing is drawn, and :func:`encoder_reading` reads none)."""
        if not self._any_noise:
            return _NO_NOISE
        noise = np.zeros((len(envs), 3))
        for j in np.flatnonzero(self.noise_counts[envs] > 0):
            i = envs[j]
            noise[j] = self.noise_counts[i] * self._noise_rngs[i].standard_normal(3)
        return noise

    def measure(
        self, index: np.ndarray | None = None, noise: np.ndarray | None = None
    ) -> np.ndarray:
        """Encoder reading of envs ``index`` (all when None), ``(k, 3)`` [rad]: the true angle
        plus optional Gaussian noise (std in counts; ``noise``, the draw of
        :meth:`encoder_noise` for these envs, if made already), rounded to whole counts when
        quantization is on (:func:`encoder_reading`)."""
        envs = self.rows if index is None else np.asarray(index, dtype=np.int64)
        noise = self.encoder_noise(envs) if noise is None else noise
        out = np.empty((len(envs), 3))
        _read_encoders(
            self.q, envs, self.resolution, self.noise_counts, noise, self.config.quantize, out
        )
        return out


# writable, though nothing can be written into it: a read-only array is another numba type,
# the kernels reading it would be compiled once more for the noisy envs' writable draws
_NO_NOISE = np.zeros((0, 3))


@nb.njit(inline="always", **JIT)
def encoder_reading(q, resolution, noise, row, joint, noisy, quantize):
    """One encoder's reading [rad] of the true angle ``q`` [rad]: ``q / resolution`` counts,
    plus ``noise[row, joint]`` [counts] if ``noisy`` (without, nothing is added, so a reading of
    −0.0 stays −0.0; a batch without noise passes a ``(0, 3)`` array), rounded to whole counts
    (half to even) when ``quantize``, times ``resolution`` [rad/count]."""
    counts = q / resolution
    if noisy:
        counts += noise[row, joint]
    if quantize:
        counts = np.rint(counts)
    return counts * resolution


@nb.njit(**JIT)
def _read_encoders(q, envs, resolution, noise_counts, noise, quantize, out):
    """``out[j]`` := the encoder reading of env ``envs[j]`` (``noise`` row j, see
    :meth:`PlantBatch.encoder_noise`)."""
    for j in range(envs.shape[0]):
        i = envs[j]
        for c in range(3):
            out[j, c] = encoder_reading(
                q[i, c], resolution[c], noise, j, c, noise_counts[i] > 0.0, quantize
            )
