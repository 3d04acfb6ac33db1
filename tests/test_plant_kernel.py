"""The plant's compiled step, rewritten to keep each env's state in registers, gives the numbers
of the kernel it replaced to the bit: against a frozen copy of that kernel (array form, one
scratch buffer per env) on random states and torques, including states that diverge, and the
vector env's parallel path against single envs."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numba as nb
import numpy as np
import pytest
from plant_states import plant_at

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.envs import integrator, integrator_lanes, plant
from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.envs.kinematics import JOINT_LOWER, JOINT_UPPER
from phantom_mmac.envs.plant import PlantBatch, PlantConfig


# ---- frozen: the acceleration and RK4 kernels as they were before the rewrite ----------
@nb.njit(inline="always")
def _old_accel_into(q, dq, tau, th, visc, coul, v_eps, out):
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    a = s2 * (th[1] * c2 + th[5] * s3)
    b = c3 * (th[5] * c2 + (th[2] + th[4]) * s3)
    c23 = th[5] * math.cos(q[1] - q[2])
    m11 = th[0] + th[1] * c2 * c2 + (th[2] + th[4]) * s3 * s3 + 2.0 * th[5] * c2 * s3
    m23 = th[5] * math.sin(q[2] - q[1])
    h0 = -2.0 * dq[0] * dq[1] * a + 2.0 * dq[0] * dq[2] * b
    h1 = dq[0] * dq[0] * a + c23 * dq[2] * dq[2]
    h2 = -dq[0] * dq[0] * b - c23 * dq[1] * dq[1]
    r0 = tau[0] - h0 - visc[0] * dq[0] - coul[0] * math.tanh(dq[0] / v_eps)
    r1 = tau[1] - h1 - th[6] * c2 - visc[1] * dq[1] - coul[1] * math.tanh(dq[1] / v_eps)
    r2 = tau[2] - h2 - th[7] * s3 - visc[2] * dq[2] - coul[2] * math.tanh(dq[2] / v_eps)
    det = th[3] * th[4] - m23 * m23
    out[0] = r0 / m11
    out[1] = (th[4] * r1 - m23 * r2) / det
    out[2] = (th[3] * r2 - m23 * r1) / det


@nb.njit
def _old_rk4_period(q, dq, tau, th, visc, coul, v_eps, dt, n_sub, q_out, dq_out):
    h = dt / n_sub
    for n in range(q.shape[0]):
        buf = np.empty((6, 3))
        xs, vs, acc, acc_sum, x, v = buf[0], buf[1], buf[2], buf[3], buf[4], buf[5]
        for j in range(3):
            x[j] = q[n, j]
            v[j] = dq[n, j]
        for _ in range(n_sub):
            _old_accel_into(x, v, tau[n], th[n], visc[n], coul[n], v_eps, acc)
            for j in range(3):
                acc_sum[j] = acc[j]
                xs[j] = x[j] + 0.5 * h * v[j]
                vs[j] = v[j] + 0.5 * h * acc[j]
            p0, p1, p2 = v[0], v[1], v[2]
            _old_accel_into(xs, vs, tau[n], th[n], visc[n], coul[n], v_eps, acc)
            p0 += 2.0 * vs[0]
            p1 += 2.0 * vs[1]
            p2 += 2.0 * vs[2]
            for j in range(3):
                acc_sum[j] += 2.0 * acc[j]
                xs[j] = x[j] + 0.5 * h * vs[j]
                vs[j] = v[j] + 0.5 * h * acc[j]
            _old_accel_into(xs, vs, tau[n], th[n], visc[n], coul[n], v_eps, acc)
            p0 += 2.0 * vs[0]
            p1 += 2.0 * vs[1]
            p2 += 2.0 * vs[2]
            for j in range(3):
                acc_sum[j] += 2.0 * acc[j]
                xs[j] = x[j] + h * vs[j]
                vs[j] = v[j] + h * acc[j]
            _old_accel_into(xs, vs, tau[n], th[n], visc[n], coul[n], v_eps, acc)
            x[0] += h / 6.0 * (p0 + vs[0])
            x[1] += h / 6.0 * (p1 + vs[1])
            x[2] += h / 6.0 * (p2 + vs[2])
            for j in range(3):
                v[j] += h / 6.0 * (acc_sum[j] + acc[j])
        for j in range(3):
            q_out[n, j] = x[j]
            dq_out[n, j] = v[j]


# ----------------------------------------------------------------------------------------
def _random_batch(seed: int, n: int, max_speed: float):
    """Angles in the joint ranges, speeds up to about ``max_speed`` [rad/s] (log-uniform
    scales from 1 rad/s), torques, θ, friction: ``(q, dq, tau, theta, visc, coul)``."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(0.0, np.log10(max_speed), size=(n, 1))
    return (
        rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(n, 3)),
        rng.normal(size=(n, 3)) * scale,
        rng.uniform(-2.0, 2.0, size=(n, 3)),  # beyond the limits: the kernel does not saturate
        NOMINAL_THETA * rng.uniform(0.5, 1.5, size=(n, 8)),
        rng.uniform(0.0, 1e-3, size=(n, 3)),
        rng.uniform(0.0, 0.02, size=(n, 3)),
    )


