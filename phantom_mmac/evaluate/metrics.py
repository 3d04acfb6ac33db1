"""Per-episode metrics computed from recorded traces (the privileged truth, never the encoder).

A trace batch holds ``n`` episodes of ``T`` control steps, sampled after each step:

| key | shape | unit | meaning |
|---|---|---|---|
| ``t`` | (T,) | s | time after each step |
| ``error`` | (n, T, 3) | rad | true tracking error q − q_des |
| ``q`` | (n, T, 3) | rad | true joint angles |
| ``q_start`` | (n, 3) | rad | true joint angles at the reset, before the first step |
| ``tau`` | (n, T, 3) | N·m | applied (saturated) torque during the step |
| ``theta`` | (n, T, 8) | SI | plant θ during the step |
| ``theta_hat`` | (n, T, 8) | SI | the policy's θ̂ (NaN if it has none) |
| ``switch_count`` | (n, T) | – | cumulative switches of the supervisor |
| ``theta_ls_since`` | (n,) | s | when Alg. 2's θ_LS was first available (optional; NaN: never) |
| ``gamma`` | (8, 8) | SI | the policy's adaptation gain Γ (optional; NaN: no adaptive law) |
| ``valid`` | (n, T) | – | the sample is real: the step ran before any divergence |
| ``diverged`` | (n,) | – | the episode ended by divergence (optional; else ``~valid[:, -1]``) |
| ``tau_max`` | (3,) | N·m | torque limits of the env |

Samples after a divergence are invalid and excluded from every sum and peak.

The parameter error is measured as the adaptive part of the paper's Lyapunov function,
½ θ̃ᵀ Γ⁻¹ θ̃ [J] with θ̃ = θ̂ − θ and the policy's own Γ. A scenario may name an event time
(a payload or friction step); the ``*_after_event`` metrics cover the ``EVENT_WINDOW`` after it.

Energies are those of the PHANToM's motors, Maxon RE 25 (order no. 118743), behind the cable
ratios η = 13.3 / 11.2 / 11.2: a joint torque τ is the motor torque τ/η, drawn from the current
i = τ / (η k_t) (the amplifier commands current). The copper loss is ∫ R i² dt. The mechanical
work is the work the torques do on the arm where it is positive, Σ_j ∫ max(τ_j q̇_j, 0) dt:
what a drive that does not recover braking energy (a linear or non-regenerative amplifier)
must supply besides its losses. The signed work ∫ τ·q̇ dt would credit braking against
driving, and over a periodic motion it is nearly only the friction's dissipation. With τ held
over each step both are exact sums over the steps: R (τ/(η k_t))² dt, and max(τ_j Δq_j, 0)
with Δq the step's displacement.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from phantom_mmac.envs.dynamics import NOMINAL_PARAMETERS, gravity
from phantom_mmac.evaluate import oscillation, reductions

SATURATION_TOLERANCE = 1e-9  # N·m: |τ| this close to the limit counts as saturated
# θ̂ has converged once ½θ̃ᵀΓ⁻¹θ̃ is below this share of its value after the first step
CONVERGENCE_FRACTION = 0.1
GRAVITY_PARAMETERS = (6, 7)  # θ7, θ8: the gravity terms (99 % of ½θᵀΓ⁻¹θ on the nominal plant)
# s after an event: half the reference period, i.e. up to the next edge of the square wave
EVENT_WINDOW = 4.0
# Maxon RE 25, order no. 118743, data sheet (docs/model.md, S1c)
MOTOR_TORQUE_CONSTANT = 23.4e-3  # N·m/A
MOTOR_RESISTANCE = 2.18  # Ω, terminal resistance
CABLE_RATIOS = np.asarray(NOMINAL_PARAMETERS.gear_ratios, dtype=float)  # joint / motor torque
#: W/(N·m)²: copper loss per squared joint torque, R / (η k_t)² per joint
COPPER_LOSS_PER_TORQUE2 = MOTOR_RESISTANCE / (CABLE_RATIOS * MOTOR_TORQUE_CONSTANT) ** 2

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
    "effort_transient": (False, "N^2 m^2 s", "integral of ||tau||^2 dt over the first period"),
    "effort_beyond_gravity_transient": (
        False,
        "N^2 m^2 s",
        "integral of ||tau - G(q)||^2 dt over the first reference period",
    ),
    "energy_copper_loss": (
        False,
        "J",
        "the motors' copper loss, integral of R (tau / (eta k_t))^2 dt summed over the joints",
    ),
    "mechanical_work": (
        False,
        "J",
        "positive mechanical work of the joint torques, sum over joints of the integral of "
        "max(tau_j dq_j/dt, 0) dt",
    ),
    "energy_copper_loss_transient": (False, "J", "the copper loss over the first period"),
    "mechanical_work_transient": (
        False,
        "J",
        "the positive mechanical work over the first reference period",
    ),
    "joint_oscillation": (
        True,
        "rad",
        f"RMS of the tracking error above {oscillation.OSCILLATION_CUTOFF:g} Hz (zero-phase "
        "high-pass; the reference's band is below)",
    ),
    "error_reversals": (True, "1 / s", "sign changes of de/dt per second"),
    "peak_torque": (True, "N m", "peak |tau|"),
    "torque_variation": (True, "N m / s", "total variation of tau per second (chattering)"),
    "saturation_fraction": (True, "1", "fraction of time |tau| is at its limit"),
    "switch_count": (False, "1", "number of supervisor switches"),
    "mean_dwell": (False, "s", "mean time between switches (NaN with fewer than 2)"),
    "theta_ls_since": (False, "s", "first time Alg. 2's theta_LS was used (NaN: never)"),
    "final_theta_error": (False, "SI", "||theta_hat - theta|| at the end (NaN if no estimate)"),
    "theta_convergence_time": (
        False,
        "s",
        f"first time 1/2 ||theta_hat - theta||^2_(Gamma^-1) is below {CONVERGENCE_FRACTION:g} "
        "of its value after the first step; the episode's end if never (see theta_converged); "
        "NaN: no adaptive law",
    ),
    "theta_converged": (False, "1", "1 if theta_convergence_time was reached in the episode"),
    "gravity_convergence_time": (
        False,
        "s",
        "the same for the gravity parameters theta7, theta8 alone",
    ),
    "gravity_converged": (False, "1", "1 if gravity_convergence_time was reached"),
    "rms_error_after_event": (
        True,
        "rad",
        f"RMS tracking error over the {EVENT_WINDOW:g} s after the scenario's event (NaN: none)",
    ),
    "rms_error_norm_after_event": (False, "rad", "RMS of ||e|| over the window after the event"),
    "effort_after_event": (False, "N^2 m^2 s", "integral of ||tau||^2 dt over that window"),
    "theta_error_after_event": (
        False,
        "J",
        "mean of 1/2 ||theta_hat - theta||^2_(Gamma^-1) over that window (NaN: no adaptive law)",
    ),
    "diverged": (False, "1", "1 if the episode ended by divergence"),
    "diverged_time": (False, "s", "time of divergence (NaN if none)"),
}


def _samples(x: np.ndarray, window: np.ndarray) -> np.ndarray:
    """The samples ``x[:, window]`` of every episode, in C order: numpy lays a boolean-mask
    selection out column-major and then sums a row in another order than for one episode alone,
    which made an episode's metrics depend on its batch at the last bit."""
    return np.ascontiguousarray(x[:, window])


