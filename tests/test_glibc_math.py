"""glibc_math's tanh, sincos and sin_and_cos are glibc's to the bit, and a loop over them is
packed code.

The comparison is with ``math.tanh``, ``math.sin`` and ``math.cos`` of this process: glibc's
on the machines the project's results are made on (with FMA, where glibc's ``ifunc`` picks
``__expm1_fma``, ``__sin_fma``, ``__cos_fma``, ``__sincos_fma``); elsewhere the comparison has
no reference and is skipped.
"""

from __future__ import annotations

import math
import platform
import re
from pathlib import Path

import numba as nb
import numpy as np
import pytest

from phantom_mmac.envs import glibc_math

_CPU_FLAGS = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
pytestmark = pytest.mark.skipif(
    platform.libc_ver()[0] != "glibc" or not re.search(r"\bfma\b", _CPU_FLAGS),
    reason="the reference is glibc's libm on a CPU with FMA",
)


@nb.njit(error_model="numpy")
def _packed(x, out):
    """The port over an array: the loop LLVM vectorizes."""
    for i in range(x.size):
        out[i] = glibc_math.tanh(x[i])


@nb.njit
def _each(f, x, out):
    """``out[i] = f(x[i])`` for a compiled scalar function ``f``: libm's, called one by one."""
    for i in range(x.size):
        out[i] = f(x[i])


_LIBM_TANH = nb.njit(lambda v: math.tanh(v))
_LIBM_SIN = nb.njit(lambda v: math.sin(v))
_LIBM_COS = nb.njit(lambda v: math.cos(v))


@nb.njit
def _scalar(x):
    return glibc_math.tanh(x)


def _neighbours(points, ulps: int) -> np.ndarray:
    """Every float within ``ulps`` of each point, both signs."""
    out = []
    for p in points:
        up = down = np.float64(p)
        for _ in range(ulps):
            out += [up, down]
            up, down = np.nextafter(up, np.inf), np.nextafter(down, -np.inf)
    out = np.array(out)
    return np.concatenate([out, -out])


def _assert_same_bits(x: np.ndarray) -> None:
    got, want = np.empty_like(x), np.empty_like(x)
    _packed(x, got)
    _each(_LIBM_TANH, x, want)
    # the same bits: equal values with the same sign of zero, or NaN for NaN
    same = (got.view(np.int64) == want.view(np.int64)) | (np.isnan(got) & np.isnan(want))
    bad = np.flatnonzero(~same)
    assert bad.size == 0, [(x[i], got[i], want[i]) for i in bad[:5]]


def test_equal_to_libm_over_every_range():
    """Uniform on the ranges of tanh's branches (|x| < 1, 1 ≤ |x| < 22, beyond) and
    log-uniform magnitudes from 1e-20 to 30: 6 million arguments."""
    rng = np.random.default_rng(72000)
    signs = rng.choice([-1.0, 1.0], 2_000_000)
    _assert_same_bits(np.concatenate([
        rng.uniform(-3.0, 3.0, 2_000_000),
        rng.uniform(-25.0, 25.0, 2_000_000),
        signs * np.exp(rng.uniform(math.log(1e-20), math.log(30.0), 2_000_000)),
    ]))  # fmt: skip


def test_equal_to_libm_next_to_every_branch_boundary():
    """2000 floats on each side of: expm1's k = 0 / ±1 thresholds (in x = u/2), every change of
    k = round(2|x| / ln 2) up to 63 (its branches switch at k = 2, 20, 57), |x| = 1 and 22,
    2⁻⁵⁵, and at zero and the subnormals."""
    ln2 = math.log(2.0)
    points = [1.0, 22.0, 2.0**-55, 0.0, 2.0**-1022, 5e-324]
    points += [glibc_math._K0_BELOW / 2.0, glibc_math._K1_BELOW / 2.0]
    points += [(j + 0.5) * ln2 / 2.0 for j in range(70)]
    _assert_same_bits(_neighbours(points, 2000))


