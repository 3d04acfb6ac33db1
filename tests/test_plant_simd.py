"""The SIMD plant (``plant_math="simd"``): its math functions against glibc's, its lane kernel
against the default kernel, and its episodes against the default plant's.

The default plant (``"libm"``) is not changed by the option: tests/test_plant_kernel.py holds it
to a frozen copy of the previous kernel, bit for bit.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import gymnasium as gym
import numba as nb
import numpy as np
import pytest
from plant_states import plant_at

import phantom_mmac  # noqa: F401  (registers the envs)
from phantom_mmac._numba import PARALLEL_MIN_BATCH, variant
from phantom_mmac.envs import glibc_math, integrator, integrator_lanes, vector_math
from phantom_mmac.envs.dynamics import NOMINAL_THETA, min_mass_eigenvalue_bound
from phantom_mmac.envs.plant import PLANT_MATHS, PlantConfig
from phantom_mmac.policies import make_policy


@nb.njit(cache=False)
def _apply(x, sin_out, cos_out, tanh_out):
    """vector_math's three functions over ``x`` (a lane loop, as the plant calls them)."""
    for i in range(x.shape[0]):
        s, c = vector_math.sincos(x[i])
        sin_out[i], cos_out[i] = s, c
        tanh_out[i] = vector_math.tanh(x[i])