# up to 1e6 rad/s over 5 sub-steps: some states leave the floats (inf, NaN), some do not
@pytest.mark.parametrize(("n_sub", "speed"), [(1, 1.0), (5, 1.0), (5, 1e6)])
def test_rk4_kernels_equal_the_previous_kernel_bit_for_bit(n_sub: int, speed: float) -> None:
    n = 512
    args = _random_batch(70300 + n_sub, n, speed)
    expected = np.empty((n, 3)), np.empty((n, 3))
    _old_rk4_period(*args, 0.05, 0.005, n_sub, *expected)
    if speed > 100:  # the comparison covers non-finite results too
        assert 0 < np.count_nonzero(~np.isfinite(expected[1]).all(axis=1)) < n
    for kernel in (integrator._rk4_period_serial, integrator._rk4_period_parallel):
        got = np.empty((n, 3)), np.empty((n, 3))
        kernel(*args, 0.05, 0.005, n_sub, *got)
        np.testing.assert_array_equal(got[0], expected[0])
        np.testing.assert_array_equal(got[1], expected[1])


def _libm_rk4_in_python():
    """rk4_env and _accel run as Python, with libm called directly (ctypes): glibc's sincos
    for q2 and q3, its separate sin and cos for q3 − q2, math.tanh — the rule of the previous
    plant kernels, which called math.sin and math.cos and had LLVM merge a pair of one angle."""
    import ctypes

    from phantom_mmac._numba import variant
    from phantom_mmac.envs import dynamics

    libm = ctypes.CDLL("libm.so.6")
    libm.sincos.argtypes = [ctypes.c_double] + [ctypes.POINTER(ctypes.c_double)] * 2
    for name in ("sin", "cos"):
        getattr(libm, name).argtypes, getattr(libm, name).restype = [ctypes.c_double], \
            ctypes.c_double  # fmt: skip

    def sincos(x):
        s, c = ctypes.c_double(), ctypes.c_double()
        libm.sincos(x, ctypes.byref(s), ctypes.byref(c))
        return s.value, c.value

    accel = variant(dynamics._accel.py_func, "_py", _sincos=sincos, _tanh=math.tanh,
                    _sin_and_cos=lambda x: (libm.sin(x), libm.cos(x)))  # fmt: skip
    return variant(integrator.rk4_env.py_func, "_py", _accel=accel)


