"""Per-episode metrics computed from recorded traces (the privileged truth, never the encoder).

A trace batch holds ``n`` episodes of ``T`` control steps, sampled after each step:

| key | shape | unit | meaning |
|---|---|---|---|
| ``t`` | (T,) | s | time after each step |
| ``error`` | (n, T, 3) | rad | true tracking error q − q_d |
| ``q`` | (n, T, 3) | rad | true joint angles |
| ``tau`` | (n, T, 3) | N·m | applied (saturated) torque during the step |
| ``theta`` | (n, T, 8) | SI | plant θ during the step |
| ``theta_hat`` | (n, T, 8) | SI | the policy's θ̂ (NaN if it has none) |
| ``switch_count`` | (n, T) | – | cumulative switches of the supervisor |
| ``theta_ls_since`` | (n,) | s | when Alg. 2's θ_LS was first available (optional; NaN: never) |
| ``valid`` | (n, T) | – | the sample is real: the step ran before any divergence |
| ``diverged`` | (n,) | – | the episode ended by divergence (optional; else ``~valid[:, -1]``) |
| ``tau_max`` | (3,) | N·m | torque limits of the env |

Samples after a divergence are invalid and excluded from every sum and peak.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from phantom_mmac.envs.dynamics import gravity

SATURATION_TOLERANCE = 1e-9  # N·m: |τ| this close to the limit counts as saturated

#: name -> (per joint?, unit, description); the documented metric set of summary.json
METRICS: dict[str, tuple[bool, str, str]] = {
    "rms_error": (True, "rad", "RMS tracking error over the whole episode"),
    "peak_error": (True, "rad", "peak |tracking error| over the whole episode"),
    "rms_error_transient": (True, "rad", "RMS tracking error over the first reference period"),
    "peak_error_transient": (True, "rad", "peak |tracking error| over the first reference period"),
    "rms_error_norm": (False, "rad", "RMS of the error norm ||e|| over the episode"),
    "rms_error_norm_transient": (False, "rad", "RMS of ||e|| over the first reference period"),
    "rms_error_norm_last_period": (False, "rad", "RMS of ||e|| over the last reference period"),
    "effort": (False, "N^2 m^2 s", "control effort integral of ||tau||^2 dt"),
    "effort_beyond_gravity": (False, "N^2 m^2 s", "integral of ||tau - G(q)||^2 dt (true G)"),
    "peak_torque": (True, "N m", "peak |tau|"),
    "torque_variation": (True, "N m / s", "total variation of tau per second (chattering)"),
    "saturation_fraction": (True, "1", "fraction of time |tau| is at its limit"),
    "switch_count": (False, "1", "number of supervisor switches"),
    "mean_dwell": (False, "s", "mean time between switches (NaN with fewer than 2)"),
    "theta_ls_since": (False, "s", "first time Alg. 2's theta_LS was used (NaN: never)"),
    "final_theta_error": (False, "SI", "||theta_hat - theta|| at the end (NaN if no estimate)"),
    "diverged": (False, "1", "1 if the episode ended by divergence"),
    "diverged_time": (False, "s", "time of divergence (NaN if none)"),
}


def _masked(x: np.ndarray, valid: np.ndarray) -> np.ma.MaskedArray:
    mask = ~valid
    if x.ndim == 3:
        mask = np.broadcast_to(mask[..., None], x.shape)
    return np.ma.masked_array(x, mask=mask)


def _rms(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    out = np.sqrt(np.ma.mean(_masked(x, valid) ** 2, axis=1))
    return np.ma.filled(out.astype(float), np.nan)


def _peak(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    return np.ma.filled(np.ma.max(np.abs(_masked(x, valid)), axis=1).astype(float), np.nan)


def episode_metrics(traces: dict[str, np.ndarray], period: float | None) -> dict[str, np.ndarray]:
    """Every metric of :data:`METRICS` for each of the n episodes.

    ``period`` [s] is the reference period (the transient window is the first one; the last
    window is the last one); ``None`` uses the whole episode for both. Returns arrays of shape
    ``(n, 3)`` for per-joint metrics and ``(n,)`` otherwise."""
    t = np.asarray(traces["t"], dtype=float)
    dt = float(t[1] - t[0]) if len(t) > 1 else float(t[0])
    error, tau, valid = traces["error"], traces["tau"], traces["valid"].astype(bool)
    n = error.shape[0]
    window = t <= (period if period else t[-1]) + 1e-12
    last = t > (t[-1] - period) + 1e-12 if period else np.ones_like(window)
    enorm = np.linalg.norm(error, axis=-1)
    out: dict[str, np.ndarray] = {
        "rms_error": _rms(error, valid),
        "peak_error": _peak(error, valid),
        "rms_error_transient": _rms(error[:, window], valid[:, window]),
        "peak_error_transient": _peak(error[:, window], valid[:, window]),
        "rms_error_norm": _rms(enorm, valid),
        "rms_error_norm_transient": _rms(enorm[:, window], valid[:, window]),
        "rms_error_norm_last_period": _rms(enorm[:, last], valid[:, last]),
    }
    # np.where, not a product with the mask: excluded samples may hold NaN
    out["effort"] = np.sum(np.where(valid, np.sum(tau**2, axis=-1), 0.0), axis=1) * dt
    beyond = np.sum((tau - gravity(traces["q"], traces["theta"])) ** 2, axis=-1)
    out["effort_beyond_gravity"] = np.sum(np.where(valid, beyond, 0.0), axis=1) * dt
    out["peak_torque"] = _peak(tau, valid)
    steps_valid = np.maximum(valid.sum(axis=1), 1)
    both = (valid[:, 1:] & valid[:, :-1])[..., None]
    jumps = np.where(both, np.abs(np.diff(tau, axis=1)), 0.0)
    out["torque_variation"] = jumps.sum(axis=1) / (steps_valid[:, None] * dt)
    at_limit = np.abs(tau) >= np.asarray(traces["tau_max"]) - SATURATION_TOLERANCE
    out["saturation_fraction"] = (at_limit & valid[..., None]).sum(axis=1) / steps_valid[:, None]
    switches = np.asarray(traces["switch_count"])
    count = np.where(valid, switches, 0).max(axis=1) if switches.size else np.zeros(n)
    out["switch_count"] = count.astype(float)
    out["mean_dwell"] = _mean_dwell(switches, valid, t)
    out["theta_ls_since"] = np.asarray(traces.get("theta_ls_since", np.full(n, np.nan)), float)
    out["final_theta_error"] = _final_theta_error(traces["theta_hat"], traces["theta"], valid)
    diverged = np.asarray(traces["diverged"], bool) if "diverged" in traces else ~valid[:, -1]
    out["diverged"] = diverged.astype(float)
    # the step on which the env terminated is the last valid sample (its state is real)
    last_valid = np.maximum(valid.sum(axis=1) - 1, 0)
    out["diverged_time"] = np.where(diverged, t[last_valid], np.nan)
    return out


def _mean_dwell(switches: np.ndarray, valid: np.ndarray, t: np.ndarray) -> np.ndarray:
    dwell = np.full(switches.shape[0], np.nan)
    for i in range(switches.shape[0]):
        s = switches[i][valid[i]]
        times = t[: len(s)][np.flatnonzero(np.diff(s, prepend=0) > 0)]
        if len(times) >= 2:
            dwell[i] = float(np.mean(np.diff(times)))
    return dwell


def _final_theta_error(theta_hat: np.ndarray, theta: np.ndarray, valid: np.ndarray) -> np.ndarray:
    last = np.maximum(valid.sum(axis=1) - 1, 0)
    rows = np.arange(theta.shape[0])
    return np.linalg.norm(theta_hat[rows, last] - theta[rows, last], axis=-1)


def aggregate(values: np.ndarray) -> dict[str, Any]:
    """Summary over episodes: mean, std, min, max (NaN-aware) and the per-episode values.

    ``values`` is ``(n,)`` or ``(n, 3)``; per-joint statistics are lists of 3."""
    values = np.asarray(values, dtype=float)

    def stat(fn):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN
            return _plain(fn(np.where(np.isfinite(values), values, np.nan), axis=0))

    return {
        "mean": stat(np.nanmean),
        "std": stat(np.nanstd),
        "min": stat(np.nanmin),
        "max": stat(np.nanmax),
        "per_episode": _plain(values),
    }


def _plain(x: np.ndarray) -> Any:
    """JSON-friendly: floats with NaN as None."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0:
        return None if not np.isfinite(arr) else float(arr)
    return [_plain(a) for a in arr]