def _span(window: np.ndarray) -> slice:
    """The steps of a window mask as a slice (the windows are intervals of the increasing t)."""
    steps = np.flatnonzero(window)
    return slice(int(steps[0]), int(steps[-1]) + 1) if len(steps) else slice(0, 0)


def episode_metrics(
    traces: dict[str, np.ndarray], period: float | None, event_time: float | None = None
) -> dict[str, np.ndarray]:
    """Every metric of :data:`METRICS` for each of the n episodes.

    ``period`` [s] is the reference period (the transient window is the first one; the last
    window is the last one); ``None`` uses the whole episode for both. ``event_time`` [s]: the
    scenario's sudden change (the ``*_after_event`` metrics are NaN without one). Returns arrays
    of shape ``(n, 3)`` for per-joint metrics and ``(n,)`` otherwise."""
    t = np.asarray(traces["t"], dtype=float)
    dt = float(t[1] - t[0]) if len(t) > 1 else float(t[0])
    error, tau, valid = traces["error"], traces["tau"], traces["valid"].astype(bool)
    n = error.shape[0]
    window = t <= (period if period else t[-1]) + 1e-12
    last_window = t > (t[-1] - period) + 1e-12 if period else np.ones_like(window)
    enorm = reductions.norms(error)
    whole, first, last = slice(None), _span(window), _span(last_window)
    out: dict[str, np.ndarray] = {
        "rms_error": reductions.rms(error, valid, whole),
        "peak_error": reductions.peak(error, valid, whole),
        "rms_error_transient": reductions.rms(error, valid, first),
        "peak_error_transient": reductions.peak(error, valid, first),
        "rms_error_norm": reductions.rms(enorm, valid, whole),
        "rms_error_norm_transient": reductions.rms(enorm, valid, first),
        "rms_error_norm_last_period": reductions.rms(enorm, valid, last),
    }
    limit = np.asarray(traces["tau_max"]) - SATURATION_TOLERANCE
    gravity_torque = gravity(traces["q"], traces["theta"])
    effort, beyond, jumps, at_limit = reductions.torque_sums(tau, gravity_torque, valid, limit)
    out["effort"] = effort * dt
    out["effort_beyond_gravity"] = beyond * dt
    out.update(_energies(traces, gravity_torque, valid, dt, first))
    out["peak_torque"] = reductions.peak(tau, valid, whole)
    steps_valid = np.maximum(valid.sum(axis=1), 1)
    out["torque_variation"] = jumps / (steps_valid[:, None] * dt)
    out["saturation_fraction"] = at_limit / steps_valid[:, None]
    wiggle = oscillation.high_pass(error, valid, dt)
    out["joint_oscillation"] = reductions.rms(wiggle, valid, whole)  # NaN samples left out
    out["error_reversals"] = reductions.reversals(error, valid) / (steps_valid[:, None] * dt)
    switches = np.asarray(traces["switch_count"])
    count = np.where(valid, switches, 0).max(axis=1) if switches.size else np.zeros(n)
    out["switch_count"] = count.astype(float)
    out["mean_dwell"] = _mean_dwell(switches, valid, t)
    out["theta_ls_since"] = np.asarray(traces.get("theta_ls_since", np.full(n, np.nan)), float)
    out["final_theta_error"] = _final_theta_error(traces["theta_hat"], traces["theta"], valid)
    gamma = np.asarray(traces.get("gamma", np.full((8, 8), np.nan)), dtype=float)
    energy = parameter_energy(traces["theta_hat"], traces["theta"], gamma)
    gravity_energy = parameter_energy(
        traces["theta_hat"], traces["theta"], gamma, GRAVITY_PARAMETERS
    )
    out["theta_convergence_time"], out["theta_converged"] = convergence_time(energy, valid, t)
    out["gravity_convergence_time"], out["gravity_converged"] = convergence_time(
        gravity_energy, valid, t
    )
    out.update(_after_event(error, enorm, tau, energy, valid, t, dt, event_time))
    diverged = np.asarray(traces["diverged"], bool) if "diverged" in traces else ~valid[:, -1]
    out["diverged"] = diverged.astype(float)
    # the step on which the env terminated is the last valid sample (its state is real)
    last_valid = np.maximum(valid.sum(axis=1) - 1, 0)
    out["diverged_time"] = np.where(diverged, t[last_valid], np.nan)
    return out


