"""Algorithm 1 — :class:`PreroutedSupervisor` (mm_prerouted, mm_prerouted_ofb).
"""

from __future__ import annotations

import numpy as np

from phantom_mmac.envs.dynamics import (
    NOMINAL_THETA,
    mass_matrix,
)
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import SymmetricGain, TrackingSignals
from phantom_mmac.policies.candidates import (
    CandidateList,
)
from phantom_mmac.policies.switching.switch_log import _SwitchLog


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
        # a writable copy: NOMINAL_THETA is read-only, another numba type for M̂'s kernel
        self.model_theta = np.array(model_theta, dtype=np.float64)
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

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        return {"active_candidate": self._log.active, "switch_count": self._log.count}

    def switch_times(self, i: int) -> list[float]:
        return self._log.times(i)
