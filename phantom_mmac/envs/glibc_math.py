"""glibc's ``tanh``, ``sin`` and ``cos`` transcribed, operation for operation, as branch-free
numba code.

The default plant's RK4 calls sin and cos of three angles and tanh of three speeds in each of
its 20 stages per control step, and those libm calls were most of the plant's time
(docs/architecture.md, "Where the time goes"). A loop that calls libm does not vectorize; these
functions are inlined and have no branch and no call, so a loop over lanes of envs that calls
them becomes packed code — and they return **the same bits as the libm the project's results
were made with**, so the default plant keeps its numbers.

What is transcribed: glibc 2.36's ``__tanh`` (``sysdeps/ieee754/dbl-64/s_tanh.c``, fdlibm's
algorithm) with the ``__expm1`` it calls, and ``__sin``/``__cos`` (``s_sin.c``, IBM's
Accurate Mathematical Library: a 440-entry table of sin and cos at multiples of 1/128 in two
parts, and short polynomials), each in the variant glibc's ``ifunc`` picks on a CPU with FMA
(``__expm1_fma``, ``__sin_fma``, ``__cos_fma``: the C code compiled with ``-mfma``, so some of
its products and sums are fused). The constants and the table are glibc's; where the machine
code fuses a multiply and an add, this code calls :func:`fma` (``llvm.fma``, one rounding);
elsewhere it rounds each operation as the machine code does (numba's default, no fast-math,
contracts nothing). Each branch of the C code is computed for every lane and the right one
selected.

Only the paths the plant takes are written. ``tanh`` calls ``expm1(u)`` with u = −2|x| ∈
(−2, 0) for |x| < 1 and u = 2|x| ∈ [2, 44) for 1 ≤ |x| < 22, so k = round(u / ln 2) is 0, −1,
−2, −3 or 3 … 63 and expm1's k = 1, overflow, underflow and tiny-argument branches are never
reached. :func:`sincos` covers |x| < 2.426265 rad (glibc's branches without argument reduction:
|x| < 0.855469 from the table at x, above it from the table at π/2 − |x|); beyond, and for inf
and NaN, it reports the lane as not covered and the caller calls libm for it
(:func:`phantom_mmac.envs.integrator_lanes.rk4_lanes_split`). ``tests/test_glibc_math.py``
compares them with libm bit for bit over every region and branch boundary.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from phantom_mmac._numba import JIT
from phantom_mmac.envs.vector_math import _float_bits, pow2


def _bits(pattern: int) -> float:
    """The float64 whose IEEE-754 bits are ``pattern``."""
    return struct.unpack("<d", struct.pack("<Q", pattern))[0]


# fdlibm's expm1 constants (the same in glibc's machine code)
_INV_LN2 = float.fromhex("0x1.71547652b82fep+0")
_LN2_HI = float.fromhex("0x1.62e42fee00000p-1")
_LN2_LO = float.fromhex("0x1.a39ef35793c76p-33")
_Q1 = float.fromhex("-0x1.11111111110f4p-5")
_Q2 = float.fromhex("0x1.a01a019fe5585p-10")
_Q3 = float.fromhex("-0x1.4ce199eaadbb7p-14")
_Q4 = float.fromhex("0x1.0cfca86e65239p-18")
_Q5 = float.fromhex("-0x1.afdb76e09c32dp-23")
# expm1's branches test the high word of |u|: hx ≤ 0x3fd62e42 (k = 0), hx ≤ 0x3ff0a2b1 (k = ±1);
# as comparisons of |u| with the first float above each range
_K0_BELOW = _bits(0x3FD62E4300000000)  # ≈ ln 2 / 2
_K1_BELOW = _bits(0x3FF0A2B200000000)  # ≈ 3 ln 2 / 2
_TANH_SMALL = 2.0**-55  # tanh x = x below (glibc returns x (1 + x), the same number)
TANH_ONE = 22.0  # tanh x = ±1 from here, the sign of x (glibc: 1 − tiny)
_ROUND = 1.5 * 2.0**52  # (k + _ROUND) holds the integer k in its low mantissa bits


@intrinsic
def fma(typingctx, a, b, c):
    """a·b + c with one rounding (``llvm.fma.f64``; a vfmadd instruction where there is FMA)."""
    if not (a == b == c == types.float64):
        return None

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return types.float64(types.float64, types.float64, types.float64), codegen


@intrinsic
def _trunc(typingctx, x):
    """x rounded toward zero, as a float (``llvm.trunc.f64``; vroundpd in packed code)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        function = builder.module.declare_intrinsic("llvm.trunc", [ir.DoubleType()])
        return builder.call(function, args)

    return types.float64(types.float64), codegen


