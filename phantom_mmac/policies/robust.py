"""A robust multiple-model law beyond the paper: per-parameter resets with a confidence bound.

Algorithm 2 (:class:`~phantom_mmac.policies.switching.InstantaneousSupervisor`) resets θ̂ to
the grid point nearest θ_LS whenever ΔW < 0, with θ_LS standing in for the unknown θ. Early in
an episode θ_LS is far from θ in the directions the motion has not yet excited, so a reset can
move θ̂ away from the plant. This law (``mm_robust``, ``mm_robust_ofb``) keeps Algorithm 2's
regression and grid but decides per parameter, on an upper bound of the true ΔW.

Bound. With the regression's model error w = τ_data − Y_data θ (friction, sampling, the
velocity estimate's noise), θ_LS − θ = ξ⁻¹ ∫ Y_dataᵀ w dt, and by Cauchy–Schwarz, for every
coordinate j,

    |θ_LS,j − θ_j| ≤ √((ξ⁻¹)_jj · R),   R = ∫ ‖w‖² dt.

R is estimated by the regression's residual, R̂ = ∫ ‖τ_data − Y_data θ_LS‖² dt =
∫ τ_dataᵀ τ_data dt − βᵀ θ_LS (one more integral; the same forgetting as ξ, β). The
uncertainty of coordinate j is σ_j = √((ξ⁻¹)_jj · R̂) [θ_j's unit]: (ξ⁻¹)_jj is the marginal
variance factor, so σ_j is large for a parameter the motion has not separated from the others
(θ1 from θ2 in the first move) even where ξ is invertible.

Decision. For a diagonal Γ the parameter term of V separates, ½‖θ̂ − θ‖²_{Γ⁻¹} =
Σ_j ½(θ̂_j − θ_j)²/γ_j, and the change of term j when θ̂_j is replaced by a grid value v is

    ΔW_j(v) = ½[(v − θ_j)² − (θ̂_j − θ_j)²]/γ_j = ΔW_j^LS(v) + (v − θ̂_j)(θ_LS,j − θ_j)/γ_j,

with ΔW_j^LS(v) the same expression at θ_LS (Algorithm 2's ΔW, per coordinate). With
|θ_LS,j − θ_j| ≤ κ σ_j,

    ΔW_j(v) ≤ U_j(v) = ΔW_j^LS(v) + κ σ_j |v − θ̂_j| / γ_j   [J].

Each step (once the dwell has passed since the last reset), for each j the grid value v of
Ω_j with the lowest U_j(v) is taken if U_j(v) < 0; elsewhere θ̂_j is kept and CAC adapts it on.
So a reset moves θ̂ only along the parameters whose bound guarantees it moves closer to the
plant (when the bound holds), by the grid value that gains most under the bound: κ = 0 is
Algorithm 2's rule applied per coordinate; a large κ leaves CAC alone. Defaults
(:data:`DEFAULT_CONFIDENCE`) were chosen by measurement on tuning seeds 40000–40099 of
``PhantomTrackingRandomized-v1`` (docs/controllers.md, "mm_robust").

Bookkeeping: the candidate a reset chose is, per parameter, the grid value nearest the
shrunk target m_j (below); it becomes the active candidate, and a change of it is a switch.
Since U_j(v) = ½[(v − m_j)² − (θ̂_j − m_j)²]/γ_j on the side of θ̂_j towards θ_LS,j, with
m_j = θ_LS,j ∓ κσ_j (θ_LS,j moved towards θ̂_j by κσ_j), and U_j > 0 on the other side, the best
v is the grid value nearest m_j, and U_j(v) < 0 iff it is nearer m_j than θ̂_j is: Algorithm
2's nearest-candidate search on the shrunk target (no reset of θ̂_j when θ_LS,j is within κσ_j
of it).

The step is one compiled pass over the envs after Algorithm 2's (which runs in its
external-decision mode, so it computes ξ, β and θ_LS and never resets), in Algorithm 2's
blocks of :data:`~phantom_mmac.policies.lane_layout.LANES` envs with the lanes innermost: the
residual integral, the Cholesky factor of ξ_s = B ξ B and the diagonal of its inverse, σ
(generated lane code, :mod:`._generate_robust_lanes`), the shrunk targets, the grid search
(``candidates.grid_nearest_lanes``) and the resets. A block in which no due env has a target
off θ̂ is not searched: its search could find no reset.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from phantom_mmac._numba import JIT, PARALLEL_MIN_BATCH, start_threads
from phantom_mmac.policies._robust_lanes import _sigma_lanes_py
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import TrackingSignals
from phantom_mmac.policies.candidates import (
    CandidateGrid,
    grid_nearest_into,
    grid_nearest_lanes,
)
from phantom_mmac.policies.lane_layout import _P, _ROWS, BETA_AT, LANES, TAU_AT, VALID_AT
from phantom_mmac.policies.switching import InstantaneousSupervisor
from phantom_mmac.policies.switching.kernel import (
    EnvState,
    Gain,
    GridTables,
    Settings,
    SwitchState,
)

# κ, the multiple of σ_j taken as the bound of θ_LS's error (docs/controllers.md, "mm_robust"):
# with state feedback CAC (Γ = 0.5·I) adapts fast, so a reset must be confidently better;
# with the observer (Γ = 1e-3·I) CAC adapts 500× slower and waiting costs more than a wrong
# reset, so the risk-neutral rule (κ = 0: expected ΔW, per coordinate) measured best.
DEFAULT_CONFIDENCE = 2.5
DEFAULT_CONFIDENCE_OFB = 0.0
_CHUNKS_PER_THREAD = 4


# sigma_lanes(m, block, scale, rss, sigma): σ of lanes 0 … m−1 of one block (generated code).
sigma_lanes = nb.njit(error_model="numpy", **JIT)(_sigma_lanes_py)


@nb.njit(inline="always", **JIT)
def _sigma_block(m, start, block, scale, theta_ls, ok, tau_sq, sigma, rss, out):
    """σ_j = B_j √((ξ_s⁻¹)_jj R̂) of the envs start … start + m − 1 (one block) into
    ``sigma``, NaN where θ_LS is not available. ``rss (LANES,)``, ``out (8 · LANES,)``
    scratch."""
    for b in range(m):  # R̂ = ∫ τᵀτ dt − βᵀ θ_LS, ≥ 0 exactly (rounding can dip below)
        rss[b] = tau_sq[start + b]
    for i in range(_P):
        at = BETA_AT + i * LANES
        for b in range(m):
            rss[b] -= block[at + b] * theta_ls[start + b, i]
    for b in range(m):
        rss[b] = max(rss[b], 0.0)
    sigma_lanes(m, block, scale, rss, out)
    for b in range(m):
        e = start + b
        for j in range(_P):
            sigma[e, j] = out[j * LANES + b] if ok[e] else np.nan


@nb.njit(inline="always", **JIT)
def _nearest_lanes(m, target, values, offsets, inv_step, cand, flat, exact, used, one):
    """The grid point nearest each lane's lane-major ``target`` into ``cand`` and ``flat``:
    SIMD over the lanes (``grid_nearest_lanes``), and for the lanes in ``used`` whose guess
    missed, the binary search of ``grid_nearest_into``. ``one (16,)`` scratch."""
    grid_nearest_lanes(m, target, values, offsets, inv_step, cand, flat, exact, _P)
    for b in range(m):
        if used[b] and not exact[b]:
            for j in range(_P):
                one[j] = target[j * LANES + b]
            flat[b] = grid_nearest_into(values, offsets, inv_step, one[:_P], one[_P:], _P)
            for j in range(_P):
                cand[j * LANES + b] = one[_P + j]


class RobustState(NamedTuple):
    """The robust rule's own numbers per env (beside Algorithm 2's records, ``kernel.py``)."""

    tau_sq: np.ndarray  # (n,) ∫ τ_dataᵀ τ_data dt [N²·m²·s], with the regression's forgetting
    sigma: np.ndarray  # (n, 8) out: σ_j [θ_j's unit], NaN where θ_LS is not available
    bound: np.ndarray  # (n,) out: Σ_j U_j [J] of the reset made (0: none)


@nb.njit(error_model="numpy", **JIT)  # every divisor is > 0: no zero checks needed
def robust_range(lo, hi, kappa, step, theta_hat, state, log, settings, gain, grid, robust):
    """One step of the robust rule (see the module docstring) for the envs of blocks ``lo …
    hi − 1`` with confidence ``kappa`` κ at ``step (n,)``, resetting ``theta_hat (n, 8)``;
    returns the number of switches. ``state``: Algorithm 2's
    :class:`~.switching.kernel.EnvState` after its step (ξ, β, and this step's τ_data and
    validity in ``reg_state``; its ``best``, ``best_index``: the nearest candidate to θ_LS,
    which is the search's answer when κ = 0 (the target is θ_LS itself), so it is reused);
    ``log``, ``settings``, ``gain``, ``grid``: its other records; ``robust``: a
    :class:`RobustState`, ``tau_sq`` advanced here. The records come as plain tuples and are
    made records here, as in :func:`~.switching.kernel.instant_range` (which see: serial
    callers call this directly)."""
    state, log, settings = EnvState(*state), SwitchState(*log), Settings(*settings)
    gain, grid, robust = Gain(*gain), GridTables(*grid), RobustState(*robust)
    # the fields as locals before the loop (the loop body reads arrays, no records)
    reg_state, ok, theta_ls = state.reg_state, state.ok, state.theta_ls
    best, best_index = state.best, state.best_index
    last_step, active, count, switched = log.last_step, log.active, log.count, log.switched
    decay, dt, scale, dwell = settings.decay, settings.dt, settings.scale, settings.dwell
    values, offsets, inv_step, gamma_diag = grid.values, grid.offsets, grid.inv_step, gain.diag
    tau_sq, sigma, bound = robust.tau_sq, robust.sigma, robust.bound
    n = theta_hat.shape[0]
    total = 0
    acc, out = np.empty(LANES), np.empty(_P * LANES)
    target, cand = np.empty(_P * LANES), np.empty(_P * LANES)
    one, flat = np.empty(2 * _P), np.empty(LANES, np.int64)
    exact, due = np.empty(LANES, np.bool_), np.empty(LANES, np.bool_)
    moved = np.empty(LANES, np.bool_)
    for blk in range(lo, hi):
        block = reg_state[blk]
        start = blk * LANES
        m = min(LANES, n - start)
        for b in range(m):
            e = start + b
            switched[e] = False
            bound[e] = 0.0
            if block[VALID_AT + b] > 0.0:  # the regression took this step's rows
                t2 = 0.0
                for r in range(_ROWS):
                    t = block[TAU_AT + r * LANES + b]
                    t2 += t * t
                tau_sq[e] = decay * tau_sq[e] + dt * t2
        _sigma_block(m, start, block, scale, theta_ls, ok, tau_sq, sigma, acc, out)
        # U_j(v) = ½[(v − m_j)² − (θ̂_j − m_j)²]/γ_j on the side of θ̂_j towards θ_LS,j,
        # with the shrunk target m_j = θ_LS,j ∓ κσ_j, and > 0 on the other side: the best v
        # is the grid value nearest m_j, taken if it is nearer m_j than θ̂_j is (U_j < 0).
        for b in range(m):
            e = start + b
            due[b] = ok[e] and (step[e] - last_step[e]) * dt >= dwell * (1.0 - 1e-12)
            moved[b] = False
        movable = False  # a parameter of a due env whose target is off θ̂ (else no reset)
        for j in range(_P):
            for b in range(m):
                e = start + b
                h, t, margin = theta_hat[e, j], theta_ls[e, j], kappa * sigma[e, j]
                up, down = t - margin > h, t + margin < h
                target[j * LANES + b] = t - margin if up else (t + margin if down else h)
                movable |= due[b] and (up or down)
        if not movable:  # the search could not find a reset: skip it
            continue
        if kappa == 0.0:  # target = θ_LS: Algorithm 2's pass has searched it already
            for b in range(m):
                e = start + b
                flat[b] = best_index[e]
                for j in range(_P):
                    cand[j * LANES + b] = best[e, j]
        else:
            _nearest_lanes(m, target, values, offsets, inv_step, cand, flat, exact, due, one)
        for j in range(_P):
            g = gamma_diag[j]
            for b in range(m):
                e = start + b
                h, v, mj = theta_hat[e, j], cand[j * LANES + b], target[j * LANES + b]
                if due[b] and abs(v - mj) < abs(h - mj):
                    t = theta_ls[e, j]
                    u = 0.5 * ((v - t) * (v - t) - (h - t) * (h - t))
                    bound[e] += (u + kappa * sigma[e, j] * abs(v - h)) / g
                    theta_hat[e, j] = v
                    moved[b] = True
        for b in range(m):
            e = start + b
            if moved[b]:
                last_step[e] = step[e]
                if flat[b] != active[e]:
                    active[e] = flat[b]
                    count[e] += 1
                    switched[e] = True
                    total += 1
    return total


def _robust_chunks_py(n_chunks, kappa, step, theta_hat, state, log, settings, gain, grid, robust):
    """:func:`robust_range` over ``n_chunks`` chunks of whole blocks on numba's threads (its
    arguments); returns the number of switches. The records stay plain tuples here."""
    blocks = state[0].shape[0]  # EnvState.reg_state: (n_blocks, BLOCK_SIZE)
    total = 0
    for c in nb.prange(n_chunks):
        total += robust_range(
            c * blocks // n_chunks, (c + 1) * blocks // n_chunks, kappa, step, theta_hat, state,
            log, settings, gain, grid, robust,
        )  # fmt: skip
    return total


robust_chunks = nb.njit(parallel=True, error_model="numpy", **JIT)(_robust_chunks_py)


class RobustSupervisor(InstantaneousSupervisor):
    """The robust multiple-model law (module docstring) on Algorithm 2's regression and grid.

    Takes :class:`InstantaneousSupervisor`'s arguments (``automatic`` excepted: the law makes
    its own decisions) and ``confidence`` κ ≥ 0, the multiple of σ_j taken as the bound of
    |θ_LS,j − θ_j|. Needs a :class:`CandidateGrid` and a diagonal Γ (the decision separates
    per coordinate); ``ValueError`` otherwise. :meth:`diagnostics` are Algorithm 2's (its
    ``delta_w`` is the nearest candidate's ΔW); :attr:`sigma_ls` and :attr:`reset_bound` give
    this law's own numbers.
    """

    def __init__(self, *args, confidence: float, **kwargs) -> None:
        if "automatic" in kwargs:
            raise ValueError("the robust law decides itself: automatic is not an argument")
        super().__init__(*args, automatic=False, **kwargs)
        if not (np.isfinite(confidence) and confidence >= 0.0):
            raise ValueError(f"confidence must be a finite number >= 0, got {confidence!r}")
        self.confidence = float(confidence)
        if not isinstance(self.candidates, CandidateGrid) or not self._diagonal:
            raise ValueError(
                "the robust law needs a CandidateGrid of candidates and a diagonal gamma (its "
                "decision is per parameter)"
            )

    def allocate(self, n: int) -> None:
        super().allocate(n)
        self._tau_sq = np.zeros(n)
        self._sigma = np.full((n, self.theta_scale.size), np.nan)
        self._bound = np.zeros(n)
        parallel = n >= PARALLEL_MIN_BATCH
        chunks = _CHUNKS_PER_THREAD * nb.get_num_threads() if parallel else 1
        self._robust_chunks = min(chunks, len(self._reg_state))
        self._robust_parallel = parallel
        self._robust = tuple(RobustState(tau_sq=self._tau_sq, sigma=self._sigma, bound=self._bound))

    def reset(self, mask: np.ndarray) -> None:
        super().reset(mask)
        self._tau_sq[mask] = 0.0
        self._sigma[mask] = np.nan
        self._bound[mask] = 0.0

    def update(self, sig: TrackingSignals, law: CACLaw) -> None:
        """Algorithm 2's regression and θ_LS (no resets), then the robust resets of
        ``law.theta_hat`` (in place)."""
        super().update(sig, law)
        log = self._log
        records = self._state, self._switches, self._settings, self._gain, self._grid
        args = self.confidence, sig.step, law.theta_hat, *records, self._robust
        if self._robust_parallel:
            start_threads()
            switches = robust_chunks(self._robust_chunks, *args)
        else:
            switches = robust_range(0, len(self._reg_state), *args)
        if switches:
            log.record(np.flatnonzero(self._switched), sig.step)

    def request_reset(self, envs: ArrayLike, index: ArrayLike) -> None:
        """Not available: the robust law makes its own decisions."""
        raise RuntimeError("the robust law makes its own decisions; request_reset is not used")

    @property
    def sigma_ls(self) -> np.ndarray:
        """σ_j of this step ``(n, 8)`` [θ_j's unit], NaN where θ_LS is not available."""
        return self._sigma

    @property
    def reset_bound(self) -> np.ndarray:
        """Σ_j U_j [J] of this step's reset ``(n,)``: ≤ 0, 0 where nothing was reset."""
        return self._bound