def _energies(
    traces: dict[str, np.ndarray],
    gravity_torque: np.ndarray,
    valid: np.ndarray,
    dt: float,
    first: slice,
) -> dict[str, np.ndarray]:
    """The first period's efforts [N²·m²·s] and the energies [J] of the episode and of the
    first period (module docstring), with the true G(q) ``gravity_torque (n, T, 3)`` [N·m]."""
    tau, whole = traces["tau"], slice(None)
    zeros, ones = np.zeros_like(tau, dtype=float), np.ones(tau.shape[-1])
    return {
        "effort_transient": reductions.square_sums(tau, zeros, ones, valid, first) * dt,
        "effort_beyond_gravity_transient": reductions.square_sums(
            tau, gravity_torque, ones, valid, first
        )
        * dt,
        "energy_copper_loss": reductions.square_sums(
            tau, zeros, COPPER_LOSS_PER_TORQUE2, valid, whole
        )
        * dt,
        "mechanical_work": reductions.positive_work(
            tau, traces["q"], traces["q_start"], valid, whole
        ),
        "energy_copper_loss_transient": reductions.square_sums(
            tau, zeros, COPPER_LOSS_PER_TORQUE2, valid, first
        )
        * dt,
        "mechanical_work_transient": reductions.positive_work(
            tau, traces["q"], traces["q_start"], valid, first
        ),
    }


