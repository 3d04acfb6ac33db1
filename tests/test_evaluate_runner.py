"""runner.play / run_scenario_run: paired seeds, reproducibility, trace format, divergence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.evaluate import runner
from phantom_mmac.evaluate.metrics import METRICS
from phantom_mmac.evaluate.scenarios import (
    PAPER_STATE_FEEDBACK,
    RANDOMIZED,
    SCENARIOS,
    PolicyRun,
    default_run,
)
from phantom_mmac.policies.registry import POLICY_NAMES

SEEDS = [0, 1, 2]
DT = 0.005


@pytest.fixture(scope="module")
def randomized():
    return dataclasses.replace(RANDOMIZED, duration=1.0)


@pytest.fixture(scope="module")
def randomized_plays(randomized):
    return {
        name: runner.play(randomized, default_run(name), SEEDS) for name in ("pd", "mm_instant_ofb")
    }


def test_trace_shapes_follow_the_documented_format(randomized_plays):
    tr, reasons = randomized_plays["mm_instant_ofb"]
    steps = 200
    assert tr["t"].shape == (steps,)
    np.testing.assert_allclose(tr["t"], np.arange(1, steps + 1) * DT)
    for key, shape in {
        "error": (3, steps, 3),
        "q": (3, steps, 3),
        "tau": (3, steps, 3),
        "theta": (3, steps, 8),
        "theta_hat": (3, steps, 8),
        "switch_count": (3, steps),
        "valid": (3, steps),
    }.items():
        assert tr[key].shape == shape, key
    np.testing.assert_allclose(tr["tau_max"], [0.38, 0.32, 0.32])
    assert reasons == ["", "", ""] and tr["valid"].all()
    assert np.isfinite(tr["theta_hat"]).all()  # an adaptive policy reports its estimate
    assert (np.abs(tr["tau"]) <= tr["tau_max"] + 1e-12).all()
    np.testing.assert_allclose(tr["error"], tr["q"] - tr["q_des"], atol=1e-12)
    assert (np.diff(tr["switch_count"], axis=1) >= 0).all()  # cumulative


def test_paired_seeds_give_identical_plants_across_policies(randomized_plays):
    (a, _), (b, _) = randomized_plays["pd"], randomized_plays["mm_instant_ofb"]
    np.testing.assert_array_equal(a["theta"][:, 0], b["theta"][:, 0])
    # the plant's theta (payload steps included) never depends on the policy
    np.testing.assert_array_equal(a["theta"], b["theta"])
    # and the seeds draw different plants
    assert not np.array_equal(a["theta"][0, 0], a["theta"][1, 0])
    assert not np.array_equal(a["theta"][1, 0], a["theta"][2, 0])
    assert not np.allclose(a["theta"][0, 0], NOMINAL_THETA)
    # the policies differ, so the torques do
    assert not np.allclose(a["tau"], b["tau"])


def test_repeat_run_is_bit_for_bit_reproducible(randomized):
    run = default_run("mm_instant_ofb")
    first = runner.run_scenario_run(randomized, run, SEEDS)
    second = runner.run_scenario_run(randomized, run, SEEDS)
    assert first.seeds == second.seeds == SEEDS
    assert set(first.metrics) == set(METRICS)
    for name in METRICS:
        np.testing.assert_array_equal(first.metrics[name], second.metrics[name], err_msg=name)
    assert first.termination_reasons == second.termination_reasons
    assert first.traces == {}  # the randomized scenario keeps no traces


def test_seed_subset_plays_the_same_episode():
    sc = dataclasses.replace(RANDOMIZED, duration=0.5)
    run = default_run("cac")
    whole, _ = runner.play(sc, run, [0, 1, 2])
    alone, _ = runner.play(sc, run, [2])
    for key in ("error", "tau", "theta", "theta_hat", "valid"):
        np.testing.assert_array_equal(whole[key][2:], alone[key], err_msg=key)


def test_run_scenario_run_batches_and_keeps_traces(monkeypatch):
    monkeypatch.setattr(runner, "MAX_BATCH", 2)
    sc = dataclasses.replace(PAPER_STATE_FEEDBACK, duration=0.25)
    res = runner.run_scenario_run(sc, PolicyRun("pd", "pd"), [0, 1, 2], keep_traces=1)
    assert res.seeds == [0, 1, 2]
    for name, (per_joint, _, _) in METRICS.items():
        assert res.metrics[name].shape == ((3, 3) if per_joint else (3,)), name
    assert res.traces["error"].shape == (1, 50, 3)
    assert res.traces["error"].dtype == np.float32
    assert res.traces["valid"].dtype == bool
    assert res.traces["t"].shape == (50,)


def _runaway(duration: float):
    """A plant that starts above the 50 rad/s speed limit: the env terminates on step 0."""
    return dataclasses.replace(
        PAPER_STATE_FEEDBACK,
        duration=duration,
        reset_options={"initial_state": {"q": [0.0, 0.0, 0.0], "dq": [60.0, 0.0, 0.0]}},
    )


def test_env_divergence_is_recorded():
    res = runner.run_scenario_run(_runaway(0.05), PolicyRun("pd", "pd"), [0])
    assert res.termination_reasons == ["runaway_speed"]
    assert res.metrics["diverged"][0] == 1.0
    assert res.metrics["diverged_time"][0] <= 2 * DT


class _NaNAfter:
    """A policy that outputs NaN for env 0 from step ``k`` on (zero torque otherwise)."""

    def __init__(self, k):
        self.k, self.step = k, 0

    def predict(self, obs, episode_start=None, deterministic=True):
        action = np.zeros((obs.shape[0], 3))
        if self.step >= self.k:
            action[0] = np.nan
        self.step += 1
        return action, None


def test_non_finite_controller_output_is_a_divergence_of_that_env_only(monkeypatch):
    monkeypatch.setattr(runner, "build_policy", lambda run, dt: _NaNAfter(30))
    sc = dataclasses.replace(PAPER_STATE_FEEDBACK, duration=0.25)
    tr, reasons = runner.play(sc, PolicyRun("pd", "pd"), [0, 1])
    assert reasons == ["controller_non_finite", ""]
    assert tr["valid"][0, :30].all() and not tr["valid"][0, 30:].any()
    assert tr["valid"][1].all()
    res = runner.run_scenario_run(sc, PolicyRun("pd", "pd"), [0, 1])
    np.testing.assert_array_equal(res.metrics["diverged"], [1.0, 0.0])


def test_divergence_on_the_last_step_is_flagged():
    res = runner.run_scenario_run(_runaway(DT), PolicyRun("pd", "pd"), [0])  # a one-step episode
    assert res.termination_reasons == ["runaway_speed"]
    assert res.metrics["diverged"][0] == 1.0


def test_diverged_time_is_when_the_env_terminated():
    res = runner.run_scenario_run(_runaway(0.05), PolicyRun("pd", "pd"), [0])
    assert res.metrics["diverged_time"][0] == pytest.approx(DT)


def test_every_scenario_names_known_policies_and_unique_labels():
    for sc in SCENARIOS.values():
        labels = [r.label for r in sc.runs]
        assert len(labels) == len(set(labels)), sc.name
        assert all(r.policy in POLICY_NAMES for r in sc.runs), sc.name


@pytest.mark.parametrize("name", [r.label for r in RANDOMIZED.runs])
def test_an_episodes_metrics_do_not_depend_on_its_batch(monkeypatch, name):
    """Every fixed policy of ``randomized``: 260 plants played in one batch (over the parallel
    threshold of the plant and of Algorithm 2's step) and in batches of 128, 128 and 4 (serial)
    give every metric of every episode to the bit; so do 5 plants one at a time and together.
    The runner's batch size (MAX_BATCH) is a memory and speed choice, never a result."""
    run = next(r for r in RANDOMIZED.runs if r.label == name)
    # θ_LS from 0.3 s: by 0.5 s every switching policy but the identified gate (which waits
    # longer) has switched in nearly every env
    sc = dataclasses.replace(RANDOMIZED, duration=0.5)
    seeds = list(range(71000, 71260))

    def metrics(batch: int, plants: list[int]) -> dict[str, np.ndarray]:
        monkeypatch.setattr(runner, "MAX_BATCH", batch)
        return runner.run_scenario_run(sc, run, plants, keep_traces=0).metrics

    for (big, small), plants in (((512, 128), seeds), ((5, 1), seeds[:5])):
        together, apart = metrics(big, plants), metrics(small, plants)
        assert together.keys() == apart.keys()
        for key in together:
            np.testing.assert_array_equal(together[key], apart[key], err_msg=key)


class _PublicOnly:
    """A policy seen only through ``predict`` and ``diagnostics``, as a plug-in is seen."""

    def __init__(self, policy):
        self._policy = policy

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self._policy.predict(obs, state, episode_start, deterministic)

    def diagnostics(self):
        return self._policy.diagnostics()


def _shipped_runs() -> list[PolicyRun]:
    from phantom_mmac.pretrained import rl_available, shipped_agents

    if not rl_available():
        return []
    agents = {kind: path for kind, path in shipped_agents()}  # one agent of each task
    return [PolicyRun(path.stem, kind, model_path=str(path)) for kind, path in agents.items()]


@pytest.mark.parametrize(
    "run", [default_run(name) for name in POLICY_NAMES] + _shipped_runs(), ids=lambda r: r.label
)
def test_the_recorded_internals_are_those_of_the_public_diagnostics(monkeypatch, run):
    """The runner records a policy's ``recorded_diagnostics`` (its arrays, no copies): the
    traces equal, to the bit, those recorded through ``predict`` and ``diagnostics`` alone,
    with switches made and θ_LS available (``theta_ls_since``) within the half second."""
    sc = dataclasses.replace(RANDOMIZED, duration=0.5)
    direct, _ = runner.play(sc, run, SEEDS)
    build = runner.build_policy
    monkeypatch.setattr(runner, "build_policy", lambda r, dt: _PublicOnly(build(r, dt)))
    public, _ = runner.play(sc, run, SEEDS)
    assert direct.keys() == public.keys()
    for key in direct.keys() - {"gamma"}:  # Γ is read off the policy's law, which _PublicOnly hides
        np.testing.assert_array_equal(direct[key], public[key], err_msg=key)
    if run.policy.startswith("mm_"):  # the supervisors' entries are there to be compared
        assert (direct["switch_count"][:, -1] > 0).all()
        assert (direct["active_candidate"] >= 0).any()
    if run.policy.startswith(("mm_instant", "mm_robust")):
        assert np.isfinite(direct["theta_ls_since"]).all()
