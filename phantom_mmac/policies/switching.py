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

    Gate: with ξ_s = B ξ B, B = diag(theta_scale) (the grid half-widths: ξ_s in N²·m²·s is
    the torque energy a full-range change of each parameter explains), θ_LS is used only if
    λ_min(ξ_s) > max(threshold · trace ξ_s, floor). ``gate="wellposed"`` (default, the paper:
    "(θ − θ_i) = ξ⁻¹(t)ω_i(t) where ξ(t) > 0") takes threshold = :data:`WELLPOSED_RATIO` and
    floor = 0, a test of numerical invertibility only; ``gate="identified"`` takes the
    excitation_threshold and excitation_floor of an identification-accuracy test (a
    departure from the paper). The test is exact and cheap: it holds iff ξ_s − μI has a
    Cholesky factorization. A singular or ill-conditioned ξ never passes, so it never resets
    θ̂ and never produces NaN.

    Each step is one compiled pass over the envs (rows, regression, gate, solve, grid search,
    ΔW, dwell, reset; see :class:`InstantaneousSupervisor`), in blocks of
    :data:`~phantom_mmac.policies.regression.LANES` envs: the rows per env, then the
    regression (:mod:`~phantom_mmac.policies.regression`), the grid search and ΔW as SIMD code
    over the block, then the rule per env. In the external-decision mode
    (``automatic=False``) the same pass runs but θ̂ is reset only on request
    (:meth:`InstantaneousSupervisor.request_reset`): the hook of the switching RL task.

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
from numba import types
from numba.extending import intrinsic
from numpy.typing import ArrayLike

from phantom_mmac.envs.dynamics import (
    _JIT,
    NOMINAL_THETA,
    _kinetic_gradient_from_trig,
    _regressor_from_trig,
    mass_matrix,
    regressor_trig,
)
from phantom_mmac.envs.integrator import PARALLEL_MIN_BATCH, variant
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import TAU_LIMITS, SymmetricGain, TrackingSignals
from phantom_mmac.policies.candidates import (
    CandidateGrid,
    CandidateList,
    CandidateSet,
    Metric,
    grid_nearest_into,
    grid_nearest_lanes,
)
from phantom_mmac.policies.lane_layout import BLOCK_SIZE, LANES, STATE_SIZE, THETA_AT, n_blocks
from phantom_mmac.policies.regression import load_rows, regression_lanes, store_theta

PREDICTION_MODELS = ("paper", "momentum")
# Defaults chosen by measurement on the nominal plant; the numbers are in docs/controllers.md.
DEFAULT_PREDICTION_MODEL = "momentum"  # a better θ_LS than "paper" at every time from 1 s on
DEFAULT_FILTER_BANDWIDTH = 20.0  # a [rad/s]: faster early estimates than 10, less bias than 40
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
# gate="identified": the first round's defaults (θ_LS first used at 4.3 s on the nominal plant).
DEFAULT_EXCITATION_THRESHOLD = 1e-5  # λ_min/trace of ξ_s; lowest tested keeping θ_LS in a cell
DEFAULT_EXCITATION_FLOOR = 1e-6  # λ_min(ξ_s) [N²·m²·s] = (1 mN·m)² over 1 s: a tiny ξ never
_N_GRAVITY = 2  # θ7, θ8: the last two columns of every regressor are the gravity terms
_N_INERTIAL = 6
_P = 8  # parameters θ1 … θ8; a compile-time constant of the fused step (unrolled loops)
_CHUNKS_PER_THREAD = 4  # work split of the parallel kernel
_WORK_SIZE = 135 + (_P + 2) * LANES  # scratch doubles per chunk of the fused step (_instant_range)


