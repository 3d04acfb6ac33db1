"""Reference control laws: PD, and computed torque with known parameters.

* PD: τ = −K_P e1 − K_D e2 with the paper's gains. It is CAC with θ̂ ≡ 0 (no feed-forward,
  no adaptation), so it shows what the model term of CAC adds. Without gravity compensation
  it leaves a static error of about G/K_P (θ7 = 0.089 N·m over K_P = 1.2 N·m/rad on joint 2:
  0.07 rad).
* Computed torque: τ = M(q)(q̈_d − K_P' e1 − K_D' e2) + C(q, q̇) q̇ + G(q) with the plant's θ
  given explicitly — the ideal reference a model-based controller could reach. The loop is then
  e1'' + K_D' e1' + K_P' e1 = (friction, quantization and sampling effects) per joint, so the
  outer gains are accelerations per error: K_P' in 1/s², K_D' in 1/s.

Both take errors from a velocity source (encoder-only observations) through
:class:`~phantom_mmac.policies.base.TrackingSignals`.
"""

from __future__ import annotations

import numpy as np

from phantom_mmac.envs.dynamics import regressor
from phantom_mmac.policies.base import SymmetricGain, TrackingSignals

CT_OMEGA = 30.0
"""Closed-loop bandwidth ω_n [rad/s] of the computed-torque error dynamics (ζ = 1).

At 200 Hz with a zero-order hold and backward-difference velocity, each joint's error loop
(a double integrator after the exact model inversion) has discrete poles with |z| ≤ 0.90 for
ω_n = 30, ζ = 1 (slowest mode ≈ 21 rad/s); the loop stays stable up to ω_n ≈ 60 but the
velocity noise fed through K_D' grows (one encoder count per step, 1.37e-4 rad / 5 ms =
0.027 rad/s, gives K_D'·0.027 = 1.6 rad/s² of commanded acceleration jitter at ω_n = 30). The
static error a Coulomb torque τ_c causes is τ_c/(M K_P'): 0.01 N·m on joint 3
(M33 ≈ 2.5e-3 kg·m²) gives 4.4e-3 rad."""
CT_KP = np.eye(3) * CT_OMEGA**2  # [1/s²]
CT_KD = np.eye(3) * 2.0 * CT_OMEGA  # [1/s], critical damping
CT_KP.setflags(write=False)
CT_KD.setflags(write=False)


def pd_torque(e1: np.ndarray, e2: np.ndarray, kp: SymmetricGain, kd: SymmetricGain) -> np.ndarray:
    """τ = −K_P e1 − K_D e2 [N·m], ``(n, 3)``; ``e1`` [rad], ``e2`` [rad/s] ``(n, 3)``,
    ``kp`` [N·m/rad], ``kd`` [N·m·s/rad] ``(3, 3)``."""
    return -kp.apply(e1) - kd.apply(e2)


def computed_torque(
    sig: TrackingSignals, theta: np.ndarray, kp: SymmetricGain, kd: SymmetricGain
) -> np.ndarray:
    """τ = M(q) a + C(q, q̇) q̇ + G(q), a = q̈_d − K_P' e1 − K_D' e2, as one regressor call.

    ``theta`` (8,) or ``(n, 8)`` SI; ``kp`` [1/s²], ``kd`` [1/s] ``(3, 3)``. Returns ``(n, 3)``
    [N·m]."""
    accel = sig.ddq_des + pd_torque(sig.e1, sig.e2, kp, kd)  # in rad/s², not N·m, here
    y = regressor(sig.q, sig.dq, sig.dq, accel)
    return np.einsum("nij,...j->ni", y, theta)


class PDLaw:
    """Stateless PD law, :func:`pd_torque`; ``kp``, ``kd`` ``(3, 3)`` positive definite."""

    needs_regressor = False

    def __init__(self, kp: np.ndarray, kd: np.ndarray) -> None:
        self.kp = SymmetricGain(kp)
        self.kd = SymmetricGain(kd)

    def allocate(self, n: int) -> None:
        """No per-env state."""

    def reset(self, mask: np.ndarray) -> None:
        """No per-env state."""

    def torque(self, sig: TrackingSignals, theta: np.ndarray | None = None) -> np.ndarray:
        return pd_torque(sig.e1, sig.e2, self.kp, self.kd)

    def adapt(self, sig: TrackingSignals, mask: np.ndarray | None = None) -> None:
        """Nothing adapts."""

    def theta_in_loop(self) -> None:
        return None


class ComputedTorqueLaw(PDLaw):
    """Computed torque with a known ``theta (8,)`` (SI) and outer gains ``kp`` [1/s²], ``kd``
    [1/s] ``(3, 3)``; see :func:`computed_torque`."""

    def __init__(self, theta: np.ndarray, kp: np.ndarray = CT_KP, kd: np.ndarray = CT_KD) -> None:
        super().__init__(kp, kd)
        self.theta = np.array(theta, dtype=np.float64)
        self.theta.setflags(write=False)
        self._n = 0

    def allocate(self, n: int) -> None:
        self._n = n

    def torque(self, sig: TrackingSignals, theta: np.ndarray | None = None) -> np.ndarray:
        return computed_torque(sig, self.theta, self.kp, self.kd)

    def theta_in_loop(self) -> np.ndarray:
        """The given θ for every env, ``(n, 8)``."""
        return np.broadcast_to(self.theta, (self._n, self.theta.size))