def test_kernels_follow_glibcs_sincos_and_sin_where_they_differ() -> None:
    """States whose q2, q3 or q3 − q2 lie where glibc's sincos and its sin round apart (π/2 −
    |angle| on a half-step of its table: tests/test_glibc_math.py): the kernels, env by env
    and on lanes, equal libm called as the previous plant kernels called it (sincos for q2
    and q3, sin and cos for q3 − q2). A frozen numba copy of an older kernel is no reference
    here: whether LLVM merges a sin and a cos into sincos varies between compilations."""
    from phantom_mmac.envs import glibc_math

    ties = [glibc_math._HP0 + sign * (k + 0.5) / 128.0 for k in range(100) for sign in (1, -1)]
    ties = np.array(ties + [-t for t in ties])
    rng = np.random.default_rng(70350)
    blocks = []
    for joint in range(3):
        q = rng.uniform(-0.5, 0.5, (ties.size, 3))
        if joint < 2:
            q[:, 1 + joint] = ties
        else:
            q[:, 2] = q[:, 1] + ties
        blocks.append(q)
    q = np.concatenate(blocks)
    n = q.shape[0]
    dq, tau = rng.normal(size=(n, 3)), rng.uniform(-0.2, 0.2, (n, 3))
    theta = np.tile(NOMINAL_THETA, (n, 1))
    args = (q, dq, tau, theta, np.full((n, 3), 5e-4), np.full((n, 3), 0.01))
    rk4_py = _libm_rk4_in_python()
    expected = np.array([
        rk4_py(*args[0][i], *args[1][i], *args[2][i], args[3][i], args[4][i], args[5][i],
               0.05, 0.005, 1)
        for i in range(n)
    ])  # fmt: skip
    for lanes in (False, True):
        got = np.empty((n, 3)), np.empty((n, 3))
        if lanes:
            integrator_lanes.rk4_lanes_period_into(*args, 0.05, 0.005, 1, *got, "libm")
        else:
            integrator.rk4_period_into(*args, 0.05, 0.005, 1, *got)
        np.testing.assert_array_equal(np.hstack(got), expected)


@pytest.mark.parametrize("n", [3, 37, 300])  # env by env; on lanes, serial and parallel
def test_plant_step_equals_the_previous_kernel_on_the_saturated_torque(n: int) -> None:
    """PlantBatch.step = saturation, then the frozen RK4 (libm's functions: the plant's glibc_math
    gives its bits); non-finite results are rejected (state kept, code NON_FINITE) and the
    others classified by speed and joint limits."""
    q, dq, tau, theta, visc, coul = _random_batch(70310, max(n, 300), 30.0)
    q, dq, tau, theta, visc, coul = (a[:n] for a in (q, dq, tau, theta, visc, coul))
    cfg = PlantConfig()
    plant = plant_at(q, dq, theta, visc, coul, cfg)
    applied, _, code = plant.step(tau)
    np.testing.assert_array_equal(applied, np.clip(tau, -plant.tau_max, plant.tau_max))
    q1, dq1 = np.empty((n, 3)), np.empty((n, 3))
    _old_rk4_period(q, dq, applied, theta, visc, coul, cfg.coulomb_velocity, cfg.dt,
                    cfg.n_substeps, q1, dq1)  # fmt: skip
    finite = np.isfinite(q1).all(axis=1) & np.isfinite(dq1).all(axis=1)
    np.testing.assert_array_equal(plant.q, np.where(finite[:, None], q1, q))
    np.testing.assert_array_equal(plant.dq, np.where(finite[:, None], dq1, dq))
    runaway = finite & (np.abs(dq1).max(axis=1) > cfg.max_speed)
    np.testing.assert_array_equal(code == 1, ~finite)
    np.testing.assert_array_equal(code == 2, runaway)
    if n == 300:
        assert {0, 2, 3} <= set(code.tolist())  # every branch of the classification is taken