@intrinsic
def _address_as_pointer(typingctx, address):
    """The integer ``address`` as a ``void*`` (for :func:`_unmanaged`)."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.voidptr))

    return types.voidptr(address), codegen


@nb.njit(**_JIT)
def _unmanaged(a):
    """A view of the C-contiguous array ``a`` that carries no reference count.

    numba passes arrays to (inlined) helper functions with an atomic reference-count update
    on entry and exit; in Algorithm 2's per-env loop those were a third of the step. The fused
    step runs on such views; the caller keeps the arrays themselves alive meanwhile."""
    if not a.flags.c_contiguous:
        raise ValueError("the fused step needs C-contiguous arrays")
    return nb.carray(_address_as_pointer(a.ctypes.data), a.shape, a.dtype)


def delta_w(
    theta_i: np.ndarray, theta_hat: np.ndarray, theta_ls: np.ndarray, gamma: SymmetricGain
) -> np.ndarray:
    """ΔW_i = ½‖θ_i − θ_LS‖²_{Γ⁻¹} − ½‖θ̂ − θ_LS‖²_{Γ⁻¹} [J], broadcast over leading axes.

    ``theta_i``, ``theta_hat``, ``theta_ls``: ``(..., p)``; ``gamma``: Γ."""
    return 0.5 * (
        gamma.inverse_quadratic(theta_i - theta_ls) - gamma.inverse_quadratic(theta_hat - theta_ls)
    )


@nb.njit(inline="always", **_JIT)
def _inverse_quadratic(x, gamma_diag, gamma_inv, diagonal, p):
    """xᵀ Γ⁻¹ x over ``x[:p]`` as ``SymmetricGain.inverse_quadratic`` forms it: Σ x_i (x_i / γ_i)
    for a diagonal Γ, else Σ_i x_i (Σ_j x_j (Γ⁻¹)_ji)."""
    s = 0.0
    if diagonal:
        for i in range(p):
            s += x[i] * (x[i] / gamma_diag[i])
    else:
        for i in range(p):
            kx = 0.0
            for j in range(p):
                kx += x[j] * gamma_inv[j, i]
            s += x[i] * kx
    return s


@nb.njit(inline="always", **_JIT)
def _delta_w_env(cand, theta_hat, theta_ls, n, gamma_diag, gamma_inv, diagonal, work):
    """ΔW [J] of candidate ``cand (8,)`` for env n (see :func:`delta_w`); ``work (8,)``."""
    for i in range(_P):
        work[i] = cand[i] - theta_ls[n, i]
    w_i = _inverse_quadratic(work, gamma_diag, gamma_inv, diagonal, _P)
    for i in range(_P):
        work[i] = theta_hat[n, i] - theta_ls[n, i]
    return 0.5 * (w_i - _inverse_quadratic(work, gamma_diag, gamma_inv, diagonal, _P))


@nb.njit(**_JIT)
def _delta_w_rows(theta_i, theta_hat, theta_ls, gamma_diag, gamma_inv, diagonal, out):
    """ΔW of ``theta_i (m, k, 8)`` against ``theta_hat (m, 8)``, ``theta_ls (m, 8)`` into ``out
    (m, k)``: the same arithmetic as Algorithm 2's own decision."""
    cand, work = np.empty(_P), np.empty(_P)
    for r in range(theta_i.shape[0]):
        for c in range(theta_i.shape[1]):
            for i in range(_P):
                cand[i] = theta_i[r, c, i]
            out[r, c] = _delta_w_env(
                cand, theta_hat, theta_ls, r, gamma_diag, gamma_inv, diagonal, work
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
        self._y_prev[...] = sig.y


@nb.njit(inline="always", **_JIT)
def _momentum_rows_env(
    trig, qd, tau, fresh, bandwidth, keep, half_gain, mom, tau_filt, n, y_out, mg, yk, unit,
    zero, y_c,
):  # fmt: skip
    """Env n of :meth:`MomentumPrediction.rows`: advances the filter state ``mom[n] (4, 3, 8)``
    (p_prev, r_prev, f·p, f·r) and ``tau_filt[n] (3,)`` with ``tau (3,)`` (the torque held over
    the last period) and writes Y_f into ``y_out (3, 8)``; ``trig[n] (6,)``: the sines
    and cosines of the position estimate (``TrackingSignals.trig``); ``qd (3,)``: the velocity
    estimate; ``fresh``: the episode's first step (filters at rest). ``mg``, ``yk``, ``y_c`` (3, 8),
    ``unit``, ``zero`` (3,) are scratch."""
    for j in range(3):
        zero[j] = 0.0
    trig = (trig[n, 0], trig[n, 1], trig[n, 2], trig[n, 3], trig[n, 4], trig[n, 5])
    # One regressor gives M(q) q̇̂ (columns θ1–θ6) and G(q) (θ7, θ8).
    _regressor_from_trig(trig, zero, zero, qd, mg)
    _kinetic_gradient_from_trig(trig, qd, yk, unit, zero, y_c)  # C(q, q̇̂)ᵀ q̇̂
    for i in range(3):
        for c in range(8):
            if c < _N_INERTIAL:
                p_now = mg[i, c]
                r_now = 0.0 - yk[i, c]
            else:
                p_now = 0.0
                r_now = mg[i, c] - yk[i, c]
            p_f = mom[n, 2, i, c] * keep + half_gain * (p_now + mom[n, 0, i, c])
            r_f = mom[n, 3, i, c] * keep + half_gain * (r_now + mom[n, 1, i, c])
            if fresh:  # an episode's first step: no period behind it, the filters stay at rest
                p_f = 0.0
                r_f = 0.0
            mom[n, 0, i, c] = p_now
            mom[n, 1, i, c] = r_now
            mom[n, 2, i, c] = p_f
            mom[n, 3, i, c] = r_f
            y_out[i, c] = bandwidth * (p_now - p_f) + r_f
        t_f = tau_filt[n, i] * keep + (2.0 * half_gain) * tau[i]
        tau_filt[n, i] = 0.0 if fresh else t_f


@nb.njit(**_JIT)
def _momentum_rows_kernel(
    trig, qd, tau, has_prev, bandwidth, keep, half_gain, mom, tau_filt, y_out
):  # fmt: skip
    mg, yk, y_c, y_n = np.empty((3, 8)), np.empty((3, 8)), np.empty((3, 8)), np.empty((3, 8))
    qd_n, tau_n, unit, zero = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for n in range(qd.shape[0]):
        for j in range(3):
            qd_n[j], tau_n[j] = qd[n, j], tau[n, j]
        _momentum_rows_env(
            trig, qd_n, tau_n, not has_prev[n], bandwidth, keep, half_gain, mom, tau_filt, n,
            y_n, mg, yk, unit, zero, y_c,
        )  # fmt: skip
        for i in range(3):
            for j in range(8):
                y_out[n, i, j] = y_n[i, j]


def _trig(sig: TrackingSignals) -> np.ndarray:
    """The sines and cosines of ``sig.q`` ``(n, 6)``: those computed with CAC's regressor, or
    computed here when the signals came without one."""
    if sig.trig is not None:
        return np.ascontiguousarray(sig.trig, dtype=np.float64)
    return regressor_trig(sig.q)


class MomentumPrediction:
    """Filtered momentum form (no acceleration): rows Y_f = a(Y_p − f·Y_p) + f·(−Y_k + Y_G),
    τ_f = f·τ with f = a/(s + a), ``bandwidth`` a [rad/s] > 0, at period ``dt`` [s].

    Discretization over each period [t_{k−1}, t_k]: the exact zero-order-hold filter for the
    torque (it was held), the trapezoidal average of the two samples for the measured
    regressors, which vary continuously. The filters start at zero at the episode start,
    where the motion starts from rest (p(0) ≈ 0), so both sides start consistently.

    The per-env arithmetic is one compiled function, also inlined into Algorithm 2's fused
    step (:class:`InstantaneousSupervisor`)."""

    def __init__(self, bandwidth: float, dt: float) -> None:
        self.bandwidth = float(bandwidth)
        self._keep = math.exp(-self.bandwidth * dt)  # the filter's per-step pole
        self._half_gain = 0.5 * (1.0 - self._keep)

    def allocate(self, n: int) -> None:
        self._mom = np.zeros((n, 4, 3, 8))  # p_prev, r_prev, f·p, f·r per env
        self._tau_filt = np.zeros((n, 3))

    def reset(self, mask: np.ndarray) -> None:
        self._mom[mask] = 0.0
        self._tau_filt[mask] = 0.0

    def rows(
        self, sig: TrackingSignals, tau_prev: np.ndarray, has_prev: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(Y_f (n, 3, 8), τ_f (n, 3))`` of this step, from the estimates in ``sig``, the
        torque ``tau_prev (n, 3)`` [N·m] held over the last period and ``has_prev (n,)`` (False:
        an episode's first step)."""
        y = np.empty((len(has_prev), 3, 8))
        _momentum_rows_kernel(
            _trig(sig),
            np.ascontiguousarray(sig.qd, dtype=np.float64),
            np.ascontiguousarray(tau_prev, dtype=np.float64),
            np.ascontiguousarray(has_prev, dtype=np.bool_),
            self.bandwidth,
            self._keep,
            self._half_gain,
            self._mom,
            self._tau_filt,
            y,
        )
        return y, self._tau_filt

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
# Algorithm 2's step, fused: rows, regression, gate, solve, search, ΔW, dwell, reset.
# --------------------------------------------------------------------------------------------
@nb.njit(inline="always", **_JIT)
def _dwell_over(step, last_step, dt, dwell):
    """The dwell since the last reset is over (exact in whole steps; see _SwitchLog)."""
    return (step - last_step) * dt >= dwell * (1.0 - 1e-12)


@nb.njit(inline="always", **_JIT)
def _reset_env(n, cand, index, step, theta_hat, active, last_step, count, switched):
    """θ̂ of env n := candidate ``cand (8,)`` of flat ``index``; a change of candidate is a
    switch (counted, flagged in ``switched`` for the time log)."""
    for i in range(_P):
        theta_hat[n, i] = cand[i]
    if index != active[n]:
        count[n] += 1
        switched[n] = True
    active[n] = index
    last_step[n] = step


@nb.njit(inline="always", **_JIT)
def _decide_env(
    n, cand, index, dw, automatic, step, dt, dwell, theta_hat, delta_w, best_index, active,
    last_step, count, switched,
):  # fmt: skip
    """Env n's nearest candidate ``cand (8,)`` (flat ``index``) with its ΔW ``dw`` [J] and, in
    automatic mode, Algorithm 2's rule: reset where ΔW < 0 and the dwell is over."""
    delta_w[n] = dw
    best_index[n] = index
    if automatic and dw < 0.0 and _dwell_over(step, last_step[n], dt, dwell):
        _reset_env(n, cand, index, step, theta_hat, active, last_step, count, switched)


@nb.njit(inline="always", **_JIT)
def _delta_w_lanes(m, start, cand_lanes, theta_lanes, theta_hat, gamma_diag, out, w_hat):
    """ΔW [J] of lanes 0 … m−1 (envs start …) for a diagonal Γ, as SIMD code over the lanes:
    the arithmetic of :func:`_delta_w_env` in the same order. ``cand_lanes``, ``theta_lanes``
    lane-major (coordinate i of lane b at ``i * width + b``); ``out``, ``w_hat`` (width,)."""
    width = out.shape[0]
    for b in range(m):
        out[b] = 0.0
        w_hat[b] = 0.0
    for i in range(_P):
        g = gamma_diag[i]
        for b in range(m):
            t = theta_lanes[i * width + b]
            x = cand_lanes[i * width + b] - t
            out[b] += x * (x / g)
            h = theta_hat[start + b, i] - t
            w_hat[b] += h * (h / g)
    for b in range(m):
        out[b] = 0.5 * (out[b] - w_hat[b])


@nb.njit(error_model="numpy", **_JIT)  # every divisor is > 0: no zero checks needed
def _instant_range(
    lo, hi, trig, qd, y_ctrl, tau_raw, tau_limit, has_prev, step, momentum, bandwidth, keep,
    half_gain, mom, tau_filt, y_prev, reg_state, decay, dt, scale, threshold, floor, search,
    values, offsets, inv_step, gamma_diag, gamma_inv, diagonal, automatic, dwell, theta_hat,
    theta_ls, delta_w, best, best_index, ok, active, last_step, count, switched, ws,
):  # fmt: skip
    """Envs ``lo … hi − 1`` of one Algorithm 2 step (see ``InstantaneousSupervisor.update``),
    ``lo`` a multiple of LANES; returns the number of switches. ``reg_state (n_blocks,
    BLOCK_SIZE)``: the blocks of :mod:`.regression` (ξ, β and their scratch); ``ws
    (_WORK_SIZE,)``: per-env scratch space."""
    p = _P
    qd_n, tau, tau_data = ws[0:3], ws[3:6], ws[6:9]
    unit, zero = ws[9:12], ws[12:15]
    target, cand, work = ws[15:23], ws[23:31], ws[31:39]
    y_data = ws[39:63].reshape((3, p))
    mg, yk, y_c = ws[63:87].reshape((3, 8)), ws[87:111].reshape((3, 8)), ws[111:135].reshape((3, 8))
    cand_lanes = ws[135 : 135 + p * LANES]  # lane-major, as θ_LS in the block
    dw_lanes, w_hat = ws[135 + p * LANES : 135 + (p + 1) * LANES], ws[135 + (p + 1) * LANES :]
    flat, exact = np.empty(LANES, np.int64), np.empty(LANES, np.bool_)
    total = 0
    for start in range(lo, hi, LANES):
        m = min(LANES, hi - start)
        lanes = reg_state[start // LANES]  # this block's ξ, β and scratch, lane-major
        for b in range(m):  # this block's regression rows, into the lanes
            n = start + b
            switched[n] = False
            for j in range(3):  # the torque that acted: the command, saturated at the limits
                tau[j] = min(max(tau_raw[n, j], -tau_limit[j]), tau_limit[j])
            if momentum:
                for j in range(3):
                    qd_n[j] = qd[n, j]
                _momentum_rows_env(
                    trig, qd_n, tau, not has_prev[n], bandwidth, keep, half_gain, mom, tau_filt,
                    n, y_data, mg, yk, unit, zero, y_c,
                )  # fmt: skip
                for j in range(3):
                    tau_data[j] = tau_filt[n, j]
            else:  # "paper": the previous step's control regressor against the previous torque
                for i in range(3):
                    tau_data[i] = tau[i]
                    for j in range(p):
                        y_data[i, j] = y_prev[n, i, j]
                        y_prev[n, i, j] = y_ctrl[n, i, j]
            load_rows(lanes, b, has_prev[n], y_data, tau_data)
        regression_lanes(m, lanes, decay, dt, scale, threshold, floor)  # SIMD over the block
        theta_lanes = lanes[THETA_AT : THETA_AT + p * LANES]  # θ_LS of the block
        if search:  # a grid with diagonal Γ: the nearest point per coordinate, SIMD too
            grid_nearest_lanes(
                m, theta_lanes, values, offsets, inv_step, cand_lanes, flat, exact, p
            )  # fmt: skip
            if diagonal:
                _delta_w_lanes(
                    m, start, cand_lanes, theta_lanes, theta_hat, gamma_diag, dw_lanes, w_hat
                )  # fmt: skip
        for b in range(m):  # back to the env: θ_LS, then ΔW of the nearest candidate, reset
            n = start + b
            ok[n] = store_theta(lanes, b, n, theta_ls)
            if not ok[n]:
                delta_w[n] = np.nan
                best_index[n] = -1
                continue
            if not search:  # a list or a non-diagonal Γ: searched between two passes
                continue
            index = flat[b]
            if exact[b]:
                for i in range(p):
                    cand[i] = cand_lanes[i * LANES + b]
            else:  # uneven values, where the lane search's guess missed: binary search
                for i in range(p):
                    target[i] = theta_ls[n, i]
                index = grid_nearest_into(values, offsets, inv_step, target, cand, p)
            for i in range(p):
                best[n, i] = cand[i]
            if exact[b] and diagonal:
                dw = dw_lanes[b]
            else:
                dw = _delta_w_env(
                    cand, theta_hat, theta_ls, n, gamma_diag, gamma_inv, diagonal, work
                )  # fmt: skip
            _decide_env(
                n, cand, index, dw, automatic, step[n], dt, dwell, theta_hat, delta_w,
                best_index, active, last_step, count, switched,
            )  # fmt: skip
            total += switched[n]
    return total


def _instant_kernel_py(
    n_chunks, trig, qd, y_ctrl, tau_raw, tau_limit, has_prev, step, momentum, bandwidth, keep,
    half_gain, mom, tau_filt, y_prev, reg_state, decay, dt, scale, threshold, floor, search,
    values, offsets, inv_step, gamma_diag, gamma_inv, diagonal, automatic, dwell, theta_hat,
    theta_ls, delta_w, best, best_index, ok, active, last_step, count, switched, work,
):  # fmt: skip
    n = qd.shape[0]
    blocks = reg_state.shape[0]
    total = 0
    for c in nb.prange(n_chunks):  # whole blocks of LANES envs per chunk
        u = _unmanaged  # every array as a view without reference counting (see there)
        lo = c * blocks // n_chunks * LANES
        hi = min((c + 1) * blocks // n_chunks * LANES, n)
        total += _instant_range(
            lo, hi, u(trig), u(qd), u(y_ctrl), u(tau_raw),
            u(tau_limit), u(has_prev), u(step), momentum, bandwidth, keep, half_gain, u(mom),
            u(tau_filt), u(y_prev), u(reg_state), decay, dt, u(scale), threshold, floor,
            search, u(values), u(offsets), u(inv_step), u(gamma_diag), u(gamma_inv), diagonal,
            automatic, dwell, u(theta_hat), u(theta_ls), u(delta_w), u(best), u(best_index),
            u(ok), u(active), u(last_step), u(count), u(switched), u(work[c]),
        )  # fmt: skip
    return total


_instant_kernel_serial = nb.njit(**_JIT)(variant(_instant_kernel_py, "_serial"))
_instant_kernel_parallel = nb.njit(parallel=True, **_JIT)(variant(_instant_kernel_py, "_parallel"))


@nb.njit(**_JIT)
def _decide_kernel(
    rows, cands, index, automatic, step, dt, dwell, gamma_diag, gamma_inv, diagonal, theta_hat,
    theta_ls, delta_w, best_index, active, last_step, count, switched,
):  # fmt: skip
    """:func:`_decide_env` for envs ``rows`` with their nearest candidates ``cands (m, 8)``,
    ``index (m,)`` found outside (a list, or a non-diagonal Γ); returns the switch count."""
    cand, work = np.empty(_P), np.empty(_P)
    total = 0
    for r in range(rows.shape[0]):
        n = rows[r]
        for i in range(_P):
            cand[i] = cands[r, i]
        dw = _delta_w_env(cand, theta_hat, theta_ls, n, gamma_diag, gamma_inv, diagonal, work)
        _decide_env(
            n, cand, index[r], dw, automatic, step[n], dt, dwell, theta_hat, delta_w,
            best_index, active, last_step, count, switched,
        )  # fmt: skip
        total += switched[n]
    return total


@nb.njit(**_JIT)
def _request_kernel(
    req_index, req_theta, ok, step, dt, dwell, theta_hat, active, last_step, count, switched
):
    """Requested resets (external-decision mode): env n to candidate ``req_index[n]`` (≥ 0)
    where θ_LS is available and the dwell is over; returns the switch count."""
    cand = np.empty(_P)
    total = 0
    for n in range(req_index.shape[0]):
        switched[n] = False
        if req_index[n] >= 0 and ok[n] and _dwell_over(step[n], last_step[n], dt, dwell):
            for i in range(_P):
                cand[i] = req_theta[n, i]
            _reset_env(
                n, cand, req_index[n], step[n], theta_hat, active, last_step, count, switched
            )
            total += switched[n]
    return total


# --------------------------------------------------------------------------------------------
# Per-env switch bookkeeping shared by both supervisors.
# --------------------------------------------------------------------------------------------
class _SwitchLog:
    """Active candidate (−1 = CAC's adapted θ̂), switch count and switch times per env.

    Switch events are kept as arrays (env, episode, step), one block per step with switches,
    instead of per-env Python lists: Alg. 1 switches in a third of all env-steps, and a loop
    over those envs cost 4× CAC's whole step at n = 1024. Blocks are merged (and events of
    finished episodes dropped) when times are read or the block list grows long. Algorithm 2's
    compiled step updates ``active``, ``count`` and ``last_step`` itself and hands the envs
    that switched to :meth:`record`."""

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
            self.record(switched, step)

    def record(self, switched: np.ndarray, step: np.ndarray) -> None:
        """Log a switch of each env in ``switched`` (int array, already counted) at ``step``."""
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
        self.automatic = bool(automatic)
        p = self.theta_scale.size
        if p != _P or candidates.n_params != _P:
            raise ValueError(f"Algorithm 2 works on the {_P} parameters θ1 … θ{_P}")
        self._diagonal = gamma.diagonal is not None
        self._gamma_diag = gamma.diagonal if self._diagonal else np.ones(p)
        self._gamma_inv = np.eye(p) if self._diagonal else np.array(gamma._inverse)
        self._decay = math.exp(-self.forgetting * self.dt)
        self._momentum = isinstance(prediction, MomentumPrediction)
        self._log = _SwitchLog(self.dt)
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
            self._values, self._offsets, self._inv_step = value.search_tables
        else:
            self._values, self._offsets = np.zeros(1), np.zeros(2, dtype=np.int64)
            self._inv_step = np.zeros(1)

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
        self._switched = np.zeros(n, dtype=bool)
        self._req_index = np.full(n, -1, dtype=np.int64)
        self._req_theta = np.zeros((n, p))
        self._requested = False
        parallel = n >= PARALLEL_MIN_BATCH  # below, thread hand-off costs more than it saves
        self._n_chunks = _CHUNKS_PER_THREAD * nb.get_num_threads() if parallel else 1
        self._kernel = _instant_kernel_parallel if parallel else _instant_kernel_serial
        self._work = np.zeros((self._n_chunks, _WORK_SIZE))
        if self._momentum:  # unused arrays of the other model, so one kernel serves both
            self._mom, self._tau_filt = self.prediction._mom, self.prediction._tau_filt
            self._y_prev = np.zeros((1, 3, p))
        else:
            self._mom, self._tau_filt = np.zeros((1, 4, 3, 8)), np.zeros((1, 3))
            self._y_prev = self.prediction._y_prev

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
        self._req_index[mask] = -1

    def update(self, sig: TrackingSignals, law: CACLaw) -> None:
        """This step's regression, θ_LS, nearest candidate and ΔW; in automatic mode also
        Algorithm 2's reset of ``law.theta_hat`` (in place)."""
        pred = self.prediction
        log = self._log
        switches = self._kernel(
            self._n_chunks, _trig(sig), sig.qd, sig.y, self._tau_raw, TAU_LIMITS, self._has_prev,
            sig.step, self._momentum, getattr(pred, "bandwidth", 0.0),
            getattr(pred, "_keep", 0.0), getattr(pred, "_half_gain", 0.0), self._mom,
            self._tau_filt, self._y_prev, self._reg_state, self._decay, self.dt,
            self.theta_scale, self.excitation_threshold, self.excitation_floor, self._search,
            self._values, self._offsets, self._inv_step, self._gamma_diag, self._gamma_inv,
            self._diagonal, self.automatic, self.dwell, law.theta_hat, self._theta_ls,
            self._delta_w, self._best, self._best_index, self._ok, log.active, log.last_step,
            log.count, self._switched, self._work,
        )  # fmt: skip
        first = self._ok & (self._first_ok_step < 0)
        self._first_ok_step[first] = sig.step[first]
        if not self._search:
            rows = np.flatnonzero(self._ok)
            if rows.size:
                best, index = self._candidates.nearest(self._theta_ls[rows], self.metric)
                self._best[rows] = best
                switches += _decide_kernel(
                    rows, best, index, self.automatic, sig.step, self.dt, self.dwell,
                    self._gamma_diag, self._gamma_inv, self._diagonal, law.theta_hat,
                    self._theta_ls, self._delta_w, self._best_index, log.active,
                    log.last_step, log.count, self._switched,
                )  # fmt: skip
        if switches:
            log.record(np.flatnonzero(self._switched), sig.step)

    def select(self, sig: TrackingSignals, law: CACLaw) -> tuple[np.ndarray, None]:
        """θ for the law: θ̂, after the resets requested for this step (external mode)."""
        if self._requested:
            self._requested = False
            switches = _request_kernel(
                self._req_index, self._req_theta, self._ok, sig.step, self.dt, self.dwell,
                law.theta_hat, self._log.active, self._log.last_step, self._log.count,
                self._switched,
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
            _delta_w_rows(
                th, theta_hat[rows], self._theta_ls[rows], self._gamma_diag, self._gamma_inv,
                self._diagonal, out,
            )  # fmt: skip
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
            "theta_ls_since": np.where(
                self._first_ok_step >= 0, self._first_ok_step * self.dt, np.nan
            ),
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

    def update(self, sig: TrackingSignals, law: CACLaw) -> None:
        """Alg. 1 tests at :meth:`select`; nothing to take in before."""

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