@nb.njit(inline="always", **JIT)
def _expm1_fma(u):
    """glibc's ``__expm1_fma(u)`` for u ∈ (−2, 0) ∪ [2, 44), the arguments ``tanh`` passes."""
    au = abs(u)
    k0 = au < _K0_BELOW
    km1 = (au < _K1_BELOW) & (u < 0.0)  # with k0 false: k = −1 (u > 0 there does not occur)
    kg = _trunc(u * _INV_LN2 + (0.5 if u > 0.0 else -0.5))
    k = 0.0 if k0 else (-1.0 if km1 else kg)
    hi = fma(-k, _LN2_HI, u)  # exact product: for k = −1 this is glibc's u + ln2_hi
    lo = k * _LN2_LO
    xr = hi - lo
    c = (hi - xr) - lo
    x = u if k0 else xr
    hfx = 0.5 * x
    hxs = x * hfx
    h2 = hxs * hxs
    r1 = fma(h2, fma(_Q3, hxs, _Q2), fma(hxs, _Q1, 1.0))
    r1 = fma(h2 * h2, fma(_Q5, hxs, _Q4), r1)
    t = fma(-r1, hfx, 3.0)
    e = (r1 - t) / fma(-x, t, 6.0) * hxs
    result_k0 = x - fma(e, x, -hxs)
    e = fma(e - c, x, -c) - hxs
    result_km1 = fma(x - e, 0.5, -0.5)
    p2k = pow2(k)
    p2mk = pow2(-k)
    result_wide = (1.0 - (e - x)) * p2k - 1.0  # k ≤ −2 or k ≥ 57
    result_mid = ((1.0 - p2mk) - (e - x)) * p2k  # 2 ≤ k ≤ 19
    result_high = ((x - (e + p2mk)) + 1.0) * p2k  # 20 ≤ k ≤ 56
    wide = (k <= -2.0) | (k >= 57.0)
    result = result_high if k >= 20.0 else result_mid
    result = result_wide if wide else result
    result = result_km1 if km1 else result
    return result_k0 if k0 else result


@nb.njit(inline="always", **JIT)
def tanh(x):
    """tanh x, bit for bit glibc's (FMA machines), for every float64 x."""
    a = abs(x)
    regular = (a >= _TANH_SMALL) & (a < TANH_ONE)  # False for NaN
    a_in = a if regular else 1.0
    below_one = a_in < 1.0
    em = _expm1_fma(a_in * -2.0 if below_one else a_in + a_in)
    ratio = (-em if below_one else 2.0) / (em + 2.0)
    z = ratio if below_one else 1.0 - ratio
    z = z if regular else 1.0  # |x| ≥ 22 and ±inf
    z = -z if x < 0.0 else z
    z = z if a >= _TANH_SMALL else x  # ±0, subnormals and |x| < 2⁻⁵⁵: tanh x = x
    return z if x == x else x


# ---- sin and cos ------------------------------------------------------------------------------
# glibc's __sincostab: sin(k/128), its remainder, cos(k/128), its remainder for k = 0 … 109
SINCOS_TABLE = np.array(
    [float.fromhex(v) for v in (Path(__file__).parent / "glibc_sincostab.txt").read_text().split()]
)
SINCOS_TABLE.flags.writeable = False
_BIG = float.fromhex("0x1.8p+45")  # |x| + _BIG rounds |x| to a multiple of 1/128
_SN3 = float.fromhex("-0x1.5555555555515p-3")
_SN5 = float.fromhex("0x1.11110e829872fp-7")
_CS2 = 0.5
_CS4 = float.fromhex("-0x1.5555555555535p-5")
_CS6 = float.fromhex("0x1.6c16bedd9e239p-10")
_S1 = float.fromhex("-0x1.5555555555555p-3")  # the Taylor branch's coefficients
_S2 = float.fromhex("0x1.1111111110ecep-7")
_S3 = float.fromhex("-0x1.a01a019db08b8p-13")
_S4 = float.fromhex("0x1.71de27b9a7ed9p-19")
_S5 = float.fromhex("-0x1.addffc2fcdf59p-26")
_HP0 = float.fromhex("0x1.921fb54442d18p+0")  # π/2 in two parts
_HP1 = float.fromhex("0x1.1a62633145c07p-54")
TABLE_FROM = 0.126  # |x| from here to TABLE_BELOW: sin and cos from the table at x alone
_TAYLOR_BELOW = TABLE_FROM
# __sin/__cos branch on the high word of |x|, as comparisons of |x| with the first float above
_SIN_TINY_BELOW = _bits(0x3E50000000000000)  # 2⁻²⁶: sin x = x
_COS_TINY_BELOW = _bits(0x3E40000000000000)  # 2⁻²⁷: cos x = 1
TABLE_BELOW = _bits(0x3FEB600000000000)  # 0.85546875: the table at x, above at π/2 − |x|
SINCOS_COVERED_BELOW = _bits(0x400368FD00000000)  # ≈ 2.426265: above, glibc reduces x mod π/2


@nb.njit(inline="always", **JIT)
def _table_row(x):
    """The table's row for |x| < 0.8555 (x rounded to a multiple of 1/128, as u.x = big + |x|),
    and |x| minus that multiple."""
    u = abs(x) + _BIG
    k = (_float_bits(u) & 0xFFFFFFFF) << 2
    return k, abs(x) - (u - _BIG)