def test_special_values():
    specials = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e308, -1e308, 5e-324, -5e-324])
    _assert_same_bits(specials)
    assert math.copysign(1.0, _scalar(-0.0)) == -1.0
    assert _scalar(np.inf) == 1.0 and _scalar(-np.inf) == -1.0
    assert math.isnan(_scalar(np.nan))


def test_the_scalar_call_equals_the_packed_loop():
    """Inlined into scalar code (the plant env by env) the port gives the same bits as in the
    packed loop (the plant on lanes): LLVM contracts nothing (no fast-math), so the operations
    are the ones written."""
    x = np.random.default_rng(72010).normal(0.0, 10.0, 10_000)
    packed = np.empty_like(x)
    _packed(x, packed)
    np.testing.assert_array_equal(np.array([_scalar(v) for v in x]), packed)


def test_a_loop_over_it_is_packed_code_without_calls():
    """The reason it exists: a loop over it vectorizes (packed FMA and division on ymm or zmm
    registers) and calls nothing."""
    if not re.search(r"\bavx2\b", _CPU_FLAGS):
        pytest.skip("no AVX2: the vector width to look for is unknown")
    x = np.linspace(-3.0, 3.0, 64)
    _packed(x, np.empty_like(x))
    asm = next(iter(_packed.inspect_asm().values()))
    assert re.search(r"vfn?m(add|sub)\d+pd\s+[^\n]*[yz]mm", asm)
    assert re.search(r"vdivpd\s+[^\n]*[yz]mm", asm)
    assert not re.search(r"call[^\n]*(tanh|expm1)", asm)


# ---- sin and cos -----------------------------------------------------------------------------
@nb.njit(error_model="numpy")
def _packed_sincos(x, s, c, covered, joint):
    for i in range(x.size):
        if joint:
            s[i], c[i], covered[i] = glibc_math.sincos(x[i])
        else:
            s[i], c[i], covered[i] = glibc_math.sin_and_cos(x[i])


@nb.njit
def _libm_sincos(x, s, c):
    """math.sin and math.cos of one x: LLVM merges the two calls into glibc's sincos."""
    for i in range(x.size):
        s[i], c[i] = math.sin(x[i]), math.cos(x[i])


def _sincos_mismatches(x: np.ndarray, joint: bool) -> tuple[int, int, np.ndarray]:
    """(sin mismatches, cos mismatches, covered) of the port against libm, on covered x."""
    s, c, covered = np.empty_like(x), np.empty_like(x), np.empty(x.size, np.bool_)
    _packed_sincos(x, s, c, covered, joint)
    s_ref, c_ref = np.empty_like(x), np.empty_like(x)
    if joint:
        _libm_sincos(x, s_ref, c_ref)
    else:
        _each(_LIBM_SIN, x, s_ref)
        _each(_LIBM_COS, x, c_ref)
    bad_s = covered & (s.view(np.int64) != s_ref.view(np.int64))
    bad_c = covered & (c.view(np.int64) != c_ref.view(np.int64))
    return int(bad_s.sum()), int(bad_c.sum()), covered


# where glibc's branches switch, and the table's rounding ties ((k + 1/2)/128 at x and at π/2 − x)
_SINCOS_POINTS = [
    0.126, glibc_math.TABLE_BELOW, glibc_math._SIN_TINY_BELOW, glibc_math._COS_TINY_BELOW,
    glibc_math.SINCOS_COVERED_BELOW, glibc_math._HP0, glibc_math._HP0 - 0.126,
    glibc_math._HP0 + 0.126, 0.0, 5e-324, 2.0**-1022,
    *[(k + 0.5) / 128.0 for k in range(110)],
    *[glibc_math._HP0 + sign * (k + 0.5) / 128.0 for k in range(110) for sign in (-1.0, 1.0)],
]  # fmt: skip