def _simd(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    _apply(x, *out)
    return out


def _ulps(got: np.ndarray, ref: np.ndarray) -> float:
    """Largest |got − ref| in units of the last place of ``ref``."""
    return float(np.max(np.abs(got - ref) / np.spacing(np.abs(ref))))


def _glibc(func, x: np.ndarray) -> np.ndarray:
    return np.array([func(v) for v in x.tolist()])


# ---- the functions ---------------------------------------------------------------------------
def test_sin_cos_within_one_ulp_of_glibc_where_the_plant_evaluates_them():
    """|q| ≤ 1e4 rad, dense and random, and the neighbourhoods of multiples of π/2 (where the
    reduction cancels most): fdlibm's reduction and kernels are < 1 ulp from the exact value,
    as glibc is, so the two differ by at most 1 ulp."""
    rng = np.random.default_rng(14001)
    k = np.arange(-6000, 6001)
    near_axes = (k * (math.pi / 2))[:, None] * (1.0 + np.array([-4, -1, 0, 1, 4]) * 2.0**-52)
    x = np.concatenate([
        np.linspace(-7.0, 7.0, 300_001),
        np.linspace(-1e4, 1e4, 300_001),
        rng.uniform(-1e4, 1e4, 200_000),
        np.geomspace(1e-300, 1.0, 20_000),
        near_axes.ravel(),
    ])  # fmt: skip
    x = np.concatenate([x, -x])
    s, c, _ = _simd(x)
    assert _ulps(s, _glibc(math.sin, x)) <= 1.0
    assert _ulps(c, _glibc(math.cos, x)) <= 1.0


def test_tanh_within_three_ulp_of_glibc_and_two_of_the_exact_value():
    """Every finite x: the plant evaluates tanh(q̇ / coulomb_velocity), any size. The bound:
    ≤ 2 ulp from the exact value (module docstring), and glibc's own tanh is up to ~1.8 ulp
    from it near |x| ≈ 0.5, so ≤ 3 ulp between the two (measured: 3.0 there, ≤ 1 above 1)."""
    x = np.concatenate([
        np.linspace(0.0, 25.0, 500_001),
        np.geomspace(5e-324, 25.0, 100_000),
        np.geomspace(25.0, 1e308, 10_000),
    ])  # fmt: skip
    x = np.concatenate([x, -x])
    _, _, t = _simd(x)
    ref = _glibc(math.tanh, x)
    assert _ulps(t, ref) <= 3.0
    assert _ulps(t[np.abs(x) >= 1.0], ref[np.abs(x) >= 1.0]) <= 1.0
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.prec = 120
    probe = np.concatenate([np.linspace(0.01, 1.0, 4_000), np.linspace(1.0, 19.0, 1_000)])
    exact = np.array([float(mpmath.tanh(mpmath.mpf(v))) for v in probe.tolist()])
    assert _ulps(_simd(probe)[2], exact) <= 2.0


def test_special_points():
    x = np.array([0.0, -0.0, math.pi / 2, -math.pi / 2, math.pi, 5e-324, -5e-324, 1e-30])
    s, c, t = _simd(x)
    np.testing.assert_array_equal(s, np.sin(x))  # correctly rounded here, as glibc's
    np.testing.assert_array_equal(c, np.cos(x))
    np.testing.assert_array_equal(t[[0, 1, 5, 6, 7]], x[[0, 1, 5, 6, 7]])  # tanh x = x here
    assert math.copysign(1.0, s[1]) == -1.0 and math.copysign(1.0, t[1]) == -1.0  # −0 kept
    # tanh saturates where it rounds to ±1; non-finite inputs give NaN or the limit, no hang
    big = np.array([19.1, 20.0, 1e3, 1e308, math.inf])
    np.testing.assert_array_equal(_simd(big)[2], np.ones(5))
    np.testing.assert_array_equal(_simd(-big)[2], -np.ones(5))
    # below 19.06 it does not: tanh 19 = 1 − 6.3e-17, correctly rounded 1 − 2⁻⁵³ (glibc: 1.0)
    assert _simd(np.array([19.0]))[2][0] == 1.0 - 2.0**-53
    s, c, t = _simd(np.array([math.nan, math.inf, -math.inf, 1e300, 1.7e6]))
    assert np.isnan(s).all() and np.isnan(c).all()  # no accurate reduction: NaN, not noise
    assert np.isnan(t[0]) and t[1] == 1.0 and t[2] == -1.0


def test_odd_and_even_to_the_bit():
    """sin(−x) = −sin x and cos(−x) = cos x exactly: the lane kernel gets sin(q3 − q2) and
    cos(q2 − q3) from one sincos(q3 − q2)."""
    x = np.random.default_rng(14002).uniform(-1e4, 1e4, 100_000)
    s, c, t = _simd(x)
    s_neg, c_neg, t_neg = _simd(-x)
    np.testing.assert_array_equal(s_neg, -s)
    np.testing.assert_array_equal(c_neg, c)
    np.testing.assert_array_equal(t_neg, -t)


def test_a_loop_calling_them_is_packed_code_without_calls():
    """The reason they exist: LLVM vectorizes a loop over them (packed vmulpd on ymm or zmm
    registers) and no libm call is left."""
    cpuinfo = Path("/proc/cpuinfo")
    flags = cpuinfo.read_text() if cpuinfo.exists() else ""
    if not re.search(r"\bavx2\b", flags):
        pytest.skip("no AVX2: the vector width to look for is unknown")
    kernel = nb.njit(cache=False, error_model="numpy")(_apply.py_func)
    x = np.linspace(-3.0, 3.0, 64)
    kernel(x, np.empty_like(x), np.empty_like(x), np.empty_like(x))
    asm = next(iter(kernel.inspect_asm().values()))
    assert re.search(r"vmulpd\s+[^\n]*[yz]mm", asm)
    assert not re.search(r"call[^\n]*(sin|cos|tanh)", asm)


# ---- the lane kernel -------------------------------------------------------------------------
def _random_batch(seed: int, n: int, speed: float):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-3.0, 3.0, size=(n, 3)),
        rng.normal(size=(n, 3)) * speed,
        rng.uniform(-2.0, 2.0, size=(n, 3)),
        NOMINAL_THETA * rng.uniform(0.5, 1.5, size=(n, 8)),
        rng.uniform(0.0, 1e-3, size=(n, 3)),
        rng.uniform(0.0, 0.02, size=(n, 3)),
    )


