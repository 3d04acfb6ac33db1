"""The plant's elementary functions (:mod:`phantom_mmac.envs.portable_math`) against exact
values (mpmath at 120 bits) and against NumPy, over the ranges the plant and the controllers
evaluate them, and the properties the plant relies on (odd/even symmetry, saturation, NaN)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import mpmath
import numba as nb
import numpy as np
import pytest

from phantom_mmac.envs import portable_math


@nb.njit(cache=False)
def _apply(x, sin_out, cos_out, tanh_out):
    """The three functions over ``x``, in a loop over lanes as the plant calls them."""
    for i in range(x.shape[0]):
        s, c = portable_math.sincos(x[i])
        sin_out[i], cos_out[i] = s, c
        tanh_out[i] = portable_math.tanh(x[i])


def _portable(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    _apply(x, *out)
    return out


def _ulps(got: np.ndarray, ref: np.ndarray) -> float:
    """Largest |got − ref| in units of the last place of ``ref``."""
    return float(np.max(np.abs(got - ref) / np.spacing(np.abs(ref))))


def _exact(func, x: np.ndarray) -> np.ndarray:
    """``func`` of every x, computed by mpmath at 120 bits and rounded to a double."""
    with mpmath.workprec(120):
        return np.array([float(func(mpmath.mpf(v))) for v in x.tolist()])


def _near_multiples_of_half_pi(count: int) -> np.ndarray:
    """Doubles next to k π/2, |k| ≤ count: where the reduction cancels most of x."""
    k = np.arange(-count, count + 1)
    return ((k * (math.pi / 2))[:, None] * (1.0 + np.array([-4, -1, 0, 1, 4]) * 2.0**-52)).ravel()


def test_sin_cos_within_one_ulp_of_the_exact_value():
    """fdlibm's reduction (π/2 to 151 bits) and kernels are < 1 ulp from the exact value on
    |x| ≤ 2²⁰ π/2; probed where the plant evaluates them (|q| ≤ 7 rad), far beyond, near the
    multiples of π/2, and near 0."""
    rng = np.random.default_rng(23001)
    x = np.concatenate([
        rng.uniform(-7.0, 7.0, 6_000),
        rng.uniform(-1.6e6, 1.6e6, 2_000),
        _near_multiples_of_half_pi(300),
        np.geomspace(1e-300, 1.0, 1_000),
    ])  # fmt: skip
    s, c, _ = _portable(x)
    assert _ulps(s, _exact(mpmath.sin, x)) <= 1.0
    assert _ulps(c, _exact(mpmath.cos, x)) <= 1.0


def test_sin_cos_within_two_ulp_of_numpy_on_a_dense_grid():
    """A million angles over the joints' range and beyond: NumPy's float64 sin and cos are
    within 1 ulp of the exact value, these too, so the two are within 2 ulp."""
    x = np.concatenate([np.linspace(-7.0, 7.0, 600_001), np.linspace(-1e4, 1e4, 400_001)])
    s, c, _ = _portable(x)
    assert _ulps(s, np.sin(x)) <= 2.0
    assert _ulps(c, np.cos(x)) <= 2.0


def test_tanh_within_two_ulp_of_the_exact_value():
    """The plant evaluates tanh(q̇ / coulomb_velocity) at any size; ≤ 2 ulp (module
    docstring: the −t/(t + 2) form near 0, 1 − 2e/(1 + e) above ln 3 / 2)."""
    rng = np.random.default_rng(23002)
    x = np.concatenate([
        rng.uniform(0.0, 1.0, 4_000),
        rng.uniform(1.0, 19.1, 2_000),
        np.geomspace(1e-300, 1.0, 1_000),
    ])  # fmt: skip
    x = np.concatenate([x, -x])
    assert _ulps(_portable(x)[2], _exact(mpmath.tanh, x)) <= 2.0
    dense = np.linspace(-25.0, 25.0, 500_001)
    assert _ulps(_portable(dense)[2], np.tanh(dense)) <= 3.0  # 2 ulp + NumPy's own ≤ 1


def test_special_points():
    x = np.array([0.0, -0.0, math.pi / 2, -math.pi / 2, math.pi, 5e-324, -5e-324, 1e-30])
    s, c, t = _portable(x)
    np.testing.assert_array_equal(s, np.sin(x))  # correctly rounded here
    np.testing.assert_array_equal(c, np.cos(x))
    np.testing.assert_array_equal(t[[0, 1, 5, 6, 7]], x[[0, 1, 5, 6, 7]])  # tanh x = x here
    assert math.copysign(1.0, s[1]) == -1.0 and math.copysign(1.0, t[1]) == -1.0  # −0 kept
    big = np.array([19.1, 20.0, 1e3, 1e308, math.inf])  # saturated: ±1, no hang
    np.testing.assert_array_equal(_portable(big)[2], np.ones(5))
    np.testing.assert_array_equal(_portable(-big)[2], -np.ones(5))
    # below 19.06 it does not saturate: tanh 19 = 1 − 6.3e-17, correctly rounded 1 − 2⁻⁵³
    assert _portable(np.array([19.0]))[2][0] == 1.0 - 2.0**-53
    s, c, t = _portable(np.array([math.nan, math.inf, -math.inf, 1e300, 1.7e6]))
    assert np.isnan(s).all() and np.isnan(c).all()  # beyond the reduction's range: NaN
    assert np.isnan(t[0]) and t[1] == 1.0 and t[2] == -1.0


def test_odd_and_even_to_the_bit():
    """sin(−x) = −sin x, cos(−x) = cos x, tanh(−x) = −tanh x exactly: the regressors use
    sin(q2 − q3) where the model writes sin(q3 − q2)."""
    x = np.random.default_rng(23003).uniform(-1e4, 1e4, 100_000)
    s, c, t = _portable(x)
    s_neg, c_neg, t_neg = _portable(-x)
    np.testing.assert_array_equal(s_neg, -s)
    np.testing.assert_array_equal(c_neg, c)
    np.testing.assert_array_equal(t_neg, -t)


def test_a_loop_calling_them_is_packed_code_without_calls():
    """Why they are branch-free: LLVM vectorizes a loop over them (packed multiplies on ymm or
    zmm registers) and calls no libm function."""
    cpuinfo = Path("/proc/cpuinfo")
    flags = cpuinfo.read_text() if cpuinfo.exists() else ""
    if not re.search(r"\bavx2\b", flags):
        pytest.skip("no AVX2: the vector width to look for is unknown")
    kernel = nb.njit(cache=False, error_model="numpy")(_apply.py_func)
    x = np.linspace(-3.0, 3.0, 64)
    kernel(x, np.empty_like(x), np.empty_like(x), np.empty_like(x))
    asm = next(iter(kernel.inspect_asm().values()))
    assert re.search(r"vmulpd\s+[^\n]*[yz]mm", asm)
    assert not re.search(r"call[^\n]*(sin|cos|tanh|exp)", asm)
