"""Multiple-model supervisors around the CAC law: instantaneous (Alg. 2) and prerouted (Alg. 1).

Both are parts of a :class:`~phantom_mmac.policies.base.ControllerPolicy`: before each torque
they choose the θ the CAC law uses (and reset its θ̂), after it they see the commanded torque.
Everything is batched over n envs; time is counted in whole steps k (t = k·dt), so dwell
comparisons are exact.

Algorithm 2 — :class:`InstantaneousSupervisor` (mm_instant: Theorem 2; mm_instant_ofb: Thm 3)
    CAC runs throughout. A torque-prediction model Y_data θ ≈ τ_data (see below) feeds the
    regression integrals ξ = ∫ Y_dataᵀ Y_data dt and β = ∫ Y_dataᵀ τ_data dt (optionally with
    forgetting, ξ̇ = Y_dataᵀ Y_data − f ξ). Once ξ passes the excitation gate,
    θ_LS = ξ⁻¹ β and, for every candidate θ_i,

        ΔW_i = ½ (θ_i − θ_LS)ᵀ Γ⁻¹ (θ_i − θ_LS) − ½ (θ̂ − θ_LS)ᵀ Γ⁻¹ (θ̂ − θ_LS)   [J]

    — the paper's V_i(t_s) − V_0(t) with θ_LS standing in for the unknown θ (the error terms
    of V_i and V_0 cancel at the switching instant). The most negative ΔW_i belongs to the
    Γ⁻¹-nearest candidate to θ_LS, found by ``candidates.nearest`` (per coordinate on a grid
    with diagonal Γ: the 11⁸ grid is never enumerated). Once the dwell time has passed since
    the last reset (or the episode start) and that ΔW is negative, θ̂ is reset to the
    candidate and CAC adapts on from there. A reset to another candidate than the last one is
    a switch: counted, with its time recorded.

    Torque-prediction models (``prediction_model``):

    * ``"paper"``: Y_data = Y(q, q̇_r, q̇_d, q̈_d), the control regressor, fitted to the applied
      torque — what the paper writes. It is biased: that Y describes the torque the
      *reference* motion needs, while the applied torque also holds −K_P e1 − K_D e2 and the
      plant's actual motion differs from the reference by the very errors being corrected, so
      θ_LS absorbs the PD term and the tracking error's dynamics.
    * ``"momentum"``: no acceleration needed. The model τ = d/dt(M q̇) − C(q, q̇)ᵀ q̇ + G(q)
      (equal to M q̈ + C q̇ + G since Ṁ = C + Cᵀ) is passed on both sides through the low-pass
      f = a/(s + a); f·d/dt p = a(p − f·p), so Y_data = a(Y_p − f·Y_p) + f·(−Y_k + Y_G) with
      Y_p θ = M(q) q̇̂, Y_k θ = C(q, q̇̂)ᵀ q̇̂, Y_G θ = G(q), and τ_data = f·τ. Consistent (no
      bias from the controller), up to friction, the velocity estimate's noise and sampling.

    The torque fed to the regression is the policy's own previous command, clipped to the
    published limits :data:`~phantom_mmac.policies.base.TAU_LIMITS` — the torque that acted
    over the last period (the env's info is not available to a controller).

    Excitation gate: with ξ_s = B ξ B, B = diag(theta_scale) (the grid half-widths: ξ_s in
    N²·m²·s is the torque energy a full-range change of each parameter explains), θ_LS is
    used only if λ_min(ξ_s) > max(excitation_threshold · trace ξ_s, excitation_floor). The
    test is exact and cheap: it holds iff ξ_s − μI has a Cholesky factorization. A singular
    or ill-conditioned ξ never passes, so it never resets θ̂ and never produces NaN.

Algorithm 1 — :class:`PreroutedSupervisor` (mm_prerouted, mm_prerouted_ofb)
    Controllers in a fixed ring: CAC (adapted θ̂), then the candidates θ_1 … θ_N in order,
    then back to CAC. The candidate controllers are the paper's (4)/(5): τ = Y θ_i − K_P e1 −
    K_D e2 with θ_i fixed (no adaptation); CAC's θ̂ is frozen while a candidate is in the loop
    and adapts on from that value when CAC comes back. After each dwell window [t_0, t] the
    controller in the loop is tested against V̇ ≤ −decay_rate ‖e‖² + k_f, integrated over the
    window (the backward difference of V over it):

        V(t) − V(t_0) ≤ −decay_rate ∫ ‖e‖² dt + k_f (t − t_0),   ‖e‖² = ‖e1‖² + ‖e2‖²,

    with the part of V computable from measurements,
    V = ½ Sᵀ M̂(q) S + ½ e1ᵀ K_P e1, M̂ = M(q, NOMINAL_THETA) (the parameter term
    ½ θ̃ᵀ Γ⁻¹ θ̃ needs the true θ). If the test fails the next controller of the ring takes
    over (a switch); either way a new window starts.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from phantom_mmac.envs.dynamics import (
    _JIT,
    NOMINAL_THETA,
    kinetic_gradient_regressor,
    mass_matrix,
    regressor,
)
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import TAU_LIMITS, SymmetricGain, TrackingSignals
from phantom_mmac.policies.candidates import CandidateList, CandidateSet

PREDICTION_MODELS = ("paper", "momentum")
# Defaults chosen by measurement on the nominal plant; the numbers are in docs/controllers.md.
DEFAULT_PREDICTION_MODEL = "momentum"  # a better θ_LS than "paper" at every time from 1 s on
DEFAULT_FILTER_BANDWIDTH = 20.0  # a [rad/s]: faster early estimates than 10, less bias than 40
DEFAULT_EXCITATION_THRESHOLD = 1e-5  # λ_min/trace of ξ_s; lowest tested keeping θ_LS in a cell
DEFAULT_EXCITATION_FLOOR = 1e-6  # λ_min(ξ_s) [N²·m²·s] = (1 mN·m)² over 1 s: a tiny ξ never
_N_GRAVITY = 2  # θ7, θ8: the last two columns of every regressor are the gravity terms


# --------------------------------------------------------------------------------------------
# Regression: accumulate ξ, β and solve θ_LS behind the excitation gate (one compiled pass).
# --------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _cholesky_into(a, shift, out):
    """Lower Cholesky factor of ``a − shift·I`` into ``out``; False if not positive definite."""
    p = a.shape[0]
    for j in range(p):
        d = a[j, j] - shift
        for k in range(j):
            d -= out[j, k] * out[j, k]
        if not d > 0.0:  # also catches NaN
            return False
        d = math.sqrt(d)
        out[j, j] = d
        inv_d = 1.0 / d  # one division per column, not per entry
        for i in range(j + 1, p):
            s = a[i, j]
            for k in range(j):
                s -= out[i, k] * out[j, k]
            out[i, j] = s * inv_d
    return True


@nb.njit(**_JIT)
def _regression_kernel(xi, beta, y, tau, valid, decay, dt, scale, threshold, floor, theta, ok):
    p = beta.shape[1]
    a = np.empty((p, p))  # ξ_s = B ξ B, lower triangle (all the factorization reads)
    chol = np.empty((p, p))
    for n in range(beta.shape[0]):
        trace = 0.0
        for i in range(p):
            if valid[n]:  # Y has the 3 rows of the 3 joints, unrolled
                beta[n, i] = decay * beta[n, i] + dt * (
                    y[n, 0, i] * tau[n, 0] + y[n, 1, i] * tau[n, 1] + y[n, 2, i] * tau[n, 2]
                )
            for j in range(i + 1):
                if valid[n]:
                    v = decay * xi[n, i, j] + dt * (
                        y[n, 0, i] * y[n, 0, j] + y[n, 1, i] * y[n, 1, j] + y[n, 2, i] * y[n, 2, j]
                    )
                    xi[n, i, j] = v
                    xi[n, j, i] = v
                a[i, j] = scale[i] * xi[n, i, j] * scale[j]
            trace += a[i, i]
        ok[n] = trace > 0.0 and _cholesky_into(a, max(threshold * trace, floor), chol)
        if not ok[n]:
            theta[n, :] = np.nan
            continue
        _cholesky_into(a, 0.0, chol)  # cannot fail: a − shift·I is positive definite
        for i in range(p):  # forward substitution L w = B β (w kept in theta)
            s = scale[i] * beta[n, i]
            for k in range(i):
                s -= chol[i, k] * theta[n, k]
            theta[n, i] = s / chol[i, i]
        for i in range(p - 1, -1, -1):  # back substitution Lᵀ u = w
            s = theta[n, i]
            for k in range(i + 1, p):
                s -= chol[k, i] * theta[n, k]
            theta[n, i] = s / chol[i, i]
        for i in range(p):
            theta[n, i] *= scale[i]


def regression_step(
    xi: np.ndarray,
    beta: np.ndarray,
    y: np.ndarray,
    tau: np.ndarray,
    valid: np.ndarray,
    dt: float,
    forgetting: float,
    scale: np.ndarray,
    threshold: float,
    floor: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance ξ, β by one step where ``valid`` and solve θ_LS where the gate passes.

    In place: ``xi (n, p, p)``, ``beta (n, p)`` become e^{−f dt}·(old) + dt·(Yᵀ Y, Yᵀ τ) for the
    envs with ``valid (n,)``; ``y (n, 3, p)``, ``tau (n, 3)`` [N·m]; ``forgetting`` f [1/s];
    ``scale (p,)`` the parameter scale B of the gate. Returns ``(theta_ls (n, p), ok (n,))``
    with θ_LS = ξ⁻¹ β where ``ok`` and NaN elsewhere.
    """
    n, p = beta.shape
    theta = np.empty((n, p))
    ok = np.empty(n, dtype=np.bool_)
    _regression_kernel(
        xi,
        beta,
        np.ascontiguousarray(y, dtype=np.float64),
        np.ascontiguousarray(tau, dtype=np.float64),
        np.ascontiguousarray(valid, dtype=np.bool_),
        math.exp(-forgetting * dt),
        dt,
        np.ascontiguousarray(scale, dtype=np.float64),
        threshold,
        floor,
        theta,
        ok,
    )
    return theta, ok


