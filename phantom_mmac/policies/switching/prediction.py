"""Algorithm 2's torque-prediction models: the rows (Y_data, τ_data) of its regression, one per step
(see :mod:`phantom_mmac.policies.switching` for the models and their bias).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT
from phantom_mmac.envs.dynamics import (
    _kinetic_gradient_from_trig,
    _regressor_from_trig,
    regressor_trig,
)
from phantom_mmac.policies.base import TrackingSignals

PREDICTION_MODELS = ("paper", "momentum")
# Defaults chosen by measurement on the nominal plant; the numbers are in docs/controllers.md.
DEFAULT_PREDICTION_MODEL = "momentum"  # a better θ_LS than "paper" at every time from 1 s on
DEFAULT_FILTER_BANDWIDTH = 20.0  # a [rad/s]: faster early estimates than 10, less bias than 40
_N_INERTIAL = 6  # θ1 … θ6: the inertial columns of every regressor (θ7, θ8: gravity)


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


# called, not inlined: one compilation serves every kernel that builds the rows
@nb.njit(**JIT)
def _momentum_rows_env(
    trig, dq, tau, fresh, bandwidth, keep, half_gain, mom, tau_filt, n, y_out, mg, yk, unit,
    zero, y_c,
):  # fmt: skip
    """Env n of :meth:`MomentumPrediction.rows`: advances the filter state ``mom[n] (4, 3, 8)``
    (p_prev, r_prev, f·p, f·r) and ``tau_filt[n] (3,)`` with ``tau (3,)`` (the torque held over
    the last period) and writes Y_f into ``y_out (3, 8)``; ``trig[n] (6,)``: the sines
    and cosines of the position estimate (``TrackingSignals.trig``); ``dq (3,)``: the velocity
    estimate; ``fresh``: the episode's first step (filters at rest). ``mg``, ``yk``, ``y_c`` (3, 8),
    ``unit``, ``zero`` (3,) are scratch."""
    for j in range(3):
        zero[j] = 0.0
    trig = (trig[n, 0], trig[n, 1], trig[n, 2], trig[n, 3], trig[n, 4], trig[n, 5])
    # One regressor gives M(q) q̇̂ (columns θ1–θ6) and G(q) (θ7, θ8).
    _regressor_from_trig(trig, zero, zero, dq, mg)
    _kinetic_gradient_from_trig(trig, dq, yk, unit, zero, y_c)  # C(q, q̇̂)ᵀ q̇̂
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


@nb.njit(**JIT)
def _momentum_rows_kernel(
    trig, dq, tau, has_prev, bandwidth, keep, half_gain, mom, tau_filt, y_out
):  # fmt: skip
    mg, yk, y_c, y_n = np.empty((3, 8)), np.empty((3, 8)), np.empty((3, 8)), np.empty((3, 8))
    dq_n, tau_n, unit, zero = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for n in range(dq.shape[0]):
        for j in range(3):
            dq_n[j], tau_n[j] = dq[n, j], tau[n, j]
        _momentum_rows_env(
            trig, dq_n, tau_n, not has_prev[n], bandwidth, keep, half_gain, mom, tau_filt, n,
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
            np.ascontiguousarray(sig.dq, dtype=np.float64),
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