@nb.njit(inline="always", **JIT)
def _do_sin(x, dx):
    """glibc's do_sin(x, dx): sin(x + dx) from the table, 0.126 ≤ |x| < 0.8555."""
    dx = -dx if x <= 0.0 else dx
    k, xr = _table_row(x)
    xx = xr * xr
    s = xr + fma(xr * xx, fma(xx, _SN5, _SN3), dx)
    c = fma(xr, dx, xx * fma(xx, fma(xx, _CS6, _CS4), _CS2))
    sn, ssn = SINCOS_TABLE[k], SINCOS_TABLE[k + 1]
    cs, ccs = SINCOS_TABLE[k + 2], SINCOS_TABLE[k + 3]
    cor = fma(s, cs, fma(-c, sn, fma(s, ccs, ssn)))
    return math.copysign(sn + cor, x)


@nb.njit(inline="always", **JIT)
def _do_cos(x, dx):
    """glibc's do_cos(x, dx): cos(x + dx) from the table, |x| < 0.8555."""
    dx = -dx if x < 0.0 else dx
    k, xr = _table_row(x)
    xr = xr + dx
    xx = xr * xr
    s = fma(xr * xx, fma(xx, _SN5, _SN3), xr)
    c = xx * fma(xx, fma(xx, _CS6, _CS4), _CS2)
    sn, ssn = SINCOS_TABLE[k], SINCOS_TABLE[k + 1]
    cs, ccs = SINCOS_TABLE[k + 2], SINCOS_TABLE[k + 3]
    cor = fma(-s, sn, fma(-c, cs, fma(-s, ssn, ccs)))
    return cs + cor


@nb.njit(inline="always", **JIT)
def _taylor_sin(a, da):
    """glibc's TAYLOR_SIN: sin(a + da) for |a| < 0.126."""
    xx = a * a
    poly = fma(fma(fma(fma(_S5, xx, _S4), xx, _S3), xx, _S2), xx, _S1)
    return a + fma(xx, fma(poly, a, -(0.5 * da)), da)


@nb.njit(inline="always", **JIT)
def _sin_cos(x, joint):
    """(sin x, cos x, covered) as glibc's ``sincos(x)`` (``joint``) or its ``sin(x)`` and
    ``cos(x)``. They differ in one branch: for |x| ≥ 0.8555, sin x = ±cos(π/2 − |x|), and
    ``sin`` evaluates that cosine from π/2 − |x| and the tail of π/2, ``sincos`` from the same
    number split into a + da; where π/2 − |x| falls on a half-step of the table (k + 1/2)/128,
    the two round the table index apart and can differ by an ulp."""
    ax = abs(x)
    covered = ax < SINCOS_COVERED_BELOW  # False for NaN
    x = x if covered else 0.5  # keeps the table index in range
    ax = abs(x)
    near = ax < TABLE_BELOW
    # |x| ≥ 0.8555: sin x = ±cos(π/2 − |x|), cos x = sin(π/2 − |x|), π/2 in two parts
    y = _HP0 - ax
    a = y + _HP1
    da = (y - a) + _HP1
    # the sine: near x from the Taylor branch or the table at x; far, the cosine's
    sin_arg, sin_tail = (x, 0.0) if near else (a, da)
    taylor = _taylor_sin(sin_arg, sin_tail)
    table_sin = _do_sin(sin_arg, sin_tail)
    small = abs(sin_arg) < _TAYLOR_BELOW
    cos_arg, cos_tail = (x, 0.0) if near else ((a, da) if joint else (y, _HP1))
    table_cos = _do_cos(cos_arg, cos_tail)
    sin_near = x if ax < _SIN_TINY_BELOW else (taylor if small else table_sin)
    cos_near = 1.0 if ax < _COS_TINY_BELOW else table_cos
    sin_far = math.copysign(table_cos, x)
    cos_far = taylor if small else table_sin
    return (sin_near if near else sin_far), (cos_near if near else cos_far), covered


@nb.njit(inline="always", **JIT)
def sincos(x):
    """``(sin x, cos x, covered)``: glibc's ``sincos(x)``, bit for bit (FMA machines) — what
    ``math.sin(x), math.cos(x)`` of one x compile to (LLVM merges the two calls) — for
    |x| < :data:`SINCOS_COVERED_BELOW`; ``covered`` is False beyond, and for inf and NaN, where
    the two values are meaningless and the caller calls libm."""
    return _sin_cos(x, True)


@nb.njit(inline="always", **JIT)
def sin_and_cos(x):
    """:func:`sincos` as glibc's separate ``sin(x)`` and ``cos(x)`` (see :func:`_sin_cos`)."""
    return _sin_cos(x, False)


@nb.njit(inline="always", **JIT)
def table_sin_cos(x):
    """:func:`sincos` and :func:`sin_and_cos` (they agree there) for
    :data:`TABLE_FROM` ≤ |x| < :data:`TABLE_BELOW`, where glibc takes sin and cos from its table
    at x (no Taylor branch, no π/2 − |x|): the one branch of :func:`_sin_cos` computed."""
    return _do_sin(x, 0.0), _do_cos(x, 0.0), True
