"""The oscillation band's cut-off against the spectrum of the paper's reference itself."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac.envs.reference import FilteredSquareWave
from phantom_mmac.evaluate.oscillation import OSCILLATION_CUTOFF, reference_share_above


def _sampled_share_above(cutoff: float) -> tuple[float, float]:
    """The share of q_des's and dq_des's RMS above ``cutoff`` [Hz] from an FFT of the paper's
    reference over 32 whole periods after the first (its start from rest has decayed)."""
    reference, dt, periods = FilteredSquareWave(), 1e-3, 32
    t = 8.0 + np.arange(int(round(periods * 8.0 / dt))) * dt
    q, dq, _ = reference(t)
    shares = []
    for x in (q[:, 2], dq[:, 2]):
        power = np.abs(np.fft.rfft(x - x.mean())) ** 2
        f = np.fft.rfftfreq(len(x), dt)
        shares.append(float(np.sqrt(power[f > cutoff].sum() / power.sum())))
    return shares[0], shares[1]


@pytest.mark.parametrize("cutoff", [1.0, OSCILLATION_CUTOFF])
def test_reference_share_above_matches_an_fft_of_the_reference(cutoff):
    np.testing.assert_allclose(reference_share_above(cutoff), _sampled_share_above(cutoff), 0.02)


def test_the_cutoff_leaves_the_reference_below_it():
    position, velocity = reference_share_above(OSCILLATION_CUTOFF)
    assert position < 0.0025 and velocity < 0.045  # the numbers the docs quote: 0.22 %, 4.1 %


def test_high_pass_of_a_batch_is_each_series_filtered_alone_bit_for_bit():
    """Episodes that ran to the end, one that diverged (its valid samples end), one whose error
    turns NaN on one joint, one too short for the filter: each (episode, joint) equals
    ``sosfiltfilt`` of its own kept samples, computed here one series at a time, and the batch
    equals every episode filtered alone."""
    from scipy import signal

    from phantom_mmac.evaluate.oscillation import FILTER_ORDER, high_pass

    dt, n, steps = 0.005, 7, 900
    rng = np.random.default_rng(3)
    x = rng.standard_normal((n, steps, 3)) * 0.01
    valid = np.ones((n, steps), dtype=bool)
    valid[2, 500:] = False  # diverged at step 500
    x[4, 640:, 1] = np.nan  # a non-finite error on joint 1 from step 640
    valid[5, 10:] = False  # too few samples for the edge padding (15 for order 4)
    out = high_pass(x, valid, dt)
    sos = signal.butter(FILTER_ORDER, OSCILLATION_CUTOFF, btype="highpass", fs=1 / dt, output="sos")
    expected = np.full_like(x, np.nan)
    for i in range(n):
        for j in range(3):
            kept = np.flatnonzero(valid[i] & np.isfinite(x[i, :, j]))
            if len(kept) > 15:  # sosfiltfilt's edge padding, 3 (2 sections + 1)
                expected[i, kept, j] = signal.sosfiltfilt(sos, x[i, kept, j])
    np.testing.assert_array_equal(out, expected)
    assert np.isnan(out[5]).all() and np.isnan(out[2, 500:]).all()
    assert np.isnan(out[4, 640:, 1]).all()
    assert np.isfinite(out[4, :, 0]).all()
    alone = np.concatenate([high_pass(x[i : i + 1], valid[i : i + 1], dt) for i in range(n)])
    np.testing.assert_array_equal(out, alone)
