"""The shortcuts of a reset give the numbers of the long way: cached defaults, lazily made
random streams and the cached start of a reference (see docs/architecture.md, "Where the time
goes")."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac.envs.core import (
    ERROR_SCALE,
    TORQUE_WEIGHT,
    ReferenceTables,
    _observe_and_score,
    _step_costs,
)
from phantom_mmac.envs.dynamics import PhantomParameters, point_mass_theta
from phantom_mmac.envs.episode import EpisodeFactory, PlantRandomization, _child
from phantom_mmac.envs.plant import PlantConfig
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


def test_step_costs_equal_the_numpy_formulas_bit_for_bit() -> None:
    """The fused reward pass gives what np.einsum gave (the previous code), errors of every
    size from 1e-9 rad to past the cap included."""
    rng = np.random.default_rng(70400)
    n = 20000
    q = rng.uniform(-1.0, 1.0, size=(n, 3))
    ref = q[:, [0, 1, 2, 0, 1, 2, 0, 1, 2]] + rng.normal(size=(n, 9)) * 10.0 ** rng.uniform(
        -9, 0, size=(n, 1)
    )
    tau = rng.uniform(-0.4, 0.4, size=(n, 3))
    weights = TORQUE_WEIGHT / np.array([0.38, 0.32, 0.32]) ** 2
    cap = 3 * (0.25 / ERROR_SCALE) ** 2
    out = np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n)
    _step_costs(q, ref, tau, weights, ERROR_SCALE**2, cap, *out)
    error = q - ref[:, :3]
    tracking = np.minimum(np.einsum("ij,ij->i", error, error) / ERROR_SCALE**2, cap)
    torque = np.einsum("ij,ij,j->i", tau, tau, weights)
    assert 0 < np.count_nonzero(tracking == cap) < n
    np.testing.assert_array_equal(out[0], error)
    np.testing.assert_array_equal(out[1], tracking)
    np.testing.assert_array_equal(out[2], torque)
    np.testing.assert_array_equal(out[3], -(tracking + torque))


def _tables_of(references, horizon: int, dt: float) -> np.ndarray:
    """The reference tables as the step reads them, computed here: rows k·dt, k ≤ horizon."""
    t = np.arange(horizon + 1) * dt
    return np.stack([np.concatenate(r(t), axis=-1) for r in references])


@pytest.mark.parametrize("quantize", [True, False])
def test_observe_and_score_equals_the_numpy_formulas_bit_for_bit(quantize: bool) -> None:
    """The fused observation and reward pass of a step is the encoder formula
    rint(q / res + noise) · res, the table row and the costs of _step_costs, to the bit: angles
    on exact half counts (rounded to even) and −0.0 included; noise added only where an env
    has noise (−0.0 stays −0.0 without)."""
    rng = np.random.default_rng(70410)
    n, horizon, dt = 3000, 50, 0.005
    res = np.array(PlantConfig().encoder_resolution)
    q = rng.uniform(-1.0, 1.0, size=(n, 3))
    q[:200] = (rng.integers(-2000, 2000, size=(200, 3)) + 0.5) * res  # half counts
    q[200:210] = -0.0
    noise_counts = np.where(rng.uniform(size=n) < 0.3, rng.uniform(0.1, 2.0, size=n), 0.0)
    noise_counts[200:205] = 0.0
    noise = noise_counts[:, None] * rng.standard_normal((n, 3))
    tables = _tables_of(REFERENCES[:3], horizon, dt)
    slot = rng.integers(0, 3, size=n)
    steps = rng.integers(0, horizon + 1, size=n)
    tau = rng.uniform(-0.4, 0.4, size=(n, 3))
    weights = TORQUE_WEIGHT / np.array([0.38, 0.32, 0.32]) ** 2
    cap = 3 * (0.25 / ERROR_SCALE) ** 2
    obs = np.full((n, 12), np.nan)
    out = np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n)
    assert _observe_and_score(
        q, steps, slot, tables, res, noise_counts, noise, quantize, obs, tau, weights,
        ERROR_SCALE**2, cap, *out,
    )  # fmt: skip
    counts = q / res
    noisy = noise_counts > 0
    counts[noisy] += noise[noisy]
    expected = (np.rint(counts) if quantize else counts) * res
    np.testing.assert_array_equal(obs[:, :3], expected)
    assert np.signbit(obs[200:205, :3]).all()  # −0.0 read without noise stays −0.0
    np.testing.assert_array_equal(obs[:, 3:], tables[slot, steps])
    costs = np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n)
    _step_costs(q, tables[slot, steps], tau, weights, ERROR_SCALE**2, cap, *costs)
    for got, want in zip(out, costs, strict=True):
        np.testing.assert_array_equal(got, want)
    # one env past the tables' horizon: False, and nothing written
    steps[17] = horizon + 1
    obs[:] = np.nan
    assert not _observe_and_score(
        q, steps, slot, tables, res, noise_counts, noise, quantize, obs, tau, weights,
        ERROR_SCALE**2, cap, *out,
    )  # fmt: skip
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
