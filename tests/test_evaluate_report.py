"""report.py on hand-made results: summary.csv, summary.json, the claims table."""

from __future__ import annotations

import csv
import io
import json

import jsonschema
import numpy as np
import pytest

from phantom_mmac.evaluate import report
from phantom_mmac.evaluate.claims import SETTINGS_LEGEND, evaluate_claims
from phantom_mmac.evaluate.metrics import METRICS
from phantom_mmac.evaluate.runner import RunResult
from phantom_mmac.evaluate.scenarios import PAPER_STATE_FEEDBACK
from phantom_mmac.evaluate.statistics import change_text, interval_text

# ---------------------------------------------------------------- hand-made results


def _result(label, seeds, value):
    n = len(seeds)
    metrics = {
        name: np.full((n, 3), value) if per_joint else np.full(n, value)
        for name, (per_joint, _, _) in METRICS.items()
    }
    metrics["mean_dwell"] = np.full(n, np.nan)  # fewer than 2 switches
    metrics["rms_error"] = np.array([[value, 2 * value, 3 * value]] * n)
    return RunResult(
        scenario="paper_state_feedback",
        label=label,
        seeds=list(seeds),
        metrics=metrics,
        traces={},
        termination_reasons=[""] * n,
        wall_time=0.5,
    )


@pytest.fixture()
def results():
    return [_result("cac", [0, 1], 0.2), _result("mm_instant", [0, 1], 0.1)]


def test_summary_csv_has_a_row_per_episode_and_per_joint_columns(results):
    rows = list(csv.reader(io.StringIO(report.summary_csv(results))))
    header, body = rows[0], rows[1:]
    assert header[:3] == ["scenario", "run", "seed"]
    for name, (per_joint, _, _) in METRICS.items():
        if per_joint:
            i = header.index(f"{name}_1")
            assert header[i : i + 3] == [f"{name}_1", f"{name}_2", f"{name}_3"]
            assert name not in header
        else:
            assert name in header
    assert len(header) == 3 + sum(3 if pj else 1 for pj, _, _ in METRICS.values())
    assert [(r[0], r[1], r[2]) for r in body] == [
        ("paper_state_feedback", "cac", "0"),
        ("paper_state_feedback", "cac", "1"),
        ("paper_state_feedback", "mm_instant", "0"),
        ("paper_state_feedback", "mm_instant", "1"),
    ]
    row = dict(zip(header, body[2], strict=True))
    assert [float(row[f"rms_error_{j}"]) for j in (1, 2, 3)] == [0.1, 0.2, pytest.approx(0.3)]
    assert float(row["effort"]) == 0.1
    assert row["mean_dwell"] == "nan"


def test_summary_json_validates_and_is_strict_json(results):
    claims = evaluate_claims({"paper_state_feedback": {r.label: r.metrics for r in results}})
    sc = PAPER_STATE_FEEDBACK
    config = {
        "command": "x",
        "scenarios": [sc.describe()],
        "seeds": {sc.name: [0, 1]},
        "workers": 1,
    }
    doc = report.build_summary([sc], results, claims, config)
    schema = json.loads(report.SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)
    json.dumps(doc, allow_nan=False)
    run = doc["scenarios"]["paper_state_feedback"]["runs"]["mm_instant"]
    assert run["metrics"]["mean_dwell"]["mean"] is None
    assert run["metrics"]["rms_error"]["mean"] == pytest.approx([0.1, 0.2, 0.3])
    assert run["metrics"]["effort"]["per_episode"] == [0.1, 0.1]
    assert run["n_episodes"] == 2
    verdicts = {c["number"]: c["verdict"] for c in doc["claims"]}
    assert verdicts[1] == verdicts[2] == "reproduced"  # 0.1 against 0.2 on both seeds
    assert verdicts[3] == "not evaluated"


