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
