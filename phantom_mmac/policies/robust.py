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
``PhantomTrackingRandomized-v0`` (docs/controllers.md, "mm_robust").

Bookkeeping: after a reset, the active candidate is the grid point nearest θ̂ (per coordinate);
a change of it is a switch. The step is one compiled pass over the envs after Algorithm 2's
(which runs in its external-decision mode, so it computes ξ, β and θ_LS and never resets):
per env the residual integral, the Cholesky factor of ξ_s = B ξ B and the diagonal of its
inverse, and the per-coordinate choice over the grid values.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from phantom_mmac.envs.dynamics import _JIT
from phantom_mmac.envs.integrator import PARALLEL_MIN_BATCH, variant
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import TrackingSignals
from phantom_mmac.policies.candidates import CandidateGrid
from phantom_mmac.policies.lane_layout import BETA_AT, LANES, TAU_AT, VALID_AT, XI_AT
from phantom_mmac.policies.switching import InstantaneousSupervisor

# κ, the multiple of σ_j taken as the bound of θ_LS's error (docs/controllers.md, "mm_robust"):
# with state feedback CAC (Γ = 0.5·I) adapts fast, so a reset must be confidently better;
# with the observer (Γ = 1e-3·I) CAC adapts 500× slower and waiting costs more than a wrong
# reset, so the risk-neutral rule (κ = 0: expected ΔW, per coordinate) measured best.
DEFAULT_CONFIDENCE = 2.5
DEFAULT_CONFIDENCE_OFB = 0.0
_P = 8
_ROWS = 3
_CHUNKS_PER_THREAD = 4


def _robust_py(
    n_chunks, reg_state, ok, theta_ls, theta_hat, tau_sq, sigma, bound, step, decay, dt, scale,
    gamma_diag, values, offsets, kappa, dwell, last_step, active, count, switched,
):  # fmt: skip
    """One step of the robust rule for every env (see the module docstring); returns the
    number of switches. ``reg_state``: Algorithm 2's lane blocks after its step (ξ, β, and
    this step's τ_data and validity); ``tau_sq (n,)``: ∫ τ_dataᵀ τ_data dt, advanced here;
    ``sigma (n, 8)``, ``bound (n,)``: out, σ_j and Σ_j U_j of the reset made (0: none)."""
    n = theta_hat.shape[0]
    total = 0
    for c in nb.prange(n_chunks):
        lo = c * n // n_chunks
        hi = (c + 1) * n // n_chunks
        a = np.empty((_P, _P))
        inv = np.empty((_P, _P))
        for e in range(lo, hi):
            block = reg_state[e // LANES]
            b = e % LANES
            switched[e] = False
            bound[e] = 0.0
            if block[VALID_AT + b] > 0.0:  # the regression took this step's rows
                t2 = 0.0
                for r in range(_ROWS):
                    t = block[TAU_AT + r * LANES + b]
                    t2 += t * t
                tau_sq[e] = decay * tau_sq[e] + dt * t2
            for j in range(_P):
                sigma[e, j] = np.nan
            if not ok[e]:
                continue
            # ξ_s = B ξ B and its Cholesky factor L (in a); the gate has shown ξ_s > 0.
            k = 0
            for i in range(_P):
                for j in range(i + 1):
                    a[i, j] = scale[i] * block[XI_AT + k * LANES + b] * scale[j]
                    k += 1
            for j in range(_P):
                d = a[j, j]
                for m in range(j):
                    d -= a[j, m] * a[j, m]
                a[j, j] = np.sqrt(d)
                for i in range(j + 1, _P):
                    s = a[i, j]
                    for m in range(j):
                        s -= a[i, m] * a[j, m]
                    a[i, j] = s / a[j, j]
            # L⁻¹ (lower triangular, in inv): (ξ_s⁻¹)_jj = Σ_i (L⁻¹)_ij².
            for j in range(_P):
                inv[j, j] = 1.0 / a[j, j]
                for i in range(j + 1, _P):
                    s = 0.0
                    for m in range(j, i):
                        s -= a[i, m] * inv[m, j]
                    inv[i, j] = s / a[i, i]
            rss = tau_sq[e]
            for i in range(_P):
                rss -= block[BETA_AT + i * LANES + b] * theta_ls[e, i]
            rss = max(rss, 0.0)  # ≥ 0 exactly; rounding of the difference can dip below
            for j in range(_P):
                dj = 0.0
                for i in range(j, _P):
                    dj += inv[i, j] * inv[i, j]
                sigma[e, j] = scale[j] * np.sqrt(dj * rss)
            if (step[e] - last_step[e]) * dt < dwell * (1.0 - 1e-12):
                continue
            reset = False
            flat = 0
            for j in range(_P):
                h = theta_hat[e, j]
                t = theta_ls[e, j]
                g = gamma_diag[j]
                margin = kappa * sigma[e, j]
                keep = (h - t) * (h - t)
                best, best_v, best_i = 0.0, h, -1
                near_d, near_i = np.inf, 0
                for q in range(offsets[j], offsets[j + 1]):
                    v = values[q]
                    u = 0.5 * ((v - t) * (v - t) - keep) / g + margin * abs(v - h) / g
                    if u < best:
                        best, best_v, best_i = u, v, q - offsets[j]
                    if abs(v - h) < near_d:
                        near_d, near_i = abs(v - h), q - offsets[j]
                if best_i >= 0:
                    theta_hat[e, j] = best_v
                    bound[e] += best
                    reset = True
                    near_i = best_i
                flat = flat * (offsets[j + 1] - offsets[j]) + near_i
            if reset:
                last_step[e] = step[e]
                if flat != active[e]:
                    active[e] = flat
                    count[e] += 1
                    switched[e] = True
                    total += 1
    return total


_robust_serial = nb.njit(error_model="numpy", **_JIT)(variant(_robust_py, "_serial"))
_robust_parallel = nb.njit(parallel=True, error_model="numpy", **_JIT)(
    variant(_robust_py, "_parallel")
)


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
        self._robust_chunks = _CHUNKS_PER_THREAD * nb.get_num_threads() if parallel else 1
        self._robust_kernel = _robust_parallel if parallel else _robust_serial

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
        switches = self._robust_kernel(
            self._robust_chunks, self._reg_state, self._ok, self._theta_ls, law.theta_hat,
            self._tau_sq, self._sigma, self._bound, sig.step, self._decay, self.dt,
            self.theta_scale, self._gamma_diag, self._values, self._offsets, self.confidence,
            self.dwell, log.last_step, log.active, log.count, self._switched,
        )  # fmt: skip
        if switches:
            log.record(np.flatnonzero(self._switched), sig.step)

    def request_reset(self, envs, index) -> None:  # noqa: ANN001  (signature of the base)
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