@pytest.mark.parametrize("joint", [True, False], ids=["sincos", "sin_and_cos"])
def test_sin_and_cos_equal_to_libm_where_covered(joint):
    """Uniform on ±2.5 rad, log-uniform magnitudes from 1e-12 to 2.43, and 300 floats on each
    side of every branch boundary and table tie: both bit for bit glibc's, on every covered
    argument; covered is |x| < 2.426265 exactly."""
    rng = np.random.default_rng(72020)
    x = np.concatenate([
        rng.uniform(-2.5, 2.5, 2_000_000),
        rng.choice([-1.0, 1.0], 1_000_000)
        * np.exp(rng.uniform(math.log(1e-12), math.log(2.43), 1_000_000)),
        _neighbours(_SINCOS_POINTS, 300),
    ])  # fmt: skip
    bad_s, bad_c, covered = _sincos_mismatches(x, joint)
    assert (bad_s, bad_c) == (0, 0)
    np.testing.assert_array_equal(covered, np.abs(x) < glibc_math.SINCOS_COVERED_BELOW)


@nb.njit(error_model="numpy")
def _packed_table(x, s, c):
    for i in range(x.size):
        s[i], c[i], _ = glibc_math.table_sin_cos(x[i])


def test_the_table_branch_alone_is_sincos_and_sin_and_cos_on_its_range():
    """table_sin_cos (the one branch the lane kernel computes for q3 − q2 where a whole block
    takes it) equals both ports, hence glibc, on TABLE_FROM ≤ |x| < TABLE_BELOW: uniform
    arguments, the range's ends and 300 floats inside each end, and every table tie in it."""
    rng = np.random.default_rng(72044)
    lo, hi = glibc_math.TABLE_FROM, glibc_math.TABLE_BELOW
    x = np.concatenate([
        rng.uniform(lo, hi, 1_000_000), [lo, np.nextafter(hi, 0.0)],
        _neighbours([lo, hi, *[(k + 0.5) / 128.0 for k in range(17, 110)]], 300),
    ])  # fmt: skip
    x = x[(x >= lo) & (x < hi)]
    x = np.concatenate([x, -x])
    s, c = np.empty_like(x), np.empty_like(x)
    _packed_table(x, s, c)
    for joint in (True, False):
        s_ref, c_ref = np.empty_like(x), np.empty_like(x)
        _packed_sincos(x, s_ref, c_ref, np.empty(x.size, np.bool_), joint)
        np.testing.assert_array_equal(s, s_ref)
        np.testing.assert_array_equal(c, c_ref)


def test_sincos_and_separate_sin_differ_at_table_ties():
    """Why there are two: glibc's sincos and sin round the table index apart where π/2 − |x|
    is a half-step of the table, and each port follows its own (the case exists: they differ
    at some of these points)."""
    x = _neighbours([glibc_math._HP0 + (k + 0.5) / 128.0 for k in range(100)], 50)
    s1, c1, s2, c2 = (np.empty_like(x) for _ in range(4))
    covered = np.empty(x.size, np.bool_)
    _packed_sincos(x, s1, c1, covered, True)
    _packed_sincos(x, s2, c2, covered, False)
    assert covered.all()
    assert np.count_nonzero(s1 != s2) > 0
    np.testing.assert_array_equal(c1, c2)


def test_uncovered_arguments_are_reported():
    x = np.array([2.5, -2.5, 3.0, 1e300, np.inf, -np.inf, np.nan])
    s, c, covered = np.empty_like(x), np.empty_like(x), np.empty(x.size, np.bool_)
    _packed_sincos(x, s, c, covered, True)
    assert not covered.any()


def test_a_loop_over_sincos_is_packed_code_without_calls():
    if not re.search(r"\bavx2\b", _CPU_FLAGS):
        pytest.skip("no AVX2: the vector width to look for is unknown")
    kernel = nb.njit(cache=False, error_model="numpy")(_packed_sincos.py_func)
    x = np.linspace(-2.0, 2.0, 64)
    kernel(x, np.empty_like(x), np.empty_like(x), np.empty(64, np.bool_), True)
    asm = next(iter(kernel.inspect_asm().values()))
    assert re.search(r"vfn?m(add|sub)\d+pd\s+[^\n]*[yz]mm", asm)
    assert not re.search(r"\b(sin|cos|sincos)\b", asm)
