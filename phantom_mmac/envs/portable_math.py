"""sin, cos and tanh in plain float64 arithmetic: the same bits on every IEEE-754 machine.

The plant's RK4 and the controllers' regressors take their sines, cosines and tanh from here,
not from the platform's libm, whose results differ between libraries, versions and CPUs by an
ulp here and there: written as additions, multiplications, divisions, comparisons and two bit
casts, each rounded once (numba compiles without fast-math, so nothing is reordered or fused
into an FMA), these give one result everywhere (tests/test_reproducibility.py compiles them for
a CPU without FMA or AVX and compares). They contain no branch and no call, and LLVM inlines
them into their caller (``INLINE_JIT``), so a loop over lanes of envs that calls them becomes
packed (ymm/zmm) code.

Accuracy, measured against exact values (mpmath) and NumPy in tests/test_portable_math.py:

* :func:`sincos` (and :func:`sin`, :func:`cos`): < 1 ulp from the exact value for
  |x| ≤ 2²⁰·π/2 ≈ 1.6·10⁶ rad. The reduction is fdlibm's three-stage Cody–Waite
  (``__ieee754_rem_pio2``, medium range, all three stages always: π/2 to 151 bits, so the
  reduced argument r ∈ [−π/4, π/4] carries a correction term and is good to well below an
  ulp even next to a multiple of π/2); the polynomials are fdlibm's minimax ``__kernel_sin``
  and ``__kernel_cos`` (each < 1 ulp on [−π/4, π/4] with the correction term). Beyond that
  range, and for ±inf or NaN, the result is NaN: there is no accurate reduction there, and the
  plant only meets such angles in a stage of a step that has already diverged (its state is
  then rejected as non-finite, and the episode ends with that reason).
* :func:`tanh`: ≤ 2 ulp for every finite x. With y = −2|x| and e^y = 2^k (1 + p(r)),
  k = round(y/ln 2), r = y − k ln 2 (ln 2 in two parts, |r| ≤ ln 2 / 2) and p the Taylor
  polynomial of expm1 to degree 13 (its first neglected term is < 0.1 ulp),
  tanh|x| = −t/(t + 2) with t = e^y − 1 for |x| < ln 3 / 2 (relative accuracy near 0; each of
  t, t + 2 and the division adds at most about half an ulp) and 1 − 2e^y/(1 + e^y) above (the
  subtracted term is ≤ 1/2, so its errors count half). |x| is clamped at 19.1, where tanh
  rounds to ±1 (1 − tanh x < 2⁻⁵⁴ for x > 19.06); tanh(NaN) is NaN, tanh(±inf) = ±1.
"""

from __future__ import annotations

import math

import numba as nb
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from phantom_mmac._numba import INLINE_JIT, JIT

# fdlibm's π/2 in 33-bit pieces (pio2_k exact times any |n| < 2²⁰) and their tails
_INV_PIO2 = float.fromhex("0x1.45f306dc9c883p-1")
_PIO2_1 = float.fromhex("0x1.921fb54400000p+0")
_PIO2_2 = float.fromhex("0x1.0b4611a600000p-34")
_PIO2_2T = float.fromhex("0x1.3198a2e037073p-69")
_PIO2_3 = float.fromhex("0x1.3198a2e000000p-69")
_PIO2_3T = float.fromhex("0x1.b839a252049c1p-104")
SINCOS_MAX = 2.0**20 * _PIO2_1  # [rad] the reduction's range: n·pio2_1 exact for |n| ≤ 2²⁰
# fdlibm's __kernel_sin (S) and __kernel_cos (C) minimax coefficients on [−π/4, π/4]
_S1 = float.fromhex("-0x1.5555555555549p-3")
_S2 = float.fromhex("0x1.111111110f8a6p-7")
_S3 = float.fromhex("-0x1.a01a019c161d5p-13")
_S4 = float.fromhex("0x1.71de357b1fe7dp-19")
_S5 = float.fromhex("-0x1.ae5e68a2b9cebp-26")
_S6 = float.fromhex("0x1.5d93a5acfd57cp-33")
_C1 = float.fromhex("0x1.555555555554cp-5")
_C2 = float.fromhex("-0x1.6c16c16c15177p-10")
_C3 = float.fromhex("0x1.a01a019cb1590p-16")
_C4 = float.fromhex("-0x1.27e4f809c52adp-22")
_C5 = float.fromhex("0x1.1ee9ebdb4b1c4p-29")
_C6 = float.fromhex("-0x1.8fae9be8838d4p-37")
# ln 2 in two parts (fdlibm's: k·ln2_hi exact for |k| < 2¹¹)
_LN2_HI = float.fromhex("0x1.62e42fee00000p-1")
_LN2_LO = float.fromhex("0x1.a39ef35793c76p-33")
_INV_LN2 = 1.0 / math.log(2.0)
_ROUND = 1.5 * 2.0**52  # (v + _ROUND) − _ROUND rounds v to the nearest integer (|v| < 2⁵¹)
TANH_SATURATION = 19.1  # tanh rounds to ±1 beyond 19.06
_TANH_SMALL = 0.5 * math.log(3.0)  # tanh = 1/2 here: below, the −t/(t + 2) form
_EXPM1 = tuple(1.0 / math.factorial(n) for n in range(2, 14))  # Taylor coefficients r² … r¹³