def _period(math_name: str | None, args, n_sub: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """One control period: the default kernel (None) or the lane kernel with ``math_name``."""
    n = args[0].shape[0]
    out = np.empty((n, 3)), np.empty((n, 3))
    if math_name is None:
        integrator.rk4_period_into(*args, 0.05, 0.005, n_sub, *out)
    else:
        integrator_lanes.rk4_lanes_period_into(*args, 0.05, 0.005, n_sub, *out, math_name)
    return out


# The simd lane source compiled with libm's sin, cos and tanh (not glibc_math's)
@nb.njit(inline="always")
def _libm_sincos(x):
    return math.sin(x), math.cos(x)


_ACCEL_TRIG_LIBM = nb.njit(inline="always", error_model="numpy")(
    variant(integrator_lanes._accel_trig_py, "_test_libm", _tanh=math.tanh)
)
_SIMD_SOURCE_ON_LIBM = {
    parallel: integrator_lanes._compile_period(
        f"_test_simd_source_on_libm_{parallel}",
        nb.njit(error_model="numpy")(variant(
            integrator_lanes._rk4_lanes_py, "_test_libm",
            _accel_lanes=nb.njit(inline="always", error_model="numpy")(variant(
                integrator_lanes._accel_lanes_py, "_test_libm",
                _sincos=_libm_sincos, _accel_trig=_ACCEL_TRIG_LIBM,
            )),
        )),
        parallel,
    )
    for parallel in (False, True)
}  # fmt: skip


@pytest.mark.parametrize(("n", "speed"), [(37, 1.0), (300, 1.0), (300, 1e3)])
def test_lane_kernels_with_libm_are_the_default_kernel_to_the_bit(n, speed):
    """The default plant's lane kernel (glibc_math's sin, cos and tanh) and the simd lane
    source compiled with libm's sin, cos and tanh both give the default kernel's numbers, NaN
    and inf included (speed 1e3 rad/s: a third diverge): the first is the default plant on
    lanes; the second shows that the simd source transcribes rk4_env and _accel exactly, so
    that "simd" differs from "libm" by its math functions only. Serial (n < 256) and
    parallel."""
    args = _random_batch(14010 + n, n, speed)
    expected = _period(None, args)
    if speed > 100:
        assert 0 < np.count_nonzero(~np.isfinite(expected[1]).all(axis=1)) < n
    got = _period("libm", args)
    np.testing.assert_array_equal(got[0], expected[0])
    np.testing.assert_array_equal(got[1], expected[1])
    source = np.empty((n, 3)), np.empty((n, 3))
    _SIMD_SOURCE_ON_LIBM[n >= PARALLEL_MIN_BATCH](*args, 0.05, 0.005, 5, *source)
    np.testing.assert_array_equal(source[0], expected[0])
    np.testing.assert_array_equal(source[1], expected[1])


def test_the_friction_saturation_bound_is_where_glibcs_tanh_is_one():
    """Where every lane's stage velocities are at |v| ≥ _tanh_saturated_from(v_eps), the
    default lane kernel takes the stage loop with tanh(v / v_eps) = ±1. The bound holds for
    v_eps over eleven decades: at it and a few ulp above, the quotient is ≥ 22 and glibc's tanh
    (glibc_math's, exact) is ±1 with the sign of v; and it is tight (within 2⁻³⁹ of 22 v_eps),
    so that the fast loop is taken from 0.22 rad/s on at the default v_eps = 0.01 rad/s."""
    rng = np.random.default_rng(72040)
    for v_eps in 10.0 ** rng.uniform(-8.0, 3.0, size=2000):
        bound = integrator_lanes._tanh_saturated_from(v_eps)
        assert bound > 22.0 * v_eps and bound / v_eps < 22.0 * (1.0 + 2.0**-39)
        for v in (bound, np.nextafter(bound, np.inf), bound * (1.0 + 2.0**-50)):
            for sign in (1.0, -1.0):
                assert abs(sign * v / v_eps) >= 22.0
                assert glibc_math.tanh(sign * v / v_eps) == sign


def _assert_default_lane_kernel_is_the_default(args) -> None:
    """One period of ``args`` by the default's lane kernel equals the env-by-env kernel's."""
    expected = _period(None, args)
    got = _period("libm", args)
    np.testing.assert_array_equal(got[0], expected[0])
    np.testing.assert_array_equal(got[1], expected[1])


@pytest.mark.parametrize("n", [64, 300])
def test_stages_beyond_the_friction_saturation_give_the_default_numbers(n):
    """Blocks whose lanes all move fast (|q̇| ≥ 2 rad/s, either sign: their k1 stage, at least,
    takes the ±1 loop), blocks with one slow lane (the full tanh loop), and lanes at the bound
    itself give the default kernel's numbers to the bit. Serial (64) and parallel (300)."""
    q, dq, tau, theta, viscous, coulomb = _random_batch(72041 + n, n, 1.0)
    rng = np.random.default_rng(72043 + n)
    dq = rng.choice([-1.0, 1.0], size=(n, 3)) * rng.uniform(2.0, 4.0, size=(n, 3))
    lanes = integrator_lanes.LANES
    bound = integrator_lanes._tanh_saturated_from(0.05)  # _period's v_eps
    dq[lanes :: 3 * lanes, 1] = 0.3  # one slow lane in every third block from the second
    dq[2 * lanes + 1, 2] = bound  # on the bound: still the fast loop
    dq[5 * lanes + 2, 0] = -np.nextafter(bound, 0.0)  # just below it: the full loop
    fast = (np.abs(dq[: n // lanes * lanes]) >= bound).reshape(-1, lanes * 3).all(axis=1)
    assert 0 < np.count_nonzero(fast) < len(fast)
    _assert_default_lane_kernel_is_the_default((q, dq, tau, theta, viscous, coulomb))


def test_a_block_takes_the_table_pass_exactly_where_every_difference_is_in_its_range():
    """The dispatch's predicate at the ends of glibc's table range, either sign, and NaN: one
    lane outside it sends the block to the pass with every branch."""
    lanes = integrator_lanes.LANES
    lo, hi = glibc_math.TABLE_FROM, glibc_math.TABLE_BELOW
    cases = {lo: True, np.nextafter(lo, 0.0): False, np.nextafter(hi, 0.0): True, hi: False,
             0.5: True, np.nan: False}  # fmt: skip
    for difference, inside in cases.items():
        for sign in (1.0, -1.0):
            block = np.zeros(integrator_lanes.BLOCK_SIZE)
            block[integrator_lanes.Y1 * lanes : (integrator_lanes.Y1 + 1) * lanes] = 0.25
            block[integrator_lanes.Y2 * lanes : (integrator_lanes.Y2 + 1) * lanes] = 0.25 + 0.5
            block[integrator_lanes.Y2 * lanes + 5] = 0.0
            block[integrator_lanes.Y1 * lanes + 5] = -sign * difference  # lane 5's q3 − q2
            assert integrator_lanes._differences_in_table(block) is inside


@pytest.mark.parametrize("n", [64, 300])
def test_stages_whose_differences_take_the_table_branch_give_the_default_numbers(n):
    """Blocks whose q3 − q2 all lie in glibc's table range (the pass that computes only that
    branch), blocks with one lane outside it, and lanes exactly at the range's ends give the
    default kernel's numbers to the bit. Serial (64) and parallel (300)."""
    q, dq, tau, theta, viscous, coulomb = _random_batch(72045 + n, n, 0.2)
    rng = np.random.default_rng(72047 + n)
    lo, hi = glibc_math.TABLE_FROM, glibc_math.TABLE_BELOW
    q[:, 2] = q[:, 1] + rng.choice([-1.0, 1.0], n) * rng.uniform(0.3, 0.7, n)
    lanes = integrator_lanes.LANES
    q[lanes :: 3 * lanes, 2] = q[lanes :: 3 * lanes, 1] + 0.12  # Taylor's range, near its end
    q[2 * lanes, 1], q[2 * lanes, 2] = 0.0, lo  # at the range's start
    q[4 * lanes + 3, 1], q[4 * lanes + 3, 2] = 0.0, -np.nextafter(hi, 0.0)  # just inside its end
    q[5 * lanes + 1, 1], q[5 * lanes + 1, 2] = 0.0, hi  # just outside
    d = np.abs(q[: n // lanes * lanes, 2] - q[: n // lanes * lanes, 1]).reshape(-1, lanes)
    table = ((d >= lo) & (d < hi)).all(axis=1)
    assert 0 < np.count_nonzero(table) < len(table)
    _assert_default_lane_kernel_is_the_default((q, dq, tau, theta, viscous, coulomb))


def test_the_default_lane_kernel_is_packed_code_that_calls_libm_for_sin_and_cos_only():
    """The default plant's lane kernel: its stage loops are packed code (divisions on ymm or
    zmm registers: the solve and glibc_math's tanh) and only sin and cos are libm calls (for
    angles glibc_math does not cover)."""
    cpuinfo = Path("/proc/cpuinfo")
    if not re.search(r"\bavx2\b", cpuinfo.read_text() if cpuinfo.exists() else ""):
        pytest.skip("no AVX2: the vector width to look for is unknown")
    kernel = nb.njit(cache=False, error_model="numpy")(integrator_lanes.rk4_lanes_split.py_func)
    kernel(np.ones(integrator_lanes.BLOCK_SIZE), 0.05, 0.005, 5)
    assert re.search(r"vdivpd\s+[^\n]*[yz]mm", next(iter(kernel.inspect_asm().values())))
    math_calls = set(re.findall(r"@(?:llvm\.)?(?:sin|cos|tanh|expm1)\b[\w.]*",
                                next(iter(kernel.inspect_llvm().values()))))  # fmt: skip
    assert math_calls == {"@llvm.sin.f64", "@llvm.cos.f64"}


def test_one_period_agrees_with_libm_at_the_rounding_level():
    """Physical plants (θ within ±20 % of nominal, M > 0), |q̇| ~ 1 rad/s, torques within the
    limits: one period (20 stages) from the same state differs by the functions' roundings
    (≤ 3 ulp of O(1) values, ~1e-15 relative) times the stage arithmetic's sensitivity; with
    |q̈| ≲ 1e3 rad/s² that is far below 1e-12 rad and 1e-9 rad/s."""
    rng = np.random.default_rng(14020)
    theta = NOMINAL_THETA * rng.uniform(0.8, 1.2, size=(8192, 8))
    theta = theta[min_mass_eigenvalue_bound(theta) > 0][:4096]
    n = theta.shape[0]
    args = (
        rng.uniform(-1.0, 1.0, size=(n, 3)), rng.normal(size=(n, 3)),
        rng.uniform(-0.3, 0.3, size=(n, 3)), theta, np.full((n, 3), 5e-4), np.full((n, 3), 0.01),
    )  # fmt: skip
    q0, dq0 = _period(None, args)
    q1, dq1 = _period("simd", args)
    assert np.isfinite(np.hstack([q0, dq0, q1, dq1])).all()
    assert np.abs(q1 - q0).max() <= 1e-12
    assert np.abs(dq1 - dq0).max() <= 1e-9
    assert not np.array_equal(dq1, dq0)  # another computation, not the default's


def test_an_envs_result_depends_neither_on_the_batch_size_nor_on_its_lane():
    """Every lane runs the same vector code (short blocks padded): env i of a batch of N = 1,
    7, 8, 4096 (parallel) and at another lane (the batch rolled by 3) is the same to the bit."""
    args = _random_batch(14030, 4096, 3.0)
    full = _period("simd", args)
    for n in (1, 7, 8, 4096):
        part = _period("simd", tuple(a[:n] for a in args))
        np.testing.assert_array_equal(part[0], full[0][:n])
        np.testing.assert_array_equal(part[1], full[1][:n])
    rolled = _period("simd", tuple(np.roll(a, 3, axis=0)[:300] for a in args))
    np.testing.assert_array_equal(rolled[1][3:], full[1][: 300 - 3])


# ---- the plant and the envs ------------------------------------------------------------------
def test_plant_math_is_checked_and_named():
    assert PLANT_MATHS == ("libm", "simd")
    with pytest.raises(ValueError, match=r"plant_math must be one of \['libm', 'simd'\]"):
        PlantConfig(plant_math="svml")
    with pytest.raises(ValueError, match="plant_math"):
        PlantConfig(plant_math=None)
    with pytest.raises(ValueError, match="plant_math"):
        gym.make("PhantomTracking-v0", plant_math="fast")
    with pytest.raises(ValueError, match=r"math_name must be one of \['simd', 'libm'\]"):
        _period("svml", _random_batch(14000, 1, 1.0))


def test_plant_math_is_in_the_spec():
    env = gym.make("PhantomTracking-v0", plant_math="simd")
    assert env.spec.kwargs["plant_math"] == "simd"
    assert env.unwrapped.core.plant.config.plant_math == "simd"
    assert PlantConfig().plant_math == "libm"
    vec = gym.make_vec("PhantomTracking-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       plant_math="simd")  # fmt: skip
    assert vec.spec.kwargs["plant_math"] == "simd"
    assert vec.unwrapped.core.plant.config.plant_math == "simd"


def _plant_step(plant_math: str, q, dq, tau, theta, visc, coul):
    """(plant, applied torque, codes) after one PlantBatch.step from the given states."""
    plant = plant_at(q, dq, theta, visc, coul, PlantConfig(plant_math=plant_math))
    applied, _, code = plant.step(tau)
    return plant, applied, code


def test_simd_plant_step_rejects_and_classifies_as_the_default_does():
    """PlantBatch.step with "simd" = saturation, the lane RK4, then the same checks: non-finite
    results rejected (state kept, code 1), runaway speed code 2, beyond the limits code 3."""
    q, dq, tau, theta, visc, coul = _random_batch(14040, 300, 30.0)
    plant, applied, code = _plant_step("simd", q, dq, tau, theta, visc, coul)
    cfg = plant.config
    q1, dq1 = _period("simd", (q, dq, applied, theta, visc, coul))
    finite = np.isfinite(q1).all(axis=1) & np.isfinite(dq1).all(axis=1)
    np.testing.assert_array_equal(plant.q, np.where(finite[:, None], q1, q))
    np.testing.assert_array_equal(plant.dq, np.where(finite[:, None], dq1, dq))
    np.testing.assert_array_equal(code == 1, ~finite)
    np.testing.assert_array_equal(code == 2, finite & (np.abs(dq1).max(axis=1) > cfg.max_speed))
    assert {0, 1, 2, 3} <= set(code.tolist())


@pytest.mark.parametrize("speed", [30.0, 100.0, 1000.0])
def test_simd_plant_detects_every_divergence_the_default_detects(speed):
    """The same envs diverge with either math. Where libm's RK4 ends at a finite state beyond
    1e6 (measured 1e28 … 1e231: runaway speed or joint limit), simd's reduction gives NaN for
    angles past 1.6e6 rad (vector_math), so the same step ends as non-finite."""
    batch = _random_batch(14310, 300, speed)
    _, _, libm = _plant_step("libm", *batch)
    plant, _, simd = _plant_step("simd", *batch)
    np.testing.assert_array_equal(simd != 0, libm != 0)
    assert np.all(simd[simd != libm] == 1)
    assert np.all(np.isin(libm[simd != libm], (2, 3)))


def _closed_loop(policy_name: str, plant_math: str, n: int = 8, steps: int = 4800, seed=14050):
    """True angles and tracking errors, each ``(steps, n, 3)`` [rad], of n randomized plants
    under a policy: one 24 s episode."""
    vec = gym.make_vec("PhantomTrackingRandomized-v0", num_envs=n,
                       vectorization_mode="vector_entry_point", autoreset_mode="disabled",
                       plant_math=plant_math)  # fmt: skip
    policy = make_policy(policy_name)
    obs, _ = vec.reset(seed=seed)
    start = np.ones(n, dtype=bool)
    q, error = np.empty((steps, n, 3)), np.empty((steps, n, 3))
    for k in range(steps):
        action, _ = policy.predict(obs, episode_start=start)
        start[:] = False
        obs, _, terminated, truncated, info = vec.step(action)
        q[k], error[k] = info["q"], info["tracking_error"]
        assert not terminated.any() and (not truncated.any() or k == steps - 1)
    return q, error


def test_pd_episodes_agree_with_libm():
    """24 s of pd on 8 randomized plants: ‖Δq‖∞ ≤ 1e-9 rad at every step (measured ≤ 5e-12 on
    three seeds). Each step perturbs the state by ~1e-15 relative (the functions' roundings),
    and the PD loop is contracting, so the perturbations add up rather than grow. Same seed,
    same numbers within the mode."""
    libm = _closed_loop("pd", "libm")[0]
    simd = _closed_loop("pd", "simd")[0]
    assert np.abs(simd - libm).max() <= 1e-9
    assert not np.array_equal(simd, libm)
    np.testing.assert_array_equal(_closed_loop("pd", "simd")[0], simd)


def test_cac_episodes_agree_with_libm_until_an_encoder_count_flips():
    """cac on the same plants: ‖Δq‖∞ ≤ 1e-9 rad over the first 16 s (measured ≤ 1e-11), but
    the adaptive loop amplifies the differences (~1e-14 at 5 s, ~1e-10 at 20 s), and once one
    sits at an encoder count's rounding edge the controller sees another count (1.2e-4 rad)
    and the trajectories separate (measured 3e-4 rad on 1 of 8 plants by 24 s). Any change of
    rounding would do the same to the default plant. What such a flip leaves is within a few
    counts, and each plant's RMS tracking error agrees to 1 %."""
    (q_libm, e_libm), (q_simd, e_simd) = _closed_loop("cac", "libm"), _closed_loop("cac", "simd")
    assert np.abs(q_simd - q_libm)[:3200].max() <= 1e-9
    assert np.abs(q_simd - q_libm).max() <= 1e-3
    rms_libm, rms_simd = np.sqrt(np.mean(e_libm**2, axis=0)), np.sqrt(np.mean(e_simd**2, axis=0))
    np.testing.assert_allclose(rms_simd, rms_libm, rtol=0.01)
    q_again, e_again = _closed_loop("cac", "simd")
    np.testing.assert_array_equal(q_again, q_simd)
    np.testing.assert_array_equal(e_again, e_simd)


def test_vector_env_envs_equal_single_envs_whatever_n():
    """Env i of N = 1, 7, 8 and 4096 (parallel) "simd" envs with seed s + i equals a single
    "simd" env with seed s + i, bit for bit (randomized plants, encoder noise)."""
    actions = np.random.default_rng(14060).uniform(-0.01, 0.01, size=(30, 3))
    kwargs = {"encoder_noise": 1.0, "plant_math": "simd"}
    singles = {}
    for i in (0, 5, 6, 7, 4095):
        env = gym.make("PhantomTrackingRandomized-v0", **kwargs)
        obs = [env.reset(seed=14060 + i)[0]] + [env.step(a)[0] for a in actions]
        singles[i] = np.array(obs)
    for n in (1, 7, 8, 4096):
        vec = gym.make_vec("PhantomTrackingRandomized-v0", num_envs=n,
                           vectorization_mode="vector_entry_point", **kwargs)  # fmt: skip
        obs = [vec.reset(seed=14060)[0]]
        for a in actions:
            obs.append(vec.step(np.tile(a, (n, 1)))[0])
        obs = np.array(obs)
        for i in singles:
            if i < n:
                np.testing.assert_array_equal(obs[:, i], singles[i])


def test_divergence_ends_the_episode_with_its_reason():
    """Zero torque: the arm falls past its joint limit; with "simd" at the same step and with
    the same reason as with "libm"."""
    ends = {}
    for plant_math in PLANT_MATHS:
        env = gym.make("PhantomTracking-v0", plant_math=plant_math)
        env.reset(seed=14070)
        for k in range(1, 1000):  # noqa: B007  (k is read after the loop)
            _, _, terminated, truncated, info = env.step(np.zeros(3))
            if terminated or truncated:
                break
        assert terminated
        ends[plant_math] = (k, info["termination_reason"])
    assert ends["simd"] == ends["libm"]
    assert ends["simd"][1] == "joint_limit_exceeded" and 40 < ends["simd"][0] < 80


@nb.njit(cache=False)
def _no_hint():
    return None


def test_the_sin_cos_table_is_read_lane_by_lane_with_the_same_numbers():
    """The default lane kernel's sin/cos pass reads glibc's table lane by lane (the
    prefer-no-gather hint: no gather instruction in its packed loop), and the same source
    without the hint, which gathers on AVX-512, gives the same sines and cosines to the bit."""
    cpuinfo = Path("/proc/cpuinfo")
    flags = cpuinfo.read_text() if cpuinfo.exists() else ""
    if not re.search(r"\bavx2\b", flags):
        pytest.skip("no AVX2: the vector width to look for is unknown")
    source, difference = integrator_lanes._trig_lanes_py, glibc_math.sin_and_cos
    hinted = nb.njit(cache=False, error_model="numpy")(
        variant(source, "_hinted", _difference_sin_cos=difference)
    )
    plain = nb.njit(cache=False, error_model="numpy")(
        variant(source, "_plain", prefer_no_gather=_no_hint, _difference_sin_cos=difference)
    )
    rng = np.random.default_rng(72030)
    lanes = integrator_lanes.LANES
    trig = slice(integrator_lanes.TRIG * lanes, (integrator_lanes.COVERED + 1) * lanes)
    for _ in range(200):
        block = rng.uniform(-2.4, 2.4, size=integrator_lanes.BLOCK_SIZE)
        a, b = block.copy(), block.copy()
        hinted(a)
        plain(b)
        np.testing.assert_array_equal(a[trig], b[trig])
    asm = next(iter(hinted.inspect_asm().values()))
    assert re.search(r"vfn?m(add|sub)\d+pd\s+[^\n]*[yz]mm", asm)  # packed code
    assert "gather" not in asm
    if re.search(r"\bavx512f\b", flags):
        assert "vgatherqpd" in next(iter(plain.inspect_asm().values()))