def test_schema_rejects_a_broken_summary(results):
    sc = PAPER_STATE_FEEDBACK
    config = {"command": "x", "scenarios": [], "seeds": {}, "workers": 1}
    doc = report.build_summary([sc], results, evaluate_claims({}), config)
    schema = json.loads(report.SCHEMA_PATH.read_text())
    bad = json.loads(json.dumps(doc))
    bad["claims"][0]["verdict"] = "sort of"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
    bad = json.loads(json.dumps(doc))
    bad["scenarios"]["paper_state_feedback"]["runs"]["cac"]["metrics"]["effort"]["mean"] = "x"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_claims_table_has_nine_rows_and_the_settings_legend():
    table = report.claims_table(evaluate_claims({}))
    lines = table.splitlines()
    assert len(lines) == 2 + 9 + 2
    for number, line in enumerate(lines[2:11], start=1):
        assert line.startswith(f"| {number} |") and line.endswith("| **not evaluated** |")
        assert "(setting: " in line  # the paper's setting, even when it was not run
    assert lines[-1] == SETTINGS_LEGEND


def test_claims_table_shows_each_setting_and_joints_that_disagree():
    # claim 1: joint 1 of mm_instant 20 % worse than CAC's, joints 2 and 3 much better
    a = {n: np.tile([0.6, 0.1, 0.2], (2, 1)) for n in ("rms_error_transient",
                                                        "peak_error_transient")}
    b = {n: np.tile([0.5, 0.9, 0.9], (2, 1)) for n in a}
    metrics = {"paper_state_feedback": {"mm_instant": a, "cac": b}}
    filled = {
        name: np.ones((2, 3)) if per_joint else np.zeros(2)
        for name, (per_joint, _, _) in METRICS.items()
    }
    metrics = {sc: {k: {**filled, **v} for k, v in runs.items()} for sc, runs in metrics.items()}
    (row,) = [ln for ln in report.claims_table(evaluate_claims(metrics)).splitlines()
              if ln.startswith("| 1 |")]  # fmt: skip
    assert "*nominal plant, state feedback, gate=wellposed* (the paper's setting)" in row
    # worst joint 0.6 vs 0.9 rad: -33 % on both seeds (an interval of one point; the signed-rank
    # test of two equal signs: p = 2/4), but joint 1 is +20 %: shown, and the claim fails
    assert ("RMS e, 1st period, worst joint 0.6 vs 0.9 rad (33 % lower [33 % lower to 33 % "
            "lower], p = 0.5, ") in row
    assert ("[per joint: j1 20 % higher [20 % higher to 20 % higher], j2 89 % lower [89 % lower "
            "to 89 % lower], j3 78 % lower [78 % lower to 78 % lower]]") in row
    assert row.endswith("| **not reproduced** |")  # and the old rule agrees: no "(old rule"


def test_claims_table_names_the_old_rules_verdict_where_it_differs():
    # claim 1 on ten seeds, every one smaller: half by 1 %, half by 12 % (the mean 6.5 %)
    b = np.linspace(1.0, 2.0, 10)
    r = np.tile([-0.01, -0.12], 5)
    a = {n: np.outer(b * (1 + r), np.ones(3)) for n in ("rms_error_transient",
                                                         "peak_error_transient")}  # fmt: skip
    filled = {
        name: np.ones((10, 3)) if per_joint else np.zeros(10)
        for name, (per_joint, _, _) in METRICS.items()
    }
    cac = {n: np.outer(b, np.ones(3)) for n in a}
    runs = {"mm_instant": {**filled, **a}, "cac": {**filled, **cac}}
    (row,) = [ln for ln in report.claims_table(evaluate_claims({"paper_state_feedback": runs}))
              .splitlines() if ln.startswith("| 1 |")]  # fmt: skip
    assert row.endswith("| **not reproduced** (old rule: reproduced) |")
    # the interval of a direct bootstrap (seed 0, 10 000 resamples); p of ten negative
    # differences: 2 / 2^10
    draws = np.random.default_rng(0).integers(0, 10, size=(10_000, 10))
    lo, hi = np.quantile(r[draws].mean(axis=1), [0.025, 0.975])
    assert -0.11 < lo < -0.095 and -0.05 < hi < -0.01  # one decimal below 10 %
    text = f"(6.5 % lower {interval_text(lo, hi)}, p = {2 / 2**10:.2g}, 10/10"
    assert text in row