@intrinsic
def _float_bits(typingctx, x):
    """The IEEE-754 bits of a float64 as an int64 (a register reinterpretation, no code)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _bits_float(typingctx, i):
    """The float64 whose IEEE-754 bits are the int64 ``i``."""
    if i != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@nb.njit(inline="always", **JIT)
def pow2(k):
    """2^k for an integer-valued float k with −1022 ≤ k ≤ 1023, from its bits: k + _ROUND holds
    k in its low mantissa bits; + 1023 << 52 makes the exponent field (the high bits shift out)."""
    return _bits_float((_float_bits(k + _ROUND) + 1023) << 52)


@nb.njit(inline="always", **JIT)
def _rem_pio2(x):
    """(n mod 4 as −2 … 2, r, r_tail) with x = n·π/2 + r + r_tail, |r| ≤ π/4 (|x| ≤
    :data:`SINCOS_MAX`): fdlibm's medium-range reduction with its three stages always done."""
    fn = (x * _INV_PIO2 + _ROUND) - _ROUND
    r = x - fn * _PIO2_1  # exact: fn·pio2_1 is exact and within a factor 2 of x
    t = r  # second stage: the next 33 bits of π/2
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    t = r  # third stage
    w = fn * _PIO2_3
    r = t - w
    w = fn * _PIO2_3T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    quarter = fn * 0.25  # n mod 4 from floats (packed float → int64 needs AVX-512)
    quadrant = fn - 4.0 * ((quarter + _ROUND) - _ROUND)  # −2 … 2, ±2 both meaning 2
    return quadrant, y0, y1


@nb.njit(inline="always", **JIT)
def _kernel_sin(x, y):
    """sin(x + y) for |x| ≤ π/4, |y| ≤ ulp(x)/2 (fdlibm's __kernel_sin with its tail)."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


@nb.njit(inline="always", **JIT)
def _kernel_cos(x, y):
    """cos(x + y) for |x| ≤ π/4, |y| ≤ ulp(x)/2 (fdlibm's __kernel_cos)."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@nb.njit(**INLINE_JIT)
def sincos(x):
    """(sin x, cos x) for x [rad], one shared reduction; NaN beyond ±:data:`SINCOS_MAX`."""
    inside = abs(x) <= SINCOS_MAX  # False for ±inf and NaN
    xr = x if inside else 0.0
    quadrant, y0, y1 = _rem_pio2(xr)
    ks, kc = _kernel_sin(y0, y1), _kernel_cos(y0, y1)
    odd = abs(quadrant) == 1.0
    s = kc if odd else ks
    c = ks if odd else kc
    s = -s if (quadrant < 0.0) | (quadrant > 1.5) else s  # n mod 4 ∈ {2, 3}
    c = -c if (quadrant > 0.5) | (quadrant < -1.5) else c  # n mod 4 ∈ {1, 2}
    return (s if inside else math.nan), (c if inside else math.nan)


@nb.njit(inline="always", **JIT)
def sin(x):
    """sin x, x [rad] (:func:`sincos`)."""
    return sincos(x)[0]


@nb.njit(inline="always", **JIT)
def cos(x):
    """cos x, x [rad] (:func:`sincos`)."""
    return sincos(x)[1]


@nb.njit(inline="always", **JIT)
def _expm1_reduced(r):
    """e^r − 1 for |r| ≤ ln 2 / 2: Taylor to degree 13, Horner (the r term added last)."""
    c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13 = _EXPM1
    p = c12 + r * c13
    p = c11 + r * p
    p = c10 + r * p
    p = c9 + r * p
    p = c8 + r * p
    p = c7 + r * p
    p = c6 + r * p
    p = c5 + r * p
    p = c4 + r * p
    p = c3 + r * p
    p = c2 + r * p
    return r + (r * r) * p


@nb.njit(**INLINE_JIT)
def tanh(x):
    """tanh x for any float x (±1 beyond ±:data:`TANH_SATURATION`, NaN for NaN)."""
    a = abs(x)
    a = a if a < TANH_SATURATION else TANH_SATURATION  # NaN becomes finite here, see below
    y = -2.0 * a
    k = (y * _INV_LN2 + _ROUND) - _ROUND  # integer −56 … 0
    r = (y - k * _LN2_HI) - k * _LN2_LO
    em = _expm1_reduced(r)
    p2k = pow2(k)
    t = p2k * em + (p2k - 1.0)  # e^y − 1
    e = p2k * em + p2k  # e^y
    # small: −t / (t + 2); large: 1 − 2e / (1 + e); one division serves both
    small = a < _TANH_SMALL
    ratio = (-t if small else 2.0 * e) / (t + 2.0 if small else 1.0 + e)
    z = math.copysign(ratio if small else 1.0 - ratio, x)
    return z if x == x else x
