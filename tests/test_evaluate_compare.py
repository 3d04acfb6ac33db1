"""evaluate.compare: the same numbers as the runner, plug-ins of every kind, errors before any
episode, failures that end only their own runs, the run folder."""

from __future__ import annotations

import dataclasses
import json

import byo_plugins
import numpy as np
import pytest

from phantom_mmac.evaluate import PolicySpecError, compare, orchestrate, runner
from phantom_mmac.evaluate.metrics import METRICS
from phantom_mmac.evaluate.report import SCHEMA_PATH
from phantom_mmac.evaluate.scenarios import RANDOMIZED, default_run
from phantom_mmac.evaluate.statistics import compare_paired

DURATION = 0.25  # s: 50 control steps, past byo_plugins.FAIL_STEP
SEEDS = 3
SHORT = dataclasses.replace(RANDOMIZED, duration=DURATION)


@pytest.fixture(scope="module")
def played():
    return compare(
        {
            "pd": "pd",
            "spring": "byo_plugins:Spring",
            "stiff": byo_plugins.stiff_spring,
            "live": byo_plugins.Spring(),
        },
        seeds=SEEDS,
        duration=DURATION,
    )


def test_a_built_in_name_gives_the_runners_numbers(played):
    seeds = SHORT.seeds(SEEDS)
    assert played.seeds == seeds == [RANDOMIZED.seed_base + i for i in range(SEEDS)]
    direct = runner.run_scenario_run(SHORT, default_run("pd"), seeds)
    for name in METRICS:
        np.testing.assert_array_equal(played.result("pd").metrics[name], direct.metrics[name])


def test_an_import_path_a_factory_and_an_object_of_one_policy_agree(played):
    """``byo_plugins:Spring`` and ``Spring()`` are one controller; the stiff one is another."""
    a, b = played.result("spring").metrics, played.result("live").metrics
    for name in METRICS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert not np.array_equal(a["effort"], played.result("stiff").metrics["effort"])
    assert played.labels == ["pd", "spring", "stiff", "live"]
    assert played.failures == {}


def test_episodes_are_plain_rows_of_the_results(played):
    rows = played.episodes
    assert len(rows) == 4 * SEEDS
    assert [(r["policy"], r["seed"]) for r in rows[:SEEDS]] == [("pd", s) for s in played.seeds]
    json.dumps(rows, allow_nan=True)  # plain Python: lists, floats, strings
    second = rows[SEEDS + 1]  # spring, second seed
    assert second["rms_error"] == played.result("spring").metrics["rms_error"][1].tolist()
    assert second["effort"] == float(played.result("spring").metrics["effort"][1])
    assert second["termination_reason"] == ""


def test_summary_means_and_the_paired_statistics(played):
    effort = played.result("stiff").metrics["effort"]
    assert played.summary["stiff"]["effort"] == pytest.approx(float(np.mean(effort)), rel=1e-15)
    assert "| stiff |" in played.table
    got = played.paired("stiff", "spring", "peak_error", n_resamples=500, seed=3)
    worst = {k: played.result(k).metrics["peak_error"].max(axis=1) for k in ("stiff", "spring")}
    want = compare_paired(worst["stiff"], worst["spring"], n_resamples=500, seed=3)
    assert got.ci == want.ci and got.p_value == want.p_value
    np.testing.assert_array_equal(got.relative_difference, want.relative_difference)


def test_claims_apply_only_to_the_papers_labels(played):
    assert played.claims == []


