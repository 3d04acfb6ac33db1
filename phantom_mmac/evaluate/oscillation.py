"""Joint oscillation: the part of a trace above the reference's frequency band.

The paper's reference (section 3) is a square wave of period 8 s smoothed by the critically
damped filter ω_n² / (s + ω_n)², ω_n = 2 rad/s. Its spectrum is the square wave's odd
harmonics, 4A / (πk) at k / 8 Hz, times the filter's gain ω_n² / (ω_n² + ω²): above
``OSCILLATION_CUTOFF`` = 2 Hz (the 17th harmonic on) lies 0.22 % of the reference's RMS
(4.9·10⁻⁶ of its power) and 4.1 % of its velocity's RMS (:func:`reference_share_above`). A
tracking error there is not the reference's own motion, nor its smooth following: it is the
loop's oscillation, what the paper's Fig. 5 shows around the edges of the wave.

The band is taken out by a zero-phase Butterworth high-pass filter (``scipy.signal.butter``,
order ``FILTER_ORDER``, run forwards and backwards by ``sosfiltfilt``: no phase lag, so the
filtered trace lines up with the error it came from). Each episode and joint is filtered alone
over its valid, finite samples (divergence ends an episode's samples), so the result does not
depend on the batch.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

OSCILLATION_CUTOFF = 2.0  # Hz: the reference holds 0.22 % of its RMS above it (module docstring)
FILTER_ORDER = 4  # of the Butterworth design; forwards and backwards doubles it


def high_pass(
    x: np.ndarray, valid: np.ndarray, dt: float, cutoff: float = OSCILLATION_CUTOFF
) -> np.ndarray:
    """The part of ``x (n, T, J)`` above ``cutoff`` [Hz], sampled every ``dt`` [s]: per
    episode and joint, its valid samples up to the first one that is not finite, filtered
    zero-phase (module docstring); NaN elsewhere, and where the samples are too few for the
    filter's edge padding. Same unit and shape as ``x``.

    The series whose kept samples are the same steps (every episode that ran to the end) are
    filtered in one ``sosfiltfilt`` call along their time axis: scipy runs each row through the
    same loop, so every row's result is that of its own call, bit for bit (tested)."""
    sos = signal.butter(FILTER_ORDER, cutoff, btype="highpass", fs=1.0 / dt, output="sos")
    n, steps, joints = np.shape(x)
    series = np.moveaxis(np.asarray(x, dtype=float), 2, 1).reshape(n * joints, steps)
    out = np.full_like(series, np.nan)  # (n·J, T): series i·J + j is episode i's joint j
    shortest = 3 * (2 * len(sos) + 1) + 1  # sosfiltfilt's default edge padding, plus one
    groups: dict[bytes, tuple[np.ndarray, list[int]]] = {}
    for i in range(n):
        kept_steps = np.flatnonzero(valid[i])
        for j in range(joints):
            bad = np.flatnonzero(~np.isfinite(series[i * joints + j, kept_steps]))
            kept = kept_steps[: bad[0]] if len(bad) else kept_steps
            if len(kept) >= shortest:
                groups.setdefault(kept.tobytes(), (kept, []))[1].append(i * joints + j)
    for kept, members in groups.values():
        rows = np.array(members)[:, None]
        if len(kept) and kept[-1] == len(kept) - 1:  # the steps from the first on: a slice
            out[rows, : len(kept)] = signal.sosfiltfilt(sos, series[rows, : len(kept)])
        else:
            out[rows, kept] = signal.sosfiltfilt(sos, series[rows, kept])
    # C order, as the reductions it feeds are compiled for
    return np.ascontiguousarray(np.moveaxis(out.reshape(n, joints, steps), 1, 2))


def reference_share_above(
    cutoff: float, period: float = 8.0, omega_n: float = 2.0, harmonics: int = 100_000
) -> tuple[float, float]:
    """``(position, velocity)``: the share of the RMS of the filtered square wave of ``period``
    [s] and filter bandwidth ``omega_n`` [rad/s] (the paper's: 8 s, 2 rad/s), and of its
    velocity's RMS, above ``cutoff`` [Hz] — from its Fourier series over the first
    ``harmonics`` odd harmonics (the amplitude cancels)."""
    k = np.arange(1, 2 * harmonics, 2, dtype=float)
    omega = 2 * np.pi * k / period
    amplitude = omega_n**2 / (omega_n**2 + omega**2) / k
    above = k / period > cutoff
    power, velocity = amplitude**2, (amplitude * omega) ** 2
    return (
        float(np.sqrt(power[above].sum() / power.sum())),
        float(np.sqrt(velocity[above].sum() / velocity.sum())),
    )
