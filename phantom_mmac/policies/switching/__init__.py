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

from phantom_mmac.policies.switching.instantaneous import (
    DEFAULT_EXCITATION_FLOOR,
    DEFAULT_EXCITATION_THRESHOLD,
    DEFAULT_GATE,
    GATES,
    WELLPOSED_RATIO,
    InstantaneousSupervisor,
)
from phantom_mmac.policies.switching.kernel import delta_w
from phantom_mmac.policies.switching.prediction import (
    DEFAULT_FILTER_BANDWIDTH,
    DEFAULT_PREDICTION_MODEL,
    PREDICTION_MODELS,
    MomentumPrediction,
    PaperPrediction,
    make_prediction_model,
)
from phantom_mmac.policies.switching.prerouted import PreroutedSupervisor

__all__ = [
    "DEFAULT_EXCITATION_FLOOR",
    "DEFAULT_EXCITATION_THRESHOLD",
    "DEFAULT_FILTER_BANDWIDTH",
    "DEFAULT_GATE",
    "DEFAULT_PREDICTION_MODEL",
    "GATES",
    "PREDICTION_MODELS",
    "WELLPOSED_RATIO",
    "InstantaneousSupervisor",
    "MomentumPrediction",
    "PaperPrediction",
    "PreroutedSupervisor",
    "delta_w",
    "make_prediction_model",
]
