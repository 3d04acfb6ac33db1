"""The paper's settings in SI: conversions, the candidate grid and its bounds."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac.policies import presets

# Physical θ (SI) of the simulated robot, from docs/model.md §4.5: the Cavusoglu values with
# reflected rotor inertia (its "+ rotor" column) plus a 50 g point mass at the forearm end
# (θ2, θ4 += m l1²; θ5 += m l2²; θ6 += m l1 l2; θ7 += g m l1; θ8 += g m l2; l1 = 0.215 m,
# l2 = 0.170 m, g = 9.81 m/s²). Written out, not imported, as an independent reference.
NOMINAL_THETA = np.array(
    [1.492e-3, 4.575e-3, -2.787e-4, 4.867e-3, 2.506e-3, 2.284e-3, 8.916e-2, 9.630e-3]
)


def test_gains_in_si() -> None:
    assert presets.LAMBDA0 == 2.0
    np.testing.assert_allclose(presets.KP, np.diag([0.75, 1.2, 1.2]), rtol=1e-15, atol=0)
    np.testing.assert_allclose(presets.KD, np.diag([0.5, 0.8, 0.8]), rtol=1e-15, atol=0)
    assert presets.KP[1, 1] == pytest.approx(1.2, rel=1e-15)
    np.testing.assert_allclose(presets.GAMMA_STATE_FEEDBACK, 0.5 * np.eye(8), rtol=1e-15, atol=0)
    np.testing.assert_allclose(presets.GAMMA_OUTPUT_FEEDBACK, 1e-3 * np.eye(8), rtol=1e-15, atol=0)
    for a in (presets.KP, presets.KD, presets.GAMMA_STATE_FEEDBACK, presets.THETA_BOUND):
        assert a.dtype == np.float64 and not a.flags.writeable


def test_unit_independent_settings() -> None:
    assert (presets.OBSERVER_H1, presets.OBSERVER_H2, presets.OBSERVER_EPSILON) == (15.0, 5.0, 0.05)
    assert presets.DWELL_STATE_FEEDBACK == 0.003
    assert presets.DWELL_OUTPUT_FEEDBACK == 0.005
    assert presets.K_F == 0.0
    assert presets.CONTROL_PERIOD == 0.005


def test_theta_bounds_in_si() -> None:
    expected = [0.070, 0.080, 0.060, 0.120, 0.020, 0.020, 0.320, 0.320]
    np.testing.assert_allclose(presets.THETA_BOUND, expected, rtol=1e-15, atol=0)


def test_paper_grid() -> None:
    grid = presets.paper_grid()
    assert grid.n_candidates == 11**8
    assert grid.counts == (11,) * 8
    np.testing.assert_array_equal(grid.lower, -presets.THETA_BOUND)
    np.testing.assert_array_equal(grid.upper, presets.THETA_BOUND)
    for v, bound in zip(grid.values, presets.THETA_BOUND, strict=True):
        np.testing.assert_array_equal(v, -v[::-1])
        assert v[5] == 0.0
        np.testing.assert_allclose(np.diff(v), bound / 5.0, rtol=1e-12)


def test_paper_grid_with_the_listed_steps() -> None:
    # count = 21 reproduces the values the paper lists: {−70, −63, …, 63, 70} for θ1, etc.
    grid = presets.paper_grid(21)
    np.testing.assert_allclose(grid.values[0][:2] / presets.GM2, [-70.0, -63.0], rtol=1e-12)
    np.testing.assert_allclose(grid.values[6][-2:] / presets.MNM, [288.0, 320.0], rtol=1e-12)


@pytest.mark.parametrize("count", [1, 0, 2.5, True])
def test_paper_grid_rejects_bad_count(count) -> None:
    with pytest.raises(ValueError, match="count"):
        presets.paper_grid(count)


def test_physical_theta_inside_every_bound() -> None:
    assert np.all(np.abs(NOMINAL_THETA) < presets.THETA_BOUND)
    grid = presets.paper_grid()
    assert np.all((grid.lower < NOMINAL_THETA) & (NOMINAL_THETA < grid.upper))
