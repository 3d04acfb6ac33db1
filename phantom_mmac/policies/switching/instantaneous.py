"""Algorithm 2 — :class:`InstantaneousSupervisor` (mm_instant: Theorem 2; mm_instant_ofb: Thm 3).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from phantom_mmac._numba import PARALLEL_MIN_BATCH, start_threads
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import TAU_LIMITS, SymmetricGain, TrackingSignals
from phantom_mmac.policies.candidates import (
    CandidateGrid,
    CandidateSet,
    Metric,
)
from phantom_mmac.policies.lane_layout import BLOCK_SIZE, LANES, STATE_SIZE, n_blocks
from phantom_mmac.policies.switching.kernel import (
    _CHUNKS_PER_THREAD,
    _P,
    _WORK_SIZE,
    EnvState,
    GridTables,
    Settings,
    SwitchState,
    _delta_w_rows,
    decide_rows,
    gain_record,
    instant_chunks,
    instant_range,
    request_resets,
)
from phantom_mmac.policies.switching.prediction import MomentumPrediction, PaperPrediction, _trig
from phantom_mmac.policies.switching.switch_log import _SwitchLog

# The gate on ξ before θ_LS is used (docs/controllers.md, "When θ_LS is used"):
# "wellposed" (default, the paper's reading: θ_LS as soon as ξ is numerically invertible) or
# "identified" (a departure: wait until ξ is excited enough for θ_LS to be accurate).
GATES = ("wellposed", "identified")
DEFAULT_GATE = "wellposed"
# λ_min(ξ_s)/trace ξ_s > √u (u the float64 unit round-off) bounds cond(ξ_s) < 1/√u ≈ 6.7e7:
# the round-off of accumulating ξ over an episode (≈ N·u ≈ 1e-12 for N = 4800 steps) times
# cond stays below 1e-4 relative in θ_LS, and the Cholesky solve keeps at least half of
# float64's digits. Below it, ξ is not numerically invertible; it says nothing of accuracy.
WELLPOSED_RATIO = math.sqrt(float(np.finfo(np.float64).eps))  # ≈ 1.49e-8
# gate="identified": θ_LS used only once identified (first at 4.3 s on the nominal plant).
DEFAULT_EXCITATION_THRESHOLD = 1e-5  # λ_min/trace of ξ_s; lowest tested keeping θ_LS in a cell
DEFAULT_EXCITATION_FLOOR = 1e-6  # λ_min(ξ_s) [N²·m²·s] = (1 mN·m)² over 1 s: a tiny ξ never


class InstantaneousSupervisor:
    """Algorithm 2 over a candidate set (see the module docstring).

    Each step is one compiled pass per env (:meth:`update`): the prediction model's rows, the
    regression (ξ, β, gate, θ_LS), the search for the nearest candidate (in the pass itself for
    a grid with diagonal Γ, the usual case; a list or a non-diagonal Γ is searched by
    ``candidates.nearest`` between two passes), ΔW and the reset rule. On n ≥ 256 envs the pass
    runs on all cores.

    **External-decision mode** (``automatic=False``): everything is computed as above (θ_LS,
    the nearest candidate and its ΔW, in :meth:`diagnostics`), but θ̂ is reset only where a
    decider asked for it with :meth:`request_reset`; the law is then plain CAC between resets.
    :meth:`ranked_candidates` gives a decider the k candidates with the lowest ΔW. A decider
    drives the policy in two phases (``ControllerPolicy.prepare`` → read, request → ``act``),
    so its choice at step k is based on this step's θ_LS, exactly as Algorithm 2's own.

    Args:
        candidates: the θ_i (e.g. the paper's 11⁸ grid), SI.
        gamma: CAC's Γ (the metric of ΔW).
        dwell: t_d [s] ≥ 0 between resets; below dt it means one step.
        dt: control period [s].
        prediction: a torque-prediction model (:func:`make_prediction_model`).
        forgetting: f [1/s] ≥ 0 of ξ̇ = YᵀY − f ξ (0: plain integrals).
        theta_scale: B ``(8,)`` > 0 of the gate (the grid half-widths).
        gate: ``"wellposed"`` (threshold :data:`WELLPOSED_RATIO`, floor 0) or ``"identified"``
            (the two values below).
        excitation_threshold: gate="identified": λ_min(ξ_s)/trace(ξ_s) needed, in (0, 1/8].
        excitation_floor: gate="identified": λ_min(ξ_s) needed [N²·m²·s], ≥ 0.
        automatic: Algorithm 2's own reset rule (True) or external decisions (False).
    """

    def __init__(
        self,
        candidates: CandidateSet,
        gamma: SymmetricGain,
        dwell: float,
        dt: float,
        prediction: PaperPrediction | MomentumPrediction,
        forgetting: float,
        theta_scale: np.ndarray,
        gate: str = DEFAULT_GATE,
        excitation_threshold: float = DEFAULT_EXCITATION_THRESHOLD,
        excitation_floor: float = DEFAULT_EXCITATION_FLOOR,
        automatic: bool = True,
    ) -> None:
        if gate not in GATES:
            raise ValueError(f"gate must be one of {GATES}, got {gate!r}")
        self.gate = gate
        if gate == "wellposed":
            excitation_threshold, excitation_floor = WELLPOSED_RATIO, 0.0
        self.gamma = gamma
        self.dwell = float(dwell)
        self.dt = float(dt)
        self.prediction = prediction
        self.forgetting = float(forgetting)
        self.theta_scale = np.array(theta_scale, dtype=np.float64)
        self.excitation_threshold = float(excitation_threshold)
        self.excitation_floor = float(excitation_floor)
        p = self.theta_scale.size
        if p != _P or candidates.n_params != _P:
            raise ValueError(f"Algorithm 2 works on the {_P} parameters θ1 … θ{_P}")
        self._diagonal = gamma.diagonal is not None
        self._gain = tuple(gain_record(gamma))  # the kernels' records travel as plain tuples
        self._decay = math.exp(-self.forgetting * self.dt)
        self._momentum = isinstance(prediction, MomentumPrediction)
        self._log = _SwitchLog(self.dt)
        self._automatic = bool(automatic)
        self._state: tuple | None = None  # the step's records, made by allocate()
        self.candidates = candidates

    @property
    def candidates(self) -> CandidateSet:
        """The candidate set searched (assignable; the search tables follow)."""
        return self._candidates

    @candidates.setter
    def candidates(self, value: CandidateSet) -> None:
        self._candidates = value
        self.metric = Metric(self.gamma.for_metric, value.n_params)  # Γ validated once
        self._search = isinstance(value, CandidateGrid) and self.metric.is_diagonal
        if self._search:
            values, offsets, inv_step = value.search_tables
            grid = GridTables(values=values, offsets=offsets, inv_step=inv_step)
        else:  # placeholders of the types the kernel reads
            grid = GridTables(np.zeros(1), np.zeros(2, dtype=np.int64), np.zeros(1))
        self._grid = tuple(grid)
        self._settings = self._settings_record()

    @property
    def automatic(self) -> bool:
        """Algorithm 2's own reset rule (True) or external decisions (False); assignable."""
        return self._automatic

    @automatic.setter
    def automatic(self, value: bool) -> None:
        self._automatic = bool(value)
        self._settings = self._settings_record()

    def _settings_record(self) -> tuple:
        """The kernels' :class:`Settings` (a plain tuple) of the current attributes."""
        pred = self.prediction
        return tuple(
            Settings(
                dt=self.dt, dwell=self.dwell, automatic=self._automatic, search=self._search,
                tau_limit=TAU_LIMITS, momentum=self._momentum,
                bandwidth=getattr(pred, "bandwidth", 0.0), keep=getattr(pred, "_keep", 0.0),
                half_gain=getattr(pred, "_half_gain", 0.0), decay=self._decay,
                scale=self.theta_scale, threshold=self.excitation_threshold,
                floor=self.excitation_floor,
            )
        )  # fmt: skip

    def allocate(self, n: int) -> None:
        p = self.theta_scale.size
        self.prediction.allocate(n)
        self._log.allocate(n)
        self._reg_state = np.zeros((n_blocks(n), BLOCK_SIZE))  # ξ, β lane-major (regression.py)
        self._tau_raw = np.zeros((n, 3))  # last command; the step saturates it at TAU_LIMITS
        self._has_prev = np.zeros(n, dtype=bool)
        self._theta_ls = np.full((n, p), np.nan)
        self._delta_w = np.full(n, np.nan)
        self._best = np.zeros((n, p))
        self._best_index = np.full(n, -1, dtype=np.int64)
        self._ok = np.zeros(n, dtype=bool)
        self._first_ok_step = np.full(n, -1, dtype=np.int64)  # step θ_LS was first available
        self._since = np.full(n, np.nan)  # its time [s], NaN before (diagnostics' theta_ls_since)
        self._switched = np.zeros(n, dtype=bool)
        self._req_index = np.full(n, -1, dtype=np.int64)
        self._req_theta = np.zeros((n, p))
        self._requested = False
        parallel = n >= PARALLEL_MIN_BATCH  # below, thread hand-off costs more than it saves
        self._n_chunks = _CHUNKS_PER_THREAD * nb.get_num_threads() if parallel else 1
        self._parallel = parallel
        self._work = np.zeros((self._n_chunks, _WORK_SIZE))
        if self._momentum:  # unused arrays of the other model, so one kernel serves both
            mom, tau_filt = self.prediction._mom, self.prediction._tau_filt
            y_prev = np.zeros((1, 3, p))
        else:
            mom, tau_filt = np.zeros((1, 4, 3, 8)), np.zeros((1, 3))
            y_prev = self.prediction._y_prev
        self._state = tuple(
            EnvState(
                reg_state=self._reg_state, tau_raw=self._tau_raw, has_prev=self._has_prev,
                mom=mom, tau_filt=tau_filt, y_prev=y_prev, theta_ls=self._theta_ls,
                delta_w=self._delta_w, best=self._best, best_index=self._best_index, ok=self._ok,
            )
        )  # fmt: skip
        log = self._log
        self._switches = tuple(
            SwitchState(
                active=log.active, last_step=log.last_step, count=log.count,
                switched=self._switched,
            )
        )  # fmt: skip

    def reset(self, mask: np.ndarray) -> None:
        self.prediction.reset(mask)
        self._log.reset(mask)
        envs = np.flatnonzero(mask)
        lanes = self._reg_state.reshape(len(self._reg_state), -1, LANES)
        lanes[envs // LANES, : STATE_SIZE // LANES, envs % LANES] = 0.0  # ξ, β (not scratch)
        self._tau_raw[mask] = 0.0
        self._has_prev[mask] = False
        self._theta_ls[mask] = np.nan
        self._delta_w[mask] = np.nan
        self._best_index[mask] = -1
        self._ok[mask] = False
        self._first_ok_step[mask] = -1
        self._since[mask] = np.nan
        self._req_index[mask] = -1

    def update(self, sig: TrackingSignals, law: CACLaw) -> None:
        """This step's regression, θ_LS, nearest candidate and ΔW; in automatic mode also
        Algorithm 2's reset of ``law.theta_hat`` (in place)."""
        records = self._state, self._switches, self._settings, self._gain
        signals = _trig(sig), sig.dq, sig.y, sig.step, law.theta_hat
        if self._parallel:
            start_threads()
            switches = instant_chunks(self._n_chunks, *signals, *records, self._grid, self._work)
        else:
            n, work = len(self._has_prev), self._work[0]
            switches = instant_range(0, n, *signals, *records, self._grid, work)
        first = self._ok & (self._first_ok_step < 0)
        if first.any():
            self._first_ok_step[first] = sig.step[first]
            self._since[first] = self._first_ok_step[first] * self.dt
        if not self._search:
            rows = np.flatnonzero(self._ok)
            if rows.size:
                best, index = self._candidates.nearest(self._theta_ls[rows], self.metric)
                self._best[rows] = best
                switches += decide_rows(rows, best, index, sig.step, law.theta_hat, *records)
        if switches:
            self._log.record(np.flatnonzero(self._switched), sig.step)

    def select(self, sig: TrackingSignals, law: CACLaw) -> tuple[np.ndarray, None]:
        """θ for the law: θ̂, after the resets requested for this step (external mode)."""
        if self._requested:
            self._requested = False
            switches = request_resets(
                self._req_index, self._req_theta, sig.step, law.theta_hat, self._state,
                self._switches, self._settings,
            )  # fmt: skip
            self._req_index[:] = -1
            if switches:
                self._log.record(np.flatnonzero(self._switched), sig.step)
        return law.theta_hat, None

    def observe(self, sig: TrackingSignals, tau: np.ndarray) -> None:
        self._tau_raw[...] = tau
        self._has_prev.fill(True)

    # ---- external-decision mode ------------------------------------------------------------
    def request_reset(self, envs: ArrayLike, index: ArrayLike) -> None:
        """Ask for θ̂ of ``envs`` (int ``(m,)``) to be reset to the candidates with flat indices
        ``index`` (int ``(m,)``) at the next :meth:`select` — in the ``act()`` that follows the
        ``prepare()`` the decision was based on. Carried out only where θ_LS is available at
        that step and the dwell time has passed; elsewhere it acts as "keep". A reset to
        another candidate than the last one is a switch (counted, timed). Only in external-
        decision mode (``automatic=False``; else ``RuntimeError``)."""
        if self.automatic:
            raise RuntimeError("request_reset needs the external-decision mode (automatic=False)")
        envs = np.asarray(envs)
        idx = np.asarray(index)
        n = len(self._ok)
        if envs.dtype.kind not in "iu" or envs.ndim != 1 or np.any((envs < 0) | (envs >= n)):
            raise ValueError(f"envs must be a 1-D array of env indices in [0, {n - 1}]")
        if idx.shape != envs.shape:
            raise ValueError(f"index must have the shape of envs {envs.shape}, got {idx.shape}")
        if envs.size:
            self._req_theta[envs] = self._candidates.theta_of(idx)  # validates the indices
            self._req_index[envs] = idx
            self._requested = True

    def ranked_candidates(
        self, k: int, theta_hat: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The k candidates with the lowest ΔW at this step (after :meth:`update`), per env.

        ΔW_i = ½‖θ_i − θ_LS‖²_{Γ⁻¹} − ½‖θ̂ − θ_LS‖²_{Γ⁻¹} ranks like the distance to θ_LS, so
        these are the k Γ⁻¹-nearest candidates (``candidates.k_nearest``), by increasing ΔW;
        the first is Algorithm 2's choice (its nearest candidate). ``theta_hat (n, 8)``: the θ̂
        the ΔW compare with (``law.theta_hat`` before this step's reset). Returns ``theta
        (n, k, 8)``, flat ``index (n, k)`` int64 and ``delta_w (n, k)`` [J], computed as
        Algorithm 2's own ΔW; NaN / −1 in envs without θ_LS (``diagnostics()["theta_ls"]``)."""
        n, p = self._theta_ls.shape
        theta = np.full((n, k, p), np.nan)
        index = np.full((n, k), -1, dtype=np.int64)
        dw = np.full((n, k), np.nan)
        rows = np.flatnonzero(self._ok)
        if rows.size:
            th, ix, _ = self._candidates.k_nearest(self._theta_ls[rows], self.metric, k)
            first = self._best_index[rows]
            for r in np.flatnonzero(ix[:, 0] != first):
                # A tie to rounding between two searches: put Algorithm 2's choice first.
                others = [j for j in range(k) if ix[r, j] != first[r]][: k - 1]
                ix[r] = np.r_[first[r], ix[r, others]]
                th[r] = self._candidates.theta_of(ix[r])
            theta[rows], index[rows] = th, ix
            theta_hat = np.ascontiguousarray(theta_hat, dtype=np.float64)
            out = np.empty((rows.size, k))
            _delta_w_rows(th, theta_hat[rows], self._theta_ls[rows], self._gain, out)
            dw[rows] = out
        return theta, index, dw

    @property
    def theta_ls(self) -> np.ndarray:
        """θ_LS of this step ``(n, 8)`` (NaN where the gate is closed); read-only use."""
        return self._theta_ls

    @property
    def available(self) -> np.ndarray:
        """Where θ_LS is available this step ``(n,)`` bool (the gate is open); read-only use."""
        return self._ok

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {
            "active_candidate": self._log.active.copy(),
            "switch_count": self._log.count.copy(),
            "theta_ls": self._theta_ls.copy(),
            "delta_w": self._delta_w.copy(),
            "theta_ls_since": self._since.copy(),
        }

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        return {
            "active_candidate": self._log.active,
            "switch_count": self._log.count,
            "theta_ls_since": self._since,
        }

    def switch_times(self, i: int) -> list[float]:
        return self._log.times(i)
