"""phantom_mmac._validate, and that every argument checked with it follows its one rule:
NumPy and Python numbers are numbers, booleans and strings are not."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac._validate import integer, real_array, real_scalar
from phantom_mmac.policies import make_policy, presets
from phantom_mmac.policies.observer import HighGainObserver
from phantom_mmac.train.residual import ResidualTask
from phantom_mmac.train.switching import SwitchingTask
from phantom_mmac.train.task import TrackingTask


@pytest.mark.parametrize("value", [0.5, 2, np.float32(0.5), np.int64(2), np.array(0.5)])
def test_real_scalar_takes_python_and_numpy_numbers(value):
    assert real_scalar("x", value, positive=True) == float(value)
    assert type(real_scalar("x", value)) is float


@pytest.mark.parametrize(
    "value", [True, np.bool_(False), "1", None, [1.0], np.array([1.0]), np.nan, np.inf, 1j]
)
def test_real_scalar_refuses_flags_strings_arrays_and_non_finite(value):
    with pytest.raises(ValueError, match=r"^x must be a (finite )?real number, got "):
        real_scalar("x", value)


def test_real_scalar_bounds_name_the_range():
    assert real_scalar("x", 0, nonneg=True) == 0.0
    with pytest.raises(ValueError, match="x must be a finite real number >= 0, got -1e-12"):
        real_scalar("x", -1e-12, nonneg=True)
    with pytest.raises(ValueError, match="x must be a finite real number > 0, got 0"):
        real_scalar("x", 0, positive=True)


def test_real_array_shapes_and_sign():
    np.testing.assert_array_equal(real_array("v", [1, 2, 3], [(3,)]), [1.0, 2.0, 3.0])
    assert real_array("v", np.float32(2), [(), (3,)], positive=True).dtype == np.float64
    for bad in ([1, 2], [True, True, True], [1, 0, 1], [1, np.nan, 1], "abc"):
        with pytest.raises(ValueError, match=r"v must be finite real numbers > 0 of shape "):
            real_array("v", bad, [(), (3,)], positive=True)


def test_integer_range():
    assert integer("n", np.int32(3)) == 3 and type(integer("n", np.int32(3))) is int
    assert integer("k", 4, 1, 4) == 4
    for bad in (True, 0, 2.0, "2", np.float64(2)):
        with pytest.raises(ValueError, match="n must be an integer >= 1, got "):
            integer("n", bad)
    with pytest.raises(ValueError, match=r"k must be an integer in \[1, 4\], got 5"):
        integer("k", 5, 1, 4)


@pytest.mark.parametrize(
    "build",
    [
        lambda v: make_policy("cac", dt=v),
        lambda v: make_policy("cac", lambda0=v),
        lambda v: make_policy("cac_ofb", epsilon=v),
        lambda v: make_policy("mm_instant", dwell=v),
        lambda v: make_policy("mm_instant", grid_count=v),
        lambda v: make_policy("cac_ofb", h1=v),
        lambda v: HighGainObserver(0.005, epsilon=v),
        lambda v: presets.paper_grid().k_nearest(np.zeros(8), np.ones(8), v),
        lambda v: TrackingTask(v),
        lambda v: ResidualTask(1, residual_weight=v, duration=0.01),
        lambda v: ResidualTask(1, residual_bound=v, duration=0.01),
        lambda v: SwitchingTask(1, decision_steps=v, duration=0.01),
        lambda v: SwitchingTask(1, n_candidates=v, duration=0.01),
    ],
)
def test_no_argument_takes_a_boolean_for_a_number(build):
    """``True`` would be 1 to Python; every numeric argument refuses it with a ValueError."""
    with pytest.raises(ValueError, match=r"must be (an integer|a real number|finite real)"):
        build(True)