def _no_episode(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("an episode ran")

    monkeypatch.setattr(orchestrate, "run_all", refuse)


@pytest.mark.parametrize(
    ("policy", "cause"),
    [
        ("byo_plugins:raising_factory", "OSError: no such device"),
        (byo_plugins.raising_factory, "OSError: no such device"),
        ("byo_plugins:no_predict", "built a object, which has no predict()"),
        ("no_such_module_here:thing", "ModuleNotFoundError: No module named 'no_such_module_here'"),
        ("byo_plugins:Missing", "AttributeError: module 'byo_plugins' has no attribute 'Missing'"),
        ("nonsense", "unknown policy; expected a built-in name (pd, "),
        ("residual:/no/such/model.zip", "no model file /no/such/model.zip"),
        ("sb3:a2c:/x.zip", "expected sb3:ALGO:PATH with ALGO one of"),
        (42, "expected a spec, a policy with predict() or a factory, got int"),
    ],
)
def test_a_bad_policy_is_one_line_before_any_episode(monkeypatch, policy, cause):
    _no_episode(monkeypatch)
    with pytest.raises(PolicySpecError) as caught:
        compare({"pd": "pd", "mine": policy}, seeds=1, duration=DURATION)
    message = str(caught.value)
    assert "\n" not in message and cause in message
    named = policy if isinstance(policy, str) else "mine"
    assert message.startswith(f"policy {named}: ")
    assert isinstance(caught.value, ValueError)


def test_a_policy_that_fails_mid_run_ends_only_its_own_episodes():
    seeds = 3
    alone = compare({"spring": "byo_plugins:Spring"}, seeds=seeds, duration=DURATION)
    both = compare(
        {
            "spring": "byo_plugins:Spring",
            "raises": "byo_plugins:FailsAtStep",
            "nan": byo_plugins.NaNForEnv1,
        },
        seeds=seeds,
        duration=DURATION,
    )
    for name in METRICS:  # the others' results as without the failing ones
        np.testing.assert_array_equal(
            both.result("spring").metrics[name], alone.result("spring").metrics[name]
        )
    reason = "policy_error: RuntimeError: the plug-in broke"
    assert both.result("raises").termination_reasons == [reason] * seeds
    assert both.result("nan").termination_reasons == ["", "controller_non_finite", ""]
    assert both.failures == {"raises": reason, "nan": "controller_non_finite"}
    np.testing.assert_array_equal(both.result("raises").metrics["diverged"], np.ones(seeds))
    # the steps played before the failure: their samples count, the rest do not
    runs = {"raises": both.result("raises"), "spring": both.result("spring")}
    assert np.all(runs["raises"].metrics["effort"] < runs["spring"].metrics["effort"])
    assert np.isfinite(runs["raises"].metrics["rms_error_norm"]).all()


def test_workers_play_specs_and_factories_and_keep_live_objects_here(monkeypatch):
    where = {}
    real = orchestrate.run_all

    def spy(scenarios, n_seeds, workers, quiet, *args, **kwargs):
        for r in scenarios[0].runs:
            where[r.label] = workers
        return real(scenarios, n_seeds, workers, quiet, *args, **kwargs)

    monkeypatch.setattr(orchestrate, "run_all", spy)
    policies = {
        "spec": "byo_plugins:Spring",
        "factory": byo_plugins.stiff_spring,
        "live": byo_plugins.Spring(),
        "lambda": lambda: byo_plugins.Spring(),
    }
    pooled = compare(policies, seeds=2, duration=DURATION, workers=2)
    assert where == {"spec": 2, "factory": 2, "live": 1, "lambda": 1}
    here = compare(policies, seeds=2, duration=DURATION, workers=1)
    for label in policies:
        for name in METRICS:
            np.testing.assert_array_equal(
                pooled.result(label).metrics[name], here.result(label).metrics[name]
            )


def test_out_writes_a_run_folder_that_follows_the_schema(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    folder = tmp_path / "mine"
    c = compare(
        {"cac": "cac", "spring": byo_plugins.Spring()}, seeds=2, duration=DURATION, out=folder
    )
    assert c.run_folder == folder
    summary = json.loads((folder / "summary.json").read_text())
    jsonschema.validate(summary, json.loads(SCHEMA_PATH.read_text()))
    runs = summary["scenarios"]["randomized"]["runs"]
    assert runs["spring"]["policy"] == "spring" and runs["cac"]["policy"] == "cac"
    assert (
        runs["cac"]["metrics"]["effort"]["per_episode"]
        == c.result("cac").metrics["effort"].tolist()
    )
    assert (folder / "report.md").is_file() and (folder / "summary.csv").is_file()
    with pytest.raises(FileExistsError, match="not empty"):
        compare({"pd": "pd"}, seeds=1, duration=DURATION, out=folder)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"policies": {}}, "policies is empty"),
        ({"scenario": "nope"}, "unknown scenario 'nope'"),
        ({"seeds": 0}, "seeds must be a positive integer"),
        ({"workers": 0}, "workers must be a positive integer"),
        ({"duration": -1.0}, "duration must be > 0 s"),
    ],
)
def test_bad_arguments_are_refused(monkeypatch, kwargs, match):
    _no_episode(monkeypatch)
    with pytest.raises(ValueError, match=match):
        compare(**{"policies": {"pd": "pd"}, **kwargs})