def delta_w(
    theta_i: np.ndarray, theta_hat: np.ndarray, theta_ls: np.ndarray, gamma: SymmetricGain
) -> np.ndarray:
    """ΔW_i = ½‖θ_i − θ_LS‖²_{Γ⁻¹} − ½‖θ̂ − θ_LS‖²_{Γ⁻¹} [J], broadcast over leading axes.

    ``theta_i``, ``theta_hat``, ``theta_ls``: ``(..., p)``; ``gamma``: Γ."""
    return 0.5 * (
        gamma.inverse_quadratic(theta_i - theta_ls) - gamma.inverse_quadratic(theta_hat - theta_ls)
    )


# --------------------------------------------------------------------------------------------
# Torque-prediction models: rows (Y_data, τ_data) of the regression, one per step.
# --------------------------------------------------------------------------------------------
class PaperPrediction:
    """Y(q, q̇_r, q̇_d, q̈_d) θ ≈ τ: the previous step's control regressor against the torque
    commanded with it (see the module docstring for its bias)."""

    def allocate(self, n: int) -> None:
        self._y_prev = np.zeros((n, 3, 8))

    def reset(self, mask: np.ndarray) -> None:
        self._y_prev[mask] = 0.0

    def rows(
        self, sig: TrackingSignals, tau_prev: np.ndarray, has_prev: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return self._y_prev, tau_prev

    def observe(self, sig: TrackingSignals) -> None:
        self._y_prev = sig.y


class MomentumPrediction:
    """Filtered momentum form (no acceleration): rows Y_f = a(Y_p − f·Y_p) + f·(−Y_k + Y_G),
    τ_f = f·τ with f = a/(s + a), ``bandwidth`` a [rad/s] > 0, at period ``dt`` [s].

    Discretization over each period [t_{k−1}, t_k]: the exact zero-order-hold filter for the
    torque (it was held), the trapezoidal average of the two samples for the measured
    regressors, which vary continuously. The filters start at zero at the episode start,
    where the motion starts from rest (p(0) ≈ 0), so both sides start consistently."""

    def __init__(self, bandwidth: float, dt: float) -> None:
        self.bandwidth = float(bandwidth)
        self._keep = math.exp(-self.bandwidth * dt)  # the filter's per-step pole

    def allocate(self, n: int) -> None:
        self._p_prev = np.zeros((n, 3, 8))
        self._r_prev = np.zeros((n, 3, 8))
        self._p_filt = np.zeros((n, 3, 8))
        self._r_filt = np.zeros((n, 3, 8))
        self._tau_filt = np.zeros((n, 3))

    def reset(self, mask: np.ndarray) -> None:
        for x in (self._p_prev, self._r_prev, self._p_filt, self._r_filt, self._tau_filt):
            x[mask] = 0.0

    def rows(
        self, sig: TrackingSignals, tau_prev: np.ndarray, has_prev: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        # One regressor call gives M(q) q̇̂ (columns θ1–θ6) and G(q) (θ7, θ8).
        zero = np.zeros_like(sig.qd)
        mg = regressor(sig.q, zero, zero, sig.qd)
        p_now = mg.copy()
        p_now[..., -_N_GRAVITY:] = 0.0
        r_now = mg
        r_now[..., :-_N_GRAVITY] = 0.0
        r_now -= kinetic_gradient_regressor(sig.q, sig.qd)
        keep, half_gain = self._keep, 0.5 * (1.0 - self._keep)
        self._p_filt *= keep
        self._p_filt += half_gain * (p_now + self._p_prev)
        self._r_filt *= keep
        self._r_filt += half_gain * (r_now + self._r_prev)
        self._tau_filt *= keep
        self._tau_filt += 2.0 * half_gain * tau_prev
        fresh = ~has_prev
        if fresh.any():  # an episode's first step: no period behind it, the filters stay at rest
            for x in (self._p_filt, self._r_filt, self._tau_filt):
                x[fresh] = 0.0
        self._p_prev, self._r_prev = p_now, r_now
        return self.bandwidth * (p_now - self._p_filt) + self._r_filt, self._tau_filt

    def observe(self, sig: TrackingSignals) -> None:
        """Nothing beyond what :meth:`rows` keeps."""


def make_prediction_model(
    name: str, dt: float, bandwidth: float = DEFAULT_FILTER_BANDWIDTH
) -> PaperPrediction | MomentumPrediction:
    """The torque-prediction model ``name`` (one of :data:`PREDICTION_MODELS`)."""
    if name == "paper":
        return PaperPrediction()
    if name == "momentum":
        return MomentumPrediction(bandwidth, dt)
    raise ValueError(f"prediction_model must be one of {PREDICTION_MODELS}, got {name!r}")


# --------------------------------------------------------------------------------------------
# Per-env switch bookkeeping shared by both supervisors.
# --------------------------------------------------------------------------------------------
class _SwitchLog:
    """Active candidate (−1 = CAC's adapted θ̂), switch count and switch times per env.

    Switch events are kept as arrays (env, episode, step), one block per step with switches,
    instead of per-env Python lists: Alg. 1 switches in a third of all env-steps, and a loop
    over those envs cost 4× CAC's whole step at n = 1024. Blocks are merged (and events of
    finished episodes dropped) when times are read or the block list grows long."""

    _MAX_BLOCKS = 4096

    def __init__(self, dt: float) -> None:
        self.dt = dt

    def allocate(self, n: int) -> None:
        self.active = np.full(n, -1, dtype=np.int64)
        self.count = np.zeros(n, dtype=np.int64)
        self.last_step = np.zeros(n, dtype=np.int64)  # step of the last reset / window start
        self._episode = np.zeros(n, dtype=np.int64)  # bumped at each reset of an env
        self._blocks: list[np.ndarray] = []  # (3, m): env, episode, step of m switches
        self._offsets: np.ndarray | None = None  # per-env slices of the merged block

    def reset(self, mask: np.ndarray) -> None:
        self.active[mask] = -1
        self.count[mask] = 0
        self.last_step[mask] = 0
        self._episode[mask] += 1  # the events of the old episode no longer count
        self._offsets = None

    def dwell_over(self, step: np.ndarray, dwell: float) -> np.ndarray:
        """Envs whose dwell since the last reset is over, ``(n,)`` bool (exact in steps)."""
        return (step - self.last_step) * self.dt >= dwell * (1.0 - 1e-12)

    def switch_to(self, rows: np.ndarray, index: np.ndarray, step: np.ndarray) -> None:
        """Make ``index`` active in envs ``rows`` (int arrays); count and time real changes."""
        changed = index != self.active[rows]
        self.active[rows] = index
        self.last_step[rows] = step[rows]
        switched = rows[changed]
        if switched.size:
            self.count[switched] += 1
            self._blocks.append(np.stack([switched, self._episode[switched], step[switched]]))
            self._offsets = None
            if len(self._blocks) > self._MAX_BLOCKS:
                self._merge()

    def times(self, i: int) -> list[float]:
        """Switch times of env ``i`` in its current episode [s], in order."""
        if not self._blocks:
            return []
        if self._offsets is None:
            self._merge()
        steps = self._blocks[0][2, self._offsets[i] : self._offsets[i + 1]]
        return np.round(steps * self.dt, 12).tolist()  # k·dt, not 4.8500000000000005

    def _merge(self) -> None:
        events = np.concatenate(self._blocks, axis=1)
        events = events[:, events[1] == self._episode[events[0]]]
        # Stable by env: within an env, events stay in time order (blocks are appended in time
        # order, and an earlier merge leaves its events ahead of later blocks).
        events = events[:, np.argsort(events[0], kind="stable")]
        self._blocks = [events]
        self._offsets = np.searchsorted(events[0], np.arange(len(self.count) + 1))


class InstantaneousSupervisor:
    """Algorithm 2 over a candidate set (see the module docstring).

    Args:
        candidates: the θ_i (e.g. the paper's 11⁸ grid), SI.
        gamma: CAC's Γ (the metric of ΔW).
        dwell: t_d [s] ≥ 0 between resets; below dt it means one step.
        dt: control period [s].
        prediction: a torque-prediction model (:func:`make_prediction_model`).
        forgetting: f [1/s] ≥ 0 of ξ̇ = YᵀY − f ξ (0: plain integrals).
        theta_scale: B ``(8,)`` > 0 of the excitation gate (the grid half-widths).
        excitation_threshold: λ_min(ξ_s)/trace(ξ_s) needed, in (0, 1/8].
        excitation_floor: λ_min(ξ_s) needed [N²·m²·s], ≥ 0.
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
        excitation_threshold: float = DEFAULT_EXCITATION_THRESHOLD,
        excitation_floor: float = DEFAULT_EXCITATION_FLOOR,
    ) -> None:
        self.candidates = candidates
        self.gamma = gamma
        self.dwell = float(dwell)
        self.dt = float(dt)
        self.prediction = prediction
        self.forgetting = float(forgetting)
        self.theta_scale = np.array(theta_scale, dtype=np.float64)
        self.excitation_threshold = float(excitation_threshold)
        self.excitation_floor = float(excitation_floor)
        self._log = _SwitchLog(self.dt)

    def allocate(self, n: int) -> None:
        p = self.theta_scale.size
        self.prediction.allocate(n)
        self._log.allocate(n)
        self._xi = np.zeros((n, p, p))
        self._beta = np.zeros((n, p))
        self._tau_prev = np.zeros((n, 3))
        self._has_prev = np.zeros(n, dtype=bool)
        self._theta_ls = np.full((n, p), np.nan)
        self._delta_w = np.full(n, np.nan)

    def reset(self, mask: np.ndarray) -> None:
        self.prediction.reset(mask)
        self._log.reset(mask)
        self._xi[mask] = 0.0
        self._beta[mask] = 0.0
        self._tau_prev[mask] = 0.0
        self._has_prev[mask] = False
        self._theta_ls[mask] = np.nan
        self._delta_w[mask] = np.nan

    def select(self, sig: TrackingSignals, law: CACLaw) -> tuple[np.ndarray, None]:
        """Update the regression, and reset ``law.theta_hat`` where Alg. 2 says so."""
        y_data, tau_data = self.prediction.rows(sig, self._tau_prev, self._has_prev)
        self._theta_ls, ok = regression_step(
            self._xi,
            self._beta,
            y_data,
            tau_data,
            self._has_prev,
            self.dt,
            self.forgetting,
            self.theta_scale,
            self.excitation_threshold,
            self.excitation_floor,
        )
        self._delta_w = np.full(len(ok), np.nan)
        rows = np.flatnonzero(ok)
        if rows.size:
            theta_ls = self._theta_ls[rows]
            best, index = self.candidates.nearest(theta_ls, self.gamma.for_metric)
            dw = delta_w(best, law.theta_hat[rows], theta_ls, self.gamma)
            self._delta_w[rows] = dw
            go = (dw < 0.0) & self._log.dwell_over(sig.step, self.dwell)[rows]
            if go.any():
                law.theta_hat[rows[go]] = best[go]
                self._log.switch_to(rows[go], index[go], sig.step)
        return law.theta_hat, None

    def observe(self, sig: TrackingSignals, tau: np.ndarray) -> None:
        self._tau_prev = np.clip(tau, -TAU_LIMITS, TAU_LIMITS)
        self._has_prev[:] = True
        self.prediction.observe(sig)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {
            "active_candidate": self._log.active.copy(),
            "switch_count": self._log.count.copy(),
            "theta_ls": self._theta_ls.copy(),
            "delta_w": self._delta_w.copy(),
        }

    def switch_times(self, i: int) -> list[float]:
        return self._log.times(i)


class PreroutedSupervisor:
    """Algorithm 1 over an ordered candidate list (see the module docstring).

    Args:
        candidates: the θ_i in ring order after CAC (default: the grid's 11 diagonal points).
        dwell: t_d [s] ≥ 0, the length of each test window; below dt it means one step.
        dt: control period [s].
        kp: K_P ``(3, 3)`` [N·m/rad] of the computable V.
        decay_rate: the required decrease rate c of V̇ ≤ −c‖e‖² + k_f [W/(rad²)] ≥ 0.
        k_f: the slack k_f [W] ≥ 0.
        model_theta: θ of M̂ in V (the nominal model).
    """

    def __init__(
        self,
        candidates: CandidateList,
        dwell: float,
        dt: float,
        kp: SymmetricGain,
        decay_rate: float,
        k_f: float,
        model_theta: np.ndarray = NOMINAL_THETA,
    ) -> None:
        self.thetas = np.asarray(candidates.thetas, dtype=np.float64)
        self.dwell = float(dwell)
        self.dt = float(dt)
        self.kp = kp
        self.decay_rate = float(decay_rate)
        self.k_f = float(k_f)
        self.model_theta = np.asarray(model_theta, dtype=np.float64)
        self._log = _SwitchLog(self.dt)

    def allocate(self, n: int) -> None:
        self._log.allocate(n)
        self._v_start = np.zeros(n)
        self._error_integral = np.zeros(n)
        self._started = np.zeros(n, dtype=bool)

    def reset(self, mask: np.ndarray) -> None:
        self._log.reset(mask)
        self._error_integral[mask] = 0.0
        self._started[mask] = False

    def lyapunov(self, sig: TrackingSignals) -> np.ndarray:
        """Computable V = ½ Sᵀ M̂(q) S + ½ e1ᵀ K_P e1 [J], ``(n,)``."""
        m_hat = mass_matrix(sig.q, self.model_theta)
        m_s = np.einsum("nij,nj->ni", m_hat, sig.s)
        return 0.5 * (np.einsum("ni,ni->n", sig.s, m_s) + self.kp.quadratic(sig.e1))

    def select(self, sig: TrackingSignals, law: CACLaw) -> tuple[np.ndarray, np.ndarray]:
        """Test the window's V̇ inequality, move along the ring where it fails; returns the θ
        in the loop per env and the envs where CAC (and so adaptation) is in the loop."""
        v = self.lyapunov(sig)
        log = self._log
        started = self._started
        self._error_integral += np.where(
            started,
            self.dt
            * (np.einsum("ni,ni->n", sig.e1, sig.e1) + np.einsum("ni,ni->n", sig.e2, sig.e2)),
            0.0,
        )
        elapsed = (sig.step - log.last_step) * self.dt
        due = started & log.dwell_over(sig.step, self.dwell)
        failed = due & (
            v - self._v_start > -self.decay_rate * self._error_integral + self.k_f * elapsed
        )
        rows = np.flatnonzero(failed)
        if rows.size:
            nxt = log.active[rows] + 1
            nxt[nxt >= len(self.thetas)] = -1  # after the last candidate, back to CAC
            log.switch_to(rows, nxt, sig.step)
        restart = due | ~started
        log.last_step[restart] = sig.step[restart]
        self._v_start[restart] = v[restart]
        self._error_integral[restart] = 0.0
        self._started[:] = True
        on_cac = log.active < 0
        theta = np.where(on_cac[:, None], law.theta_hat, self.thetas[np.maximum(log.active, 0)])
        return theta, on_cac

    def observe(self, sig: TrackingSignals, tau: np.ndarray) -> None:
        """Alg. 1 needs nothing from the torque."""

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"active_candidate": self._log.active.copy(), "switch_count": self._log.count.copy()}

    def switch_times(self, i: int) -> list[float]:
        return self._log.times(i)