def parameter_energy(
    theta_hat: np.ndarray,
    theta: np.ndarray,
    gamma: np.ndarray,
    index: tuple[int, ...] | None = None,
) -> np.ndarray:
    """½ θ̃ᵀ Γ⁻¹ θ̃ [J] per sample, ``(n, T)``, θ̃ = θ̂ − θ from ``theta_hat``, ``theta``
    ``(n, T, 8)`` (SI) and Γ ``(8, 8)``; with ``index`` only those parameters count (the block of
    Γ⁻¹ on them). NaN where θ̂ or Γ is NaN (a policy without an adaptive law)."""
    if not np.isfinite(gamma).all():
        return np.full(np.shape(theta)[:2], np.nan)
    index = tuple(range(np.shape(theta)[-1])) if index is None else index
    return 0.5 * reductions.quadratic_forms(theta_hat, theta, np.linalg.inv(gamma), index)


def convergence_time(
    energy: np.ndarray, valid: np.ndarray, t: np.ndarray, fraction: float = CONVERGENCE_FRACTION
) -> tuple[np.ndarray, np.ndarray]:
    """Per episode ``(time [s], reached (0/1))``: the first time a valid sample of ``energy
    (n, T)`` is at or below ``fraction`` of its first sample (that of the first step). Never
    reached: the time of the last valid sample (censored, a lower bound) and 0. NaN and 0 where
    the energy is undefined (NaN: no adaptive law)."""
    time = np.full(energy.shape[0], np.nan)
    reached = np.zeros(energy.shape[0])
    for i in range(energy.shape[0]):
        e = energy[i][valid[i]]
        if len(e) == 0 or not np.isfinite(e[0]):
            continue
        below = np.flatnonzero(e <= fraction * e[0])  # NaN compares False: never counted
        reached[i] = float(len(below) > 0)
        time[i] = t[below[0]] if len(below) else t[len(e) - 1]
    return time, reached


def _after_event(error, enorm, tau, energy, valid, t, dt, event_time) -> dict[str, np.ndarray]:
    """The ``*_after_event`` metrics over (event_time, event_time + EVENT_WINDOW]."""
    n = error.shape[0]
    if event_time is None:
        window = np.zeros_like(t, dtype=bool)
    else:
        window = (t > event_time + 1e-12) & (t <= event_time + EVENT_WINDOW + 1e-12)
    if not window.any():
        nan = np.full(n, np.nan)
        keys = ("rms_error_norm_after_event", "effort_after_event", "theta_error_after_event")
        return {"rms_error_after_event": np.full((n, 3), np.nan), **{k: nan.copy() for k in keys}}
    ok, tau_window = _samples(valid, window), _samples(tau, window)
    # unmasked NaN energy (a policy without an adaptive law) gives a NaN mean, as it should
    mean_energy = np.ma.masked_array(_samples(energy, window), ~ok).mean(axis=1)
    span = _span(window)
    return {
        "rms_error_after_event": reductions.rms(error, valid, span),
        "rms_error_norm_after_event": reductions.rms(enorm, valid, span),
        "effort_after_event": np.sum(np.where(ok, np.sum(tau_window**2, -1), 0.0), 1) * dt,
        "theta_error_after_event": np.ma.filled(mean_energy.astype(float), np.nan),
    }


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
