"""The ``friction_schedule`` reset option: sudden friction changes, alone and merged with a
payload schedule, against an independent integration (scipy's DOP853 on forward_dynamics)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.envs.dynamics import forward_dynamics, point_mass_theta
from phantom_mmac.envs.tracking import PhantomTrackingEnv

DT = 0.005
VISCOUS, COULOMB, COULOMB_VELOCITY = 5e-4, 0.01, 0.05  # the env's default friction
TAU = np.array([0.03, 0.12, -0.04])  # N·m: every joint moves (friction acts on all)


def _ivp_period(q, dq, theta, factor):
    """One 5 ms zero-order-hold period of the true dynamics with friction × ``factor``."""

    def rhs(_t, x):
        acc = forward_dynamics(
            x[:3], x[3:], TAU, theta, factor * VISCOUS, factor * COULOMB, COULOMB_VELOCITY
        )
        return np.concatenate([x[3:], acc])

    sol = solve_ivp(rhs, (0.0, DT), np.concatenate([q, dq]), method="DOP853", rtol=1e-13,
                    atol=1e-14)  # fmt: skip
    return sol.y[:3, -1], sol.y[3:, -1]


def _held(schedule, t, initial):
    """The value a schedule holds during the period that starts at ``t`` (the env's rule: a
    change acts from the first period starting at or after its time)."""
    values = [v for t_k, v in schedule if t_k <= t + 1e-12]
    return values[-1] if values else initial


def test_friction_and_payload_schedules_match_an_independent_integration() -> None:
    # 320 RK4 sub-steps: the env's integration error (~1e-11) is far below the tolerance 1e-9,
    # while friction × 4 instead of × 1 moves q̇ by ≳ 1e-4 rad/s in one period (checked below).
    payload = [(0.01, 0.05), (0.03, 0.0)]
    friction = [(0.02, 4.0), (0.03, 0.5)]
    env = PhantomTrackingEnv(n_substeps=320)
    options = {"payload_schedule": payload, "friction_schedule": friction}
    _, info = env.reset(seed=0, options=options)
    base = info["theta"].copy()
    sensitivity = 0.0
    for k in range(8):
        t_start = k * DT
        theta = base + point_mass_theta(_held(payload, t_start, 0.0))
        factor = _held(friction, t_start, 1.0)
        q, dq = _ivp_period(info["q"], info["dq"], theta, factor)
        _, _, terminated, _, nxt = env.step(TAU)
        assert not terminated
        np.testing.assert_allclose(nxt["theta"], theta, rtol=1e-15, atol=0)
        np.testing.assert_allclose(nxt["q"], q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(nxt["dq"], dq, rtol=0, atol=1e-9)
        if factor != 1.0:
            _, dq_unchanged = _ivp_period(info["q"], info["dq"], theta, 1.0)
            sensitivity = max(sensitivity, float(np.abs(dq_unchanged - dq).min()))
        info = nxt
    assert sensitivity > 1e-4  # the friction change was visible on every joint


def test_friction_schedule_scales_the_episodes_own_friction() -> None:
    # a factor of 1 from t = 0 is no change at all: bit-identical to no schedule
    env = PhantomTrackingEnv()
    runs = []
    for options in (None, {"friction_schedule": [(0.0, 1.0)]}):
        env.reset(seed=4, options=options)
        runs.append(np.array([env.step(TAU)[4]["dq"] for _ in range(20)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    # and the next reset without the option has the default friction again
    env.reset(seed=4, options={"friction_schedule": [(0.0, 3.0)]})
    changed = np.array([env.step(TAU)[4]["dq"] for _ in range(20)])
    assert np.abs(changed - runs[0]).max() > 1e-3
    env.reset(seed=4)
    np.testing.assert_array_equal(np.array([env.step(TAU)[4]["dq"] for _ in range(20)]), runs[0])


def test_vector_env_with_a_friction_schedule_equals_single_envs() -> None:
    options = {"friction_schedule": [(0.05, 3.0)], "payload_schedule": [(0.1, 0.05)]}
    vec = gym.make_vec("PhantomTracking-v1", num_envs=3, vectorization_mode="vector_entry_point")
    vec.reset(seed=[5, 6, 7], options=options)
    actions = np.random.default_rng(1).uniform(-0.05, 0.05, size=(40, 3, 3))
    got = np.array([vec.step(a)[4]["q"] for a in actions])
    for i, seed in enumerate((5, 6, 7)):
        env = PhantomTrackingEnv()
        env.reset(seed=seed, options=options)
        single = np.array([env.step(a[i])[4]["q"] for a in actions])
        np.testing.assert_array_equal(got[:, i], single)


BAD = [
    [(0.5, 2.0), (0.2, 1.0)],  # times not increasing
    [(0.5, 2.0), (0.5, 1.0)],
    [(-0.1, 2.0)],
    [(np.inf, 2.0)],
    [(0.5, -1.0)],  # a negative friction factor
    [(0.5, np.nan)],
    5,
    [(0.5,)],
]


@pytest.mark.parametrize("value", BAD, ids=[repr(v) for v in BAD])
def test_bad_friction_schedule_raises_naming_the_key(value) -> None:
    env = PhantomTrackingEnv()
    with pytest.raises(ValueError, match="friction_schedule"):
        env.reset(seed=0, options={"friction_schedule": value})
