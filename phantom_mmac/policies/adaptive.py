"""Certainty-equivalence classical adaptive control (CAC; CAOFB on observer estimates).

The paper's law (section 2), in discrete time at the control period dt, per env::

    e1 = q − q_des,  e2 = q̇ − q̇_d,  λ = λ0/(1 + ‖e1‖),  S = e2 + λ e1,  q̇_r = q̇_d − λ e1
    τ_k = Y(q, q̇_r, q̇_d, q̈_d) θ̂_k − K_P e1 − K_D e2
    θ̂_{k+1} = Proj(θ̂_k − dt Γ Yᵀ S)

with Y θ = M(q) q̈_d + C(q, q̇_r) q̇_d + G(q) (``dynamics.regressor``) and Proj the clip onto
the box [−bound, +bound] (the parameter grid's half-widths by default). The clip is the
Euclidean projection, which equals the Γ⁻¹-weighted one for a diagonal Γ (the paper's Γ is
diagonal); it keeps θ̂ bounded however large Γ or the errors are. With θ̂ ≡ 0 the law is PD.

cac uses the backward-difference velocity (the paper's state feedback), cac_ofb the same law
on the high-gain observer's (q̂, q̇̂) (CAOFB), both built in :mod:`phantom_mmac.policies.registry`.

Units (SI): τ [N·m], K_P [N·m/rad], K_D [N·m·s/rad], θ as in ``dynamics`` (kg·m², N·m), Γ in
θ-units² per J (so dt·Γ·Yᵀ S has θ's units).
"""

from __future__ import annotations

import numpy as np

from phantom_mmac.policies.base import SymmetricGain, TrackingSignals
from phantom_mmac.policies.baselines import pd_torque


def cac_torque(
    y: np.ndarray,
    theta: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    kp: SymmetricGain,
    kd: SymmetricGain,
) -> np.ndarray:
    """τ = Y θ − K_P e1 − K_D e2 [N·m], ``(n, 3)``; ``y (n, 3, 8)``, ``theta (n, 8)``."""
    return np.einsum("nij,nj->ni", y, theta) + pd_torque(e1, e2, kp, kd)


def cac_adaptation_step(
    theta_hat: np.ndarray,
    y: np.ndarray,
    s: np.ndarray,
    gamma: SymmetricGain,
    dt: float,
    bound: np.ndarray,
) -> np.ndarray:
    """θ̂_{k+1} = clip(θ̂_k − dt Γ Yᵀ S, −bound, bound), ``(n, 8)``.

    ``theta_hat (n, 8)``, ``y (n, 3, 8)``, ``s (n, 3)`` [rad/s], ``dt`` [s], ``bound (8,)``."""
    yts = np.einsum("nji,nj->ni", y, s)
    # np.clip's max-then-min as two ufunc calls (a few times cheaper for one env): the same
    # bits, as the bounds are nonzero (a tie of signed zeros is the only case they could differ)
    return np.minimum(np.maximum(theta_hat - dt * gamma.apply(yts), -bound), bound)


class CACLaw:
    """The CAC law with per-env θ̂ ``(n, 8)``, started at ``theta0`` at every episode start.

    Args:
        kp, kd: ``(3, 3)`` positive definite [N·m/rad], [N·m·s/rad].
        gamma: Γ ``(8, 8)`` symmetric positive definite.
        dt: control period [s].
        theta0: θ̂(0) ``(8,)`` inside the bounds.
        bound: projection half-widths ``(8,)`` > 0.
    """

    needs_regressor = True

    def __init__(
        self,
        kp: np.ndarray,
        kd: np.ndarray,
        gamma: np.ndarray,
        dt: float,
        theta0: np.ndarray,
        bound: np.ndarray,
    ) -> None:
        self.kp = SymmetricGain(kp)
        self.kd = SymmetricGain(kd)
        self.gamma = SymmetricGain(gamma)
        self.dt = float(dt)
        self.theta0 = np.array(theta0, dtype=np.float64)
        self.bound = np.array(bound, dtype=np.float64)
        self.theta_hat = np.zeros((0, self.theta0.size))
        self._theta_used = self.theta_hat

    def allocate(self, n: int) -> None:
        self.theta_hat = np.tile(self.theta0, (n, 1))
        self._theta_used = self.theta_hat.copy()

    def reset(self, mask: np.ndarray) -> None:
        self.theta_hat[mask] = self.theta0
        self._theta_used[mask] = self.theta0

    def torque(self, sig: TrackingSignals, theta: np.ndarray | None = None) -> np.ndarray:
        """τ with ``theta (n, 8)`` if given (a supervisor's choice), else with θ̂."""
        self._theta_used = self.theta_hat if theta is None else theta
        return cac_torque(sig.y, self._theta_used, sig.e1, sig.e2, self.kp, self.kd)

    def adapt(self, sig: TrackingSignals, mask: np.ndarray | None = None) -> None:
        """One adaptation step for all envs, or only where ``mask (n,)`` is true."""
        new = cac_adaptation_step(self.theta_hat, sig.y, sig.s, self.gamma, self.dt, self.bound)
        self.theta_hat = new if mask is None else np.where(mask[:, None], new, self.theta_hat)

    def theta_in_loop(self) -> np.ndarray:
        """θ the last torque used, ``(n, 8)``."""
        return self._theta_used
