"""The shortcuts of a reset give the numbers of the long way: cached defaults, lazily made
random streams and the cached start of a reference (see docs/architecture.md, "Where the time
goes")."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac.envs.core import (
    _STEP_OUTPUTS,
    C_COLS,
    ERROR_SCALE,
    F_TERMINATED,
    F_TRUNCATED,
    S_REWARD,
    S_ROWS,
    S_T,
    S_TERMINAL,
    S_TORQUE,
    S_TRACKING,
    TORQUE_WEIGHT,
    ReferenceTables,
)
from phantom_mmac.envs.dynamics import PhantomParameters, point_mass_theta
from phantom_mmac.envs.episode import EpisodeFactory, EpisodeSeeds, PlantRandomization, _child
from phantom_mmac.envs.plant import I_COLS, I_STEPS, P_COLS, P_T, PlantConfig
from phantom_mmac.envs.reference import (
    FilteredSquareWave,
    QuinticMove,
    SetPoint,
    Sinusoid,
)

REFERENCES = [
    FilteredSquareWave(),
    FilteredSquareWave(amplitude=[0.3, 0.0, -0.2], period=3.0, home=[0.1, -0.2, 0.6]),
    Sinusoid(amplitude=[0.3, 0.2, 0.1], frequency_hz=[1.5, 0.5, 0.25], phase=0.4),
    QuinticMove(start=[0.0, 0.1, 0.5], goal=[0.4, -0.3, 0.9], duration=2.0),
    SetPoint([0.2, -0.1, 0.7]),
]


@pytest.mark.parametrize("root", [np.random.SeedSequence(7), np.random.SeedSequence(7).spawn(4)[3]])
def test_child_is_the_stream_spawn_makes(root: np.random.SeedSequence) -> None:
    # spawn() on a copy: _child must not depend on (or change) the parent's spawn counter
    spawned = np.random.SeedSequence(
        root.entropy, spawn_key=root.spawn_key, pool_size=root.pool_size
    ).spawn(3)
    for i, expected in enumerate(spawned):
        child = _child(root, i)
        assert child.spawn_key == expected.spawn_key
        np.testing.assert_array_equal(child.generate_state(8), expected.generate_state(8))
    assert root.n_children_spawned == 0


@pytest.mark.parametrize("ref", REFERENCES, ids=lambda r: r.kind)
def test_initial_state_is_the_reference_at_zero_and_read_only(ref) -> None:
    q_des, dq_des, _ = ref(0.0)
    q0, dq0 = ref.initial_state()
    np.testing.assert_array_equal(q0, q_des)
    np.testing.assert_array_equal(dq0, dq_des)
    assert ref.initial_state()[0] is q0  # computed once
    with pytest.raises(ValueError):
        q0[0] = 1.0  # shared by every episode: nobody may change it


@pytest.mark.parametrize("payload", [0.0, 0.03])
def test_default_episode_equals_the_explicit_one(payload: float) -> None:
    """The constructor's θ, validated once, is the θ the option path computes each reset, and
    the θ of the point-mass formula."""
    params = PhantomParameters(tip_mass=0.045)
    factory = EpisodeFactory(PlantConfig(), params, payload=payload)
    seed = np.random.SeedSequence(70100)
    cached = factory.build(None, seed)
    explicit = factory.build({"payload": payload, "parameters": {"tip_mass": 0.045}}, seed)
    np.testing.assert_array_equal(cached.theta, explicit.theta)
    by_formula = (
        PhantomParameters(tip_mass=0.0).theta()
        + point_mass_theta(0.045 + payload, params.l1, params.l2, params.g)
    )
    np.testing.assert_allclose(cached.theta, by_formula, rtol=1e-14)
    for name in ("viscous", "coulomb", "q0", "dq0", "disturbance"):
        np.testing.assert_array_equal(getattr(cached, name), getattr(explicit, name))
    # no encoder noise: no noise stream is made (none would be drawn from)
    assert cached.noise_rng is None
    noisy = factory.build({"encoder_noise": 0.5}, seed)
    expected = np.random.default_rng(np.random.SeedSequence(70100).spawn(3)[2])
    np.testing.assert_array_equal(noisy.noise_rng.standard_normal(5), expected.standard_normal(5))


def test_build_many_equals_build_per_seed() -> None:
    """Randomized plants with payload steps: the batch (θ checked in one call) is the episodes
    built one by one (θ checked each)."""
    factory = EpisodeFactory(PlantConfig(), PhantomParameters(), randomization=PlantRandomization())
    seeds = [np.random.SeedSequence(70200 + i) for i in range(6)]
    batch = factory.build_many(None, seeds)
    assert any(len(s.schedule_t) for s in batch)  # the schedule check is exercised
    for spec, seed in zip(batch, seeds, strict=True):
        one = factory.build(None, seed)
        for name in ("theta", "schedule_t", "schedule_theta", "viscous", "coulomb", "q0"):
            np.testing.assert_array_equal(getattr(spec, name), getattr(one, name))


def test_episode_seeds_are_the_seeds_spawn_gives_episode_after_episode() -> None:
    """Env 0 plays four episodes from one root, env 1 two, then env 0 starts over from a new
    root: each episode's three streams are those of the k-th ``root.spawn(1)`` (numpy's)."""
    seeds = EpisodeSeeds(2)
    seeds.reseed(0, np.random.SeedSequence(70300))
    seeds.reseed(1, np.random.SeedSequence([70301, 5]))
    got = [seeds.next([0]) for _ in range(3)] + [seeds.next(np.array([0, 1])), seeds.next([1])]
    roots = np.random.SeedSequence(70300), np.random.SeedSequence([70301, 5])
    spawned = [[roots[e].spawn(1)[0] for _ in range(4 if e == 0 else 2)] for e in (0, 1)]
    expected = [[spawned[0][0]], [spawned[0][1]], [spawned[0][2]],
                [spawned[0][3], spawned[1][0]], [spawned[1][1]]]  # fmt: skip
    for ours, theirs in zip(got, expected, strict=True):
        for seed, sequence in zip(ours, theirs, strict=True):
            for i, child in enumerate(sequence.spawn(3)):
                assert (_child(seed, i).generate_state(4) == child.generate_state(4)).all()
    seeds.reseed(0, np.random.SeedSequence(70302))
    (again,) = seeds.next([0])
    first = np.random.SeedSequence(70302).spawn(1)[0].spawn(3)[0]
    assert (_child(again, 0).generate_state(4) == first.generate_state(4)).all()
    with pytest.raises(RuntimeError, match="env 0 has no seed sequence"):
        EpisodeSeeds(1).next([0])


def test_episodes_that_draw_nothing_share_one_spec_and_its_checks() -> None:
    """Without randomization or noise every seed gives the same episode: one spec serves the
    batch (and its θ is still checked); with encoder noise each episode has its own stream."""
    seeds = EpisodeSeeds(5)
    for i in range(5):
        seeds.reseed(i, np.random.SeedSequence(70310 + i))
    factory = EpisodeFactory(PlantConfig(), PhantomParameters())
    batch = factory.build_many(None, seeds.next(range(5)))
    assert all(spec is batch[0] for spec in batch)
    one = factory.build(None, np.random.SeedSequence(1))
    for name in ("theta", "q0", "dq0", "viscous", "coulomb", "schedule_t", "disturbance"):
        np.testing.assert_array_equal(getattr(batch[0], name), getattr(one, name))
    indefinite = PhantomParameters().theta()
    indefinite[0] = -1.0  # θ1 < 0: M(q) is not positive definite
    with pytest.raises(ValueError, match="positive definite"):
        factory.build_many({"theta": indefinite}, seeds.next(range(5)))
    noisy = factory.build_many({"encoder_noise": 0.5}, seeds.next(range(5)))
    draws = [spec.noise_rng.standard_normal() for spec in noisy]
    assert len(set(draws)) == 5


def test_many_envs_set_to_one_reference_count_as_its_users() -> None:
    """set_many of every env, then of some: the rows are each env's reference's, and a table
    stays cached while any env uses it, through the evictions of many later references."""
    horizon, dt = 40, 0.005
    tables = ReferenceTables(6, dt, horizon)
    a, b = REFERENCES[0], REFERENCES[1]
    tables.set_many(np.arange(6), a)
    tables.set_many(np.array([0, 1, 2]), b)
    for j in range(3 * ReferenceTables.MAX_CACHED):  # env 0 cycles through new references
        tables.set(0, Sinusoid(amplitude=[0.1 + 0.01 * j, 0.2, 0.1], frequency_hz=[1, 0.5, 0.2]))
    steps = np.full(6, 17)
    want = _tables_of([a, b], horizon, dt)[:, 17]
    rows = tables.lookup(steps)
    np.testing.assert_array_equal(rows[1:3], want[[1, 1]])
    np.testing.assert_array_equal(rows[3:], want[[0, 0, 0]])
    assert len(tables.stack) <= 2 * ReferenceTables.MAX_CACHED


def _tables_of(references, horizon: int, dt: float) -> np.ndarray:
    """The reference tables as the step reads them, computed here: rows k·dt, k ≤ horizon."""
    t = np.arange(horizon + 1) * dt
    return np.stack([np.concatenate(r(t), axis=-1) for r in references])


WEIGHTS = TORQUE_WEIGHT / np.array([0.38, 0.32, 0.32]) ** 2
CAP = 3 * (0.25 / ERROR_SCALE) ** 2
MAX_STEP_COST = CAP + 3 * TORQUE_WEIGHT


def _step_outputs_by_name(kernel, observe, q, steps, code, slot, tables, noise_counts, noise,
                          quantize, tau, length, max_steps, obs):  # fmt: skip
    """The compiled pass's outputs by name (its return value as "ended"); q̇ and t made up,
    and their copies checked. t and the steps are passed as the plant keeps them: columns of
    its float and int buffers."""
    n = len(q)
    dq, t = -2.0 * q, steps * 0.005
    params, ints = np.full((n, P_COLS), np.nan), np.full((n, I_COLS), -1, dtype=np.int64)
    params[:, P_T], ints[:, I_STEPS] = t, steps
    res = np.array(PlantConfig().encoder_resolution)
    constants = np.concatenate(
        [WEIGHTS, [ERROR_SCALE**2, CAP, length, max_steps, MAX_STEP_COST], res, [quantize]]
    )
    assert len(constants) == C_COLS
    states, error = np.empty((2, n, 3)), np.empty((n, 3))
    scalars, flags = np.empty((S_ROWS, n)), np.empty((2, n), dtype=bool)
    ended = kernel(observe, q, dq, params, ints, code, tau, slot, tables, noise_counts, noise,
                          constants, obs, states, error, scalars, flags)  # fmt: skip
    if ended >= 0:  # else nothing is written
        np.testing.assert_array_equal(states[1], dq)
        np.testing.assert_array_equal(scalars[S_T], t)
    return {
        "ended": ended, "q": states[0], "error": error, "tracking": scalars[S_TRACKING],
        "torque": scalars[S_TORQUE], "reward": scalars[S_REWARD],
        "terminal": scalars[S_TERMINAL], "terminated": flags[F_TERMINATED],
        "truncated": flags[F_TRUNCATED],
    }  # fmt: skip


@pytest.mark.parametrize("quantize", [True, False])
@pytest.mark.parametrize("kernel", _STEP_OUTPUTS, ids=["serial", "parallel"])
def test_a_steps_outputs_equal_the_numpy_formulas_bit_for_bit(kernel, quantize: bool) -> None:
    """The compiled pass of a step (serial and on numba's threads) gives the numbers of these
    NumPy formulas to the bit: the encoder rint(q / res + noise) · res (half counts rounded
    to even, noise only where an env has noise, so −0.0 stays −0.0), the table row, the costs
    summed over the joints left to right (errors of every size from 1e-9 rad to past the cap),
    the terminal cost of a termination and the truncation."""
    rng = np.random.default_rng(70410)
    n, horizon, dt, length = 3000, 50, 0.005, 60
    res = np.array(PlantConfig().encoder_resolution)
    q = rng.uniform(-1.0, 1.0, size=(n, 3))
    q[:200] = (rng.integers(-2000, 2000, size=(200, 3)) + 0.5) * res  # half counts
    q[200:210] = -0.0
    noise_counts = np.where(rng.uniform(size=n) < 0.3, rng.uniform(0.1, 2.0, size=n), 0.0)
    noise_counts[200:205] = 0.0
    noise = noise_counts[:, None] * rng.standard_normal((n, 3))
    tables = _tables_of(REFERENCES[:3], horizon, dt)
    tables[:, :, :3] = q[:1] + rng.normal(size=(3, horizon + 1, 3)) * 10.0 ** rng.uniform(
        -9, 0, size=(3, horizon + 1, 1)
    )  # references near q: errors of every size
    slot = rng.integers(0, 3, size=n)
    steps = rng.integers(0, horizon + 1, size=n)
    code = np.where(rng.uniform(size=n) < 0.1, rng.integers(1, 4, size=n), 0).astype(np.int8)
    tau = rng.uniform(-0.4, 0.4, size=(n, 3))
    q[210:] = tables[slot[210:], steps[210:], :3] + rng.normal(size=(n - 210, 3)) * 10.0 ** (
        rng.uniform(-9, 0, size=(n - 210, 1))
    )

    counts = q / res
    noisy = noise_counts > 0
    counts[noisy] += noise[noisy]
    ref = tables[slot, steps]
    error = q - ref[:, :3]
    squares = error * error
    tracking = np.minimum((squares[:, 0] + squares[:, 1] + squares[:, 2]) / ERROR_SCALE**2, CAP)
    weighted = tau * tau * WEIGHTS
    torque = weighted[:, 0] + weighted[:, 1] + weighted[:, 2]
    terminated = code != 0
    terminal = np.zeros(n)
    terminal[terminated] = np.maximum(length - steps[terminated], 0) * MAX_STEP_COST
    expected = {
        "q": q, "error": error, "tracking": tracking, "torque": torque,
        "reward": -(tracking + torque) - terminal, "terminal": terminal,
        "terminated": terminated, "truncated": (steps >= 40) & ~terminated,
    }  # fmt: skip
    assert 0 < np.count_nonzero(tracking == CAP) < n
    obs = np.full((n, 12), np.nan)
    out = _step_outputs_by_name(kernel, True, q, steps, code, slot, tables, noise_counts, noise,
                                quantize, tau, length, 40, obs)  # fmt: skip
    np.testing.assert_array_equal(obs[:, :3], (np.rint(counts) if quantize else counts) * res)
    assert np.signbit(obs[200:205, :3]).all()  # −0.0 read without noise stays −0.0
    np.testing.assert_array_equal(obs[:, 3:], ref)
    assert out["ended"] == np.count_nonzero(terminated)
    for key, value in expected.items():
        np.testing.assert_array_equal(out[key], value, err_msg=key)
    # no episode length: nothing is truncated
    out = _step_outputs_by_name(kernel, True, q, steps, code, slot, tables, noise_counts, noise,
                                quantize, tau, length, -1, obs)  # fmt: skip
    assert not out["truncated"].any()
    # without observing: the given observation's reference (here: the one just written)
    given = obs.copy()
    out = _step_outputs_by_name(kernel, False, q, steps, code, slot, tables[:, :1], noise_counts,
                                noise, quantize, tau, length, 40, obs)  # fmt: skip
    np.testing.assert_array_equal(obs, given)
    np.testing.assert_array_equal(out["reward"], expected["reward"])
    # one env past the tables' horizon: −1, and nothing written
    late = steps.copy()
    late[17] = horizon + 1
    obs[:] = np.nan
    out = _step_outputs_by_name(kernel, True, q, late, code, slot, tables, noise_counts, noise,
                                quantize, tau, length, 40, obs)  # fmt: skip
    assert out["ended"] == -1
    assert np.isnan(obs).all()


def test_reference_tables_keep_every_envs_rows_through_growth_and_eviction() -> None:
    """Envs' rows are their reference's table rows (computed independently) and beyond the
    horizon the closed form, while new references grow the stack and unused ones are evicted
    (more references than MAX_CACHED, envs keeping theirs meanwhile)."""
    horizon, dt = 40, 0.005
    tables = ReferenceTables(3, dt, horizon)
    kept = [REFERENCES[0], REFERENCES[1]]
    tables.set(1, kept[0])
    tables.set(2, kept[1])
    rng = np.random.default_rng(70420)
    for j in range(3 * ReferenceTables.MAX_CACHED):
        ref = Sinusoid(amplitude=[0.1 + 0.01 * j, 0.2, 0.1], frequency_hz=[1.0, 0.5, 0.25])
        tables.set(0, ref)
        owners = [ref, *kept]
        steps = rng.integers(0, horizon + 1, size=3)
        rows = zip(owners, steps, strict=True)
        want = np.array([_tables_of([r], horizon, dt)[0, s] for r, s in rows])
        np.testing.assert_array_equal(tables.lookup(steps), want)
        np.testing.assert_array_equal(tables.lookup(steps[1:], np.array([1, 2])), want[1:])
        assert len(tables.stack) <= 2 * ReferenceTables.MAX_CACHED
    steps = np.array([horizon + 7, 3, horizon + 1])
    rows = tables.lookup(steps)
    np.testing.assert_array_equal(rows[1], _tables_of([kept[0]], horizon, dt)[0, 3])
    for i in (0, 2):
        owner = ref if i == 0 else kept[1]
        beyond = np.concatenate(owner(steps[i : i + 1] * dt), axis=-1)[0]
        np.testing.assert_array_equal(rows[i], beyond)


def test_an_episode_without_length_steps_past_the_tables_on_the_closed_forms() -> None:
    """duration=None tabulates 60 s of reference; later steps read the closed form. Under PD
    control (no termination), the observation's reference part, the error and the reward past
    12000 steps are those of the closed form at k·dt."""
    import gymnasium as gym

    from phantom_mmac.policies import make_policy

    env = gym.make("PhantomTracking-v1", duration=None, disable_env_checker=True)
    core = env.unwrapped.core
    horizon, dt = core.references.horizon, core.plant.config.dt
    policy = make_policy("pd")
    obs, _ = env.reset(seed=70430)
    reference = core.references._references[0]
    for k in range(1, horizon + 6):
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        if k >= horizon - 1:
            want = np.concatenate(reference(np.array([k]) * dt), axis=-1)[0]
            np.testing.assert_allclose(obs[3:], want, rtol=0, atol=1e-15)
            np.testing.assert_array_equal(info["tracking_error"], info["q"] - obs[3:6])
            e = info["tracking_error"]
            cost = min((e[0] ** 2 + e[1] ** 2 + e[2] ** 2) / ERROR_SCALE**2, CAP)
            assert reward == -(cost + info["torque_cost"])
    assert core.plant.steps[0] > horizon