def test_parallel_vector_env_equals_single_envs() -> None:
    n = integrator.PARALLEL_MIN_BATCH + 4  # the parallel kernel
    vec = gym.make_vec("PhantomTrackingRandomized-v0", num_envs=n,
                       vectorization_mode="vector_entry_point", encoder_noise=1.0)  # fmt: skip
    # small torques for 40 steps: no arm falls yet (≈ 56 steps), so no env is reset
    actions = np.random.default_rng(70320).uniform(-0.01, 0.01, size=(40, n, 3))
    obs, _ = vec.reset(seed=70320)
    trace = [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = vec.step(a)
        assert not (terminated | truncated).any()
        trace.append(obs)
    for i in (0, n // 2, n - 1):
        env = gym.make("PhantomTrackingRandomized-v0", encoder_noise=1.0)
        o, _ = env.reset(seed=70320 + i)
        single = [o] + [env.step(a[i])[0] for a in actions]
        np.testing.assert_array_equal(np.array(single), np.array(trace)[:, i])


@pytest.mark.parametrize(
    "n", [plant.LIBM_LANES_MIN_BATCH, 37, integrator.PARALLEL_MIN_BATCH + 44],
    ids=["lanes-one-block", "lanes-serial", "lanes-parallel"],
)  # fmt: skip
def test_batched_plant_step_keeps_every_field_as_single_envs_do(n: int) -> None:
    """Every array the plant step writes — q, q̇, the clock (t, steps), the schedule's θ and
    friction, the delay ring, the applied torque, the code — is the same in a batch stepped on
    lanes (one padded block, several blocks, over the parallel threshold) as in single envs
    (stepped env by env), through delays, a payload and friction schedule and a disturbance.
    (An early version of the record-taking kernel lost its stores into t in the parallel loop
    only: t stayed 0, and with it the schedule.)"""
    assert plant.plant_kernel_kind("libm", 1) == "env"
    assert plant.plant_kernel_kind("libm", n) in ("lanes", "parallel")
    steps = 300
    rng = np.random.default_rng(70330)
    q, dq, _, theta, visc, coul = _random_batch(70331, n, 1.0)
    k = 2
    episode = dict(
        theta=theta, q0=q * 0.1, dq0=dq, viscous=visc, coulomb=coul,
        disturbance=rng.uniform(-0.02, 0.02, (n, 3)), delay=rng.integers(0, 4, n),
        noise_counts=np.zeros(n), noise_rngs=[None] * n,
        schedule_t=np.sort(rng.uniform(0.0, 1.2, (n, k)), axis=1),
        schedule_theta=theta[:, None, :] * rng.uniform(0.8, 1.2, (n, k, 8)),
        schedule_viscous=rng.uniform(0.0, 1e-3, (n, k, 3)),
        schedule_coulomb=rng.uniform(0.0, 0.02, (n, k, 3)),
    )  # fmt: skip
    torques = rng.uniform(-0.1, 0.1, (steps, n, 3))
    batch = PlantBatch(n, PlantConfig())
    batch.load(np.arange(n), **episode)
    watched = (0, 1, n // 2, n - 1)
    singles = {i: PlantBatch(1, PlantConfig()) for i in watched}
    for i, single in singles.items():
        single.load(np.arange(1), **{
            key: (value[i : i + 1] if key != "noise_rngs" else [None])
            for key, value in episode.items()
        })  # fmt: skip
    fields = ("q", "dq", "t", "steps", "theta", "viscous", "coulomb", "_delay_buf")
    for tau in torques:
        applied, theta_used, code = batch.step(tau)
        for i in watched:
            one = singles[i].step(tau[i : i + 1])
            np.testing.assert_array_equal(applied[i], one[0][0])
            np.testing.assert_array_equal(theta_used[i], one[1][0])
            assert code[i] == one[2][0]
    for i in watched:
        for name in fields:
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(singles[i], name)[0])
    np.testing.assert_array_equal(batch.t, batch.steps * batch.config.dt)
    assert (batch.steps == steps).all()
    # the schedule ran: θ in force is each env's last entry (every switch time is before 1.2 s)
    np.testing.assert_array_equal(batch.theta, episode["schedule_theta"][:, -1])


@pytest.mark.parametrize("clone", [lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy])
def test_a_pickled_or_copied_env_steps_on_as_the_original(clone) -> None:
    """A training checkpoint pickles the env. The plant's named arrays are views into the
    buffers its step writes; a copy that made them arrays of their own would stop seeing the
    clock (t) and the schedule: its trajectory would leave the original's at the payload step."""
    options = {"payload_schedule": [(0.1, 0.05)], "delay": 1}
    vec = gym.make_vec("PhantomTrackingRandomized-v0", num_envs=3,
                       vectorization_mode="vector_entry_point")  # fmt: skip
    vec.reset(seed=70340, options=options)
    torques = np.random.default_rng(70340).uniform(-0.02, 0.02, size=(80, 3, 3))
    for a in torques[:10]:
        vec.step(a)
    copied = clone(vec.unwrapped)
    assert copied.core.plant.t.base is copied.core.plant._params  # a view again
    for a in torques[10:]:
        original, twin = vec.step(a), copied.step(a)
        np.testing.assert_array_equal(original[0], twin[0])
        np.testing.assert_array_equal(original[4]["theta"], twin[4]["theta"])
    plant = copied.core.plant
    np.testing.assert_array_equal(plant.t, vec.unwrapped.core.plant.t)
    np.testing.assert_array_equal(plant.t, plant.steps * plant.config.dt)
    assert plant.t.max() > 0.1  # past the payload step