@pytest.mark.parametrize(
    ("x", "text"),
    [(-0.0453, "4.5 % lower"), (0.05, "5.0 % higher"), (-0.0949, "9.5 % lower"),
     (0.0999, "10 % higher"), (-0.36, "36 % lower"), (None, "n/a"), (float("nan"), "n/a")],
)  # fmt: skip
def test_changes_have_one_decimal_below_ten_percent(x, text):
    assert change_text(x) == text


def test_scenario_table_means_use_the_max_joint(results):
    table = report.scenario_table(results)
    lines = table.splitlines()
    assert len(lines) == 2 + 2
    cells = [c.strip() for c in lines[3].strip("|").split("|")]
    assert cells[0] == "mm_instant"
    columns = [c[0] for c in report.TABLE_COLUMNS]
    assert cells[1 + columns.index("rms_error_norm")] == "0.1"
    assert cells[1 + columns.index("rms_error_transient")] == "0.1"


def test_epsilon_figure_points_come_from_the_runs_overrides(monkeypatch):
    """Each study run of observer_epsilon is one point (ε, peak error, unstable) of the curve
    of its (discretization, delay), read from its overrides and env options; a run the user
    added to the scenario is not part of the study."""
    from dataclasses import replace

    from phantom_mmac.evaluate.scenarios import EPSILONS, OBSERVER_EPSILON

    captured = {}
    monkeypatch.setattr(
        report.figures, "epsilon_figure", lambda points: captured.update(points) or b""
    )
    results = []
    for i, run in enumerate(OBSERVER_EPSILON.runs):
        r = replace(_result(run.label, [0], 0.001 * (i + 1)), scenario="observer_epsilon")
        r.metrics["diverged"][:] = i == 0  # the first run diverged: unstable
        results.append(r)
    results.append(replace(_result("my cac_ofb", [0], 9.0), scenario="observer_epsilon"))
    assert "observer_epsilon.png" in report.make_figures(results)
    settings = [f"{d}, delay={k}" for d in ("euler", "exact") for k in (0, 1)]
    assert list(captured) == settings
    for s, setting in enumerate(settings):
        first = s * len(EPSILONS)  # the study's order: discretization, delay, ε
        assert captured[setting] == [
            (eps, 0.001 * (first + j + 1), first + j == 0) for j, eps in enumerate(EPSILONS)
        ]


def test_the_oscillation_spectrum_reads_a_sines_amplitude():
    from phantom_mmac.evaluate.figures import _spectrum

    dt, t = 0.005, np.arange(4800) * 0.005  # 24 s: 5 Hz is bin 120
    f, amplitude = _spectrum(0.3 * np.sin(2 * np.pi * 5.0 * t) + 0.01, dt)
    peak = int(np.argmax(amplitude))
    assert f[peak] == pytest.approx(5.0)
    assert amplitude[peak] == pytest.approx(0.3, rel=1e-3)  # the Hann window's coherent gain


def test_figures_include_the_oscillation_figure_of_the_observer_pair(monkeypatch):
    from phantom_mmac.evaluate.runner import RunResult

    for other in ("tracking_figure", "parameter_figure"):  # drawn elsewhere, and slow
        monkeypatch.setattr(report.figures, other, lambda *args: b"")

    steps = 400
    t = np.arange(1, steps + 1) * 0.005
    e = 0.01 * np.sin(2 * np.pi * t)[None, :, None] * np.ones((1, 1, 3))
    traces = {"t": t, "error": e, "q_des": e, "tau": e, "valid": np.ones((1, steps), bool)}
    results = [RunResult("paper_output_feedback", label, [0], {}, traces, [""], 0.0)
               for label in ("cac_ofb", "mm_instant_ofb")]  # fmt: skip
    png = report.make_figures(results)["oscillation_paper_output_feedback.png"]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
