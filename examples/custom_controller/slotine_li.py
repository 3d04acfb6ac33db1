"""Slotine–Li adaptive control of the PHANToM, written against phantom_mmac's public contract
only (docs/policy_contract.md): none of the package's controllers is this law.

With e1 = q − q_d, e2 = q̇ − q̇_d (q̇ a backward difference of the encoder angles), the
reference velocity q̇_r = q̇_d − Λ e1 and the sliding variable s = q̇ − q̇_r = e2 + Λ e1:

    τ = Y(q, q̇, q̇_r, q̈_r) θ̂ − K_D s,      q̈_r = q̈_d − Λ e2
    θ̂' = −Γ Y(q, q̇, q̇_r, q̈_r)ᵀ s

where Y θ = M(q) q̈_r + C(q, q̇) q̇_r + G(q) is the package's public regressor
(``phantom_mmac.envs.dynamics.regressor``, docs/model.md §5.2). With
V = ½ sᵀ M s + ½ θ̃ᵀ Γ⁻¹ θ̃, the skew-symmetry of Ṁ − 2C gives V̇ = −sᵀ K_D s ≤ 0 (Slotine and
Li 1987). Unlike CAC, the regressor is evaluated on the measured velocity and the reference
acceleration, and the feedback is on s alone.

In discrete time at the control period dt, per env: θ̂_{k+1} = clip(θ̂_k − dt Γ Y_kᵀ s_k,
−bound, bound) (a box projection keeps θ̂ bounded whatever the noise). Defaults: K_D and Λ
so that K_D Λ is the paper's K_P (the same linear feedback as its CAC), Γ the paper's, θ̂(0)
= 0 (no model knowledge), the bound the paper's parameter grid.

Units (SI): τ [N·m], K_D [N·m·s/rad], Λ [1/s], θ as in ``phantom_mmac.envs.dynamics``
(kg·m², N·m), Γ in θ-units² per J.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from phantom_mmac.envs.dynamics import N_THETA, regressor
from phantom_mmac.envs.observation import OBS_DIM, split_observation
from phantom_mmac.policies import presets

KD = np.diag(presets.KD).copy()  # N·m·s/rad: the paper's K_D
LAMBDA = np.diag(presets.KP) / KD  # 1/s: K_D Λ = the paper's K_P (1.5 on every joint)
GAMMA = float(presets.GAMMA_STATE_FEEDBACK[0, 0])  # θ-units²/J: the paper's Γ = 0.5 I


class SlotineLi:
    """Slotine–Li adaptive control (an example plug-in; examples/custom_controller).

    A policy with SB3's ``predict``; the law is in the module docstring. Stateful: per env θ̂
    ``(8,)`` and the previous encoder angles. The class is a zero-argument factory:
    ``--policy slotine_li:SlotineLi``."""

    stateful = True

    def __init__(
        self,
        kd: Sequence[float] = tuple(KD),
        lam: Sequence[float] = tuple(LAMBDA),
        gamma: float = GAMMA,
        theta0: Sequence[float] | None = None,
        theta_bound: Sequence[float] = tuple(presets.THETA_BOUND),
        dt: float = presets.CONTROL_PERIOD,
    ) -> None:
        """``kd (3,)`` [N·m·s/rad] and ``lam (3,)`` [1/s] per joint, ``gamma`` > 0 (Γ = gamma
        I), ``theta0 (8,)`` θ̂ at each episode start (default 0), ``theta_bound (8,)`` the
        projection's half-widths, ``dt`` [s] the env's control period."""
        self.kd = _positive("kd", kd, 3)
        self.lam = _positive("lam", lam, 3)
        self.gamma = float(_positive("gamma", [gamma], 1)[0])
        self.theta0 = np.zeros(N_THETA) if theta0 is None else np.asarray(theta0, float)
        self.theta_bound = _positive("theta_bound", theta_bound, N_THETA)
        self.dt = float(_positive("dt", [dt], 1)[0])
        if self.theta0.shape != (N_THETA,) or np.any(np.abs(self.theta0) > self.theta_bound):
            raise ValueError(f"theta0 must be {N_THETA} numbers within theta_bound")
        self.theta_hat: np.ndarray | None = None  # (n, 8): θ̂ of every env
        self._q_prev: np.ndarray | None = None  # (n, 3): last encoder angles [rad]

    def predict(
        self,
        obs: np.ndarray,
        state: object = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, object]:
        """Torques ``(n, 3)`` [N·m] for ``obs (n, 12)`` (or ``(3,)`` for ``(12,)``); envs where
        ``episode_start`` is true start over (θ̂ = theta0, velocity q̇_d on that step).
        ``state`` is returned as given: the state is kept here."""
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs.reshape(-1, OBS_DIM)
        n = batch.shape[0]
        start = np.ones(n, bool) if episode_start is None else np.asarray(episode_start, bool)
        if self.theta_hat is None or self.theta_hat.shape[0] != n:  # a new batch: all start
            self.theta_hat = np.empty((n, N_THETA))
            self._q_prev = np.empty((n, 3))
            start = np.ones(n, bool)
        start = np.broadcast_to(start.reshape(-1), (n,))
        q, q_des, dq_des, ddq_des = split_observation(batch)
        self.theta_hat[start] = self.theta0
        dq = (q - self._q_prev) / self.dt
        dq[start] = dq_des[start]  # no previous sample yet
        e1, e2 = q - q_des, dq - dq_des
        dq_r = dq_des - self.lam * e1
        ddq_r = ddq_des - self.lam * e2
        s = e2 + self.lam * e1
        y = regressor(q, dq, dq_r, ddq_r)  # (n, 3, 8)
        tau = np.einsum("nij,nj->ni", y, self.theta_hat) - self.kd * s
        step = self.dt * self.gamma * np.einsum("nij,ni->nj", y, s)
        np.clip(self.theta_hat - step, -self.theta_bound, self.theta_bound, out=self.theta_hat)
        self._q_prev[:] = q
        return (tau[0] if single else tau), state


def _positive(name: str, value: Sequence[float], size: int) -> np.ndarray:
    """``value`` as ``size`` finite numbers > 0; ValueError naming ``name`` otherwise."""
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be {size} finite numbers > 0, got {value!r}")
    return arr
