"""``phantom-mmac evaluate`` end to end: the run folder, workers, policy selection, bad input."""

from __future__ import annotations

import csv
import datetime
import json
import re
import struct
import subprocess
import sys
import types
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import phantom_mmac.cli as top_cli
from phantom_mmac._io import TMP_FILE_PATTERN
from phantom_mmac.evaluate import cli
from phantom_mmac.evaluate.metrics import METRICS, episode_metrics
from phantom_mmac.evaluate.report import SCHEMA_PATH
from phantom_mmac.evaluate.scenarios import SCENARIOS
from phantom_mmac.pretrained import rl_available, shipped_agents

REPO = Path(__file__).resolve().parents[1]
PAPER = ["--scenario", "paper_state_feedback", "--scenario", "paper_output_feedback"]
# with the rl extra installed, the shipped agents join the paper's experiment
SHIPPED = [path.stem for _, path in shipped_agents()] if rl_available() else []
LABELS = {
    "paper_state_feedback": [
        "pd",
        "computed_torque",
        "cac",
        "mm_instant",
        "mm_instant gate=identified",
        "mm_prerouted",
        "mm_robust",
    ]
    + SHIPPED,
    "paper_output_feedback": ["cac_ofb", "mm_instant_ofb", "mm_prerouted_ofb", "mm_robust_ofb"],
}
STEPS = 200  # 1 s at 5 ms


def _evaluate(out: Path, *extra: str, workers: str = "1", duration: str = "1") -> Path:
    argv = [*extra, "--duration", duration, "--workers", workers, "--quiet", "--out", str(out)]
    assert top_cli.main(["evaluate", *argv]) == 0
    (folder,) = list(out.iterdir())
    assert folder.name.startswith("run-")
    return folder


def _strict_json(path: Path):
    def no_constant(name):
        raise ValueError(f"non-JSON constant {name} in {path.name}")

    return json.loads(path.read_text(), parse_constant=no_constant)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    return _evaluate(tmp_path_factory.mktemp("w1"), *PAPER)


@pytest.fixture(scope="module")
def summary(run_folder):
    return _strict_json(run_folder / "summary.json")


def test_run_folder_has_every_output(run_folder):
    names = {p.name for p in run_folder.iterdir()}
    assert names == {"config.json", "summary.json", "summary.csv", "report.md", "traces", "figures"}
    leftovers = list(run_folder.rglob(TMP_FILE_PATTERN))
    assert leftovers == []


def test_summary_json_validates_against_the_schema(summary):
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(summary, schema, cls=jsonschema.Draft202012Validator)


def test_summary_json_content(summary, run_folder):
    assert set(summary["scenarios"]) == set(LABELS)
    for name, labels in LABELS.items():
        entry = summary["scenarios"][name]
        assert entry["seeds"] == [0]
        assert list(entry["runs"]) == labels
        for label, run in entry["runs"].items():
            assert run["label"] == label and run["n_episodes"] == 1
            assert run["termination_reasons"] == [""]
            assert set(run["metrics"]) == set(METRICS)
            for metric, (per_joint, _, _) in METRICS.items():
                stats = run["metrics"][metric]
                if per_joint:
                    assert len(stats["mean"]) == 3 and len(stats["per_episode"][0]) == 3
                assert stats["per_episode"] in ([stats["mean"]], [None])
            assert run["metrics"]["diverged"]["mean"] == 0.0
            assert run["metrics"]["effort"]["mean"] > 0
    assert set(summary["metrics"]) == set(METRICS)
    assert summary["config"] == _strict_json(run_folder / "config.json")
    assert summary["config"]["seeds"] == {"paper_state_feedback": [0], "paper_output_feedback": [0]}
    assert summary["config"]["workers"] == 1
    assert [s["duration"] for s in summary["config"]["scenarios"]] == [1.0, 1.0]
    verdicts = {c["number"]: c["verdict"] for c in summary["claims"]}
    assert sorted(verdicts) == list(range(1, 10))
    assert verdicts[5] == verdicts[6] == "not evaluated"  # their scenarios were not run
    assert all(verdicts[n] != "not evaluated" for n in (1, 2, 3, 4, 7))


def test_summary_csv_rows_match_summary_json(run_folder, summary):
    with open(run_folder / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == sum(len(v) for v in LABELS.values())  # scenario x run x seed
    assert [(r["scenario"], r["run"], r["seed"]) for r in rows] == [
        (sc, label, "0") for sc, labels in LABELS.items() for label in labels
    ]
    header = rows[0].keys()
    for name, (per_joint, _, _) in METRICS.items():
        wanted = [f"{name}_{j}" for j in (1, 2, 3)] if per_joint else [name]
        assert set(wanted) <= set(header), name
    for row in rows:
        run = summary["scenarios"][row["scenario"]]["runs"][row["run"]]
        for j in (1, 2, 3):
            expected = run["metrics"]["rms_error"]["per_episode"][0][j - 1]
            assert float(row[f"rms_error_{j}"]) == pytest.approx(expected, rel=1e-5)
        assert float(row["effort"]) == pytest.approx(run["metrics"]["effort"]["mean"], rel=1e-5)


def test_report_md_has_the_claims_table(run_folder):
    text = (run_folder / "report.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and "**" in line]
    assert [r.split("|")[1].strip() for r in rows] == [str(n) for n in range(1, 10)]
    for row in rows:
        verdict = row.rstrip(" |").rsplit("**", 2)[-2]
        assert verdict in (
            "reproduced",
            "not reproduced",
            "reproduced only under stated conditions",
            "not evaluated",
        )
    for name in LABELS:
        assert f"## {name}" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) == 5 + len(SHIPPED)  # tracking, parameters ×2, Fig. 5's oscillation
    for link in links:
        assert (run_folder / link).is_file(), link


def test_traces_are_loadable_with_the_documented_shapes(run_folder, summary):
    files = sorted(p.name for p in (run_folder / "traces").iterdir())
    safe = {label.replace(" ", "_"): label for ls in LABELS.values() for label in ls}
    assert files == sorted(f"{sc}__{label}.npz" for sc, ls in LABELS.items() for label in safe
                           if safe[label] in ls)  # fmt: skip
    for path in (run_folder / "traces").iterdir():
        with np.load(path) as npz:
            tr = {k: npz[k] for k in npz.files}
        assert tr["t"].shape == (STEPS,)
        assert tr["tau_max"].shape == (3,)
        for key in ("error", "q", "q_des", "tau"):
            assert tr[key].shape == (1, STEPS, 3), (path.name, key)
        for key in ("theta", "theta_hat"):
            assert tr[key].shape == (1, STEPS, 8), (path.name, key)
        for key in ("switch_count", "valid", "active_candidate"):
            assert tr[key].shape == (1, STEPS), (path.name, key)
        assert tr["valid"].all()
        # the saved traces give back the summary's metrics (float32 precision)
        sc, label = path.stem.split("__")
        label = safe[label]
        m = episode_metrics(tr, SCENARIOS[sc].period)
        run = summary["scenarios"][sc]["runs"][label]["metrics"]
        for name in ("rms_error", "peak_error", "effort", "switch_count"):
            got = np.asarray(m[name][0], dtype=float)
            np.testing.assert_allclose(got, run[name]["mean"], rtol=1e-4, err_msg=name)


def test_figures_are_png(run_folder):
    names = sorted(p.name for p in (run_folder / "figures").iterdir())
    curves = [f"learning_curve_{label}.png" for label in SHIPPED]  # from their training records
    oscillation = ["oscillation_paper_output_feedback.png"]  # claim 4: Fig. 5's pair
    assert names == sorted(
        [f"{kind}_{sc}.png" for kind in ("tracking", "parameters") for sc in LABELS]
        + oscillation
        + curves
    )
    for name in names:
        data = (run_folder / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", name
        assert len(data) > 20_000, name
        assert data[12:16] == b"IHDR"
        width, height = struct.unpack(">II", data[16:24])
        assert width > 500 and height > 300, name
        assert data[-8:-4] == b"IEND"


def test_two_workers_give_the_same_numbers(tmp_path, summary):
    other = _strict_json(_evaluate(tmp_path, *PAPER, workers="2") / "summary.json")
    assert other["config"]["workers"] == 2
    assert list(other["scenarios"]) == list(summary["scenarios"])
    for sc, entry in summary["scenarios"].items():
        assert list(other["scenarios"][sc]["runs"]) == list(entry["runs"])
        for label, run in entry["runs"].items():
            assert other["scenarios"][sc]["runs"][label]["metrics"] == run["metrics"], label
    assert other["claims"] == summary["claims"]


def test_policy_selection_runs_exactly_those_runs(tmp_path):
    folder = _evaluate(
        tmp_path,
        "--scenario",
        "paper_state_feedback",
        "--policy",
        "cac",
        "--policy",
        "mm_instant",
        duration="0.5",
    )
    doc = _strict_json(folder / "summary.json")
    assert list(doc["scenarios"]) == ["paper_state_feedback"]
    # the scenario's variant of mm_instant (the other gate, claim 1) comes with it
    runs = ["cac", "mm_instant", "mm_instant gate=identified"]
    assert list(doc["scenarios"]["paper_state_feedback"]["runs"]) == runs
    with open(folder / "summary.csv", newline="") as f:
        assert [r["run"] for r in csv.DictReader(f)] == runs
    traces = sorted(p.name for p in (folder / "traces").iterdir())
    assert traces == [f"paper_state_feedback__{r.replace(' ', '_')}.npz" for r in runs]
    verdicts = {c["number"]: c["verdict"] for c in doc["claims"]}
    assert verdicts[7] == "not evaluated"  # no Algorithm 1 run
    assert verdicts[1] != "not evaluated"


def test_select_scenarios_keeps_a_scenarios_variants_of_a_named_policy():
    args = top_cli.build_parser().parse_args(
        ["evaluate", "--scenario", "observer_epsilon", "--policy", "cac_ofb"]
    )
    (sc,) = cli.select_scenarios(args)
    assert [r.label for r in sc.runs] == [r.label for r in SCENARIOS["observer_epsilon"].runs]
    args = top_cli.build_parser().parse_args(
        ["evaluate", "--scenario", "paper_output_feedback", "--policy", "pd"]
    )
    (sc,) = cli.select_scenarios(args)
    assert [(r.label, r.policy) for r in sc.runs] == [("pd", "pd")]


def test_repeated_policy_is_run_once():
    argv = ["--scenario", "paper_output_feedback", "--policy", "pd", "--policy", "pd"]
    (sc,) = cli.select_scenarios(top_cli.build_parser().parse_args(["evaluate", *argv]))
    assert [r.label for r in sc.runs] == ["pd"]


def test_observer_epsilon_with_another_policy_writes_a_report(tmp_path):
    folder = _evaluate(
        tmp_path, "--scenario", "observer_epsilon", "--policy", "pd", duration="0.05"
    )
    assert (folder / "report.md").is_file()


class _FixedDatetime(datetime.datetime):
    @classmethod
    def now(cls, tz=None):
        return datetime.datetime(2030, 1, 2, 3, 4, 5, tzinfo=tz)


def test_runs_started_in_the_same_second_get_their_own_folders(tmp_path, monkeypatch):
    monkeypatch.setattr(
        cli, "_dt", types.SimpleNamespace(datetime=_FixedDatetime, timezone=datetime.timezone)
    )
    common = ["--duration", "0.05", "--workers", "1", "--quiet", "--out", str(tmp_path)]
    assert top_cli.main(
        ["evaluate", "--scenario", "paper_state_feedback", "--policy", "pd", *common]
    ) == 0
    assert top_cli.main(
        ["evaluate", "--scenario", "paper_output_feedback", "--policy", "cac_ofb", *common]
    ) == 0
    assert len(list(tmp_path.iterdir())) == 2


# ---------------------------------------------------------------- bad command lines

BAD_ARGUMENTS = {
    "unknown scenario": ["--scenario", "nope"],
    "unknown policy": ["--policy", "nope"],
    "seeds 0": ["--seeds", "0"],
    "seeds abc": ["--seeds", "abc"],
    "seeds negative": ["--seeds", "-3"],
    "workers -1": ["--workers", "-1"],
    "workers 0": ["--workers", "0"],
    "residual without path": ["--policy", "residual"],
    "switching without path": ["--policy", "switching"],
    "residual missing file": ["--policy", "residual:/nonexistent/file.zip"],
    "path on a fixed policy": ["--policy", "cac:/etc/hostname"],
    "duration 0": ["--duration", "0"],
    "duration negative": ["--duration", "-1"],
    "duration nan": ["--duration", "nan"],
    "duration text": ["--duration", "long"],
    "duration beyond a day": ["--duration", "1e308"],
    "unknown flag": ["--frobnicate"],
    "missing value": ["--seeds"],
    "positional": ["paper_state_feedback"],
}


def _assert_one_line_error(rc, captured, prefix="phantom-mmac evaluate: error: "):
    assert rc == 2
    assert captured.out == ""
    err = captured.err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith(prefix), err
    assert "Traceback" not in err


@pytest.mark.parametrize("argv", BAD_ARGUMENTS.values(), ids=BAD_ARGUMENTS.keys())
def test_bad_arguments_exit_2_with_one_line(argv, capsys, tmp_path):
    rc = top_cli.main(["evaluate", *argv, "--out", str(tmp_path / "out")])
    _assert_one_line_error(rc, capsys.readouterr())
    assert not (tmp_path / "out").exists()  # nothing was written


@pytest.mark.parametrize("argv", BAD_ARGUMENTS.values(), ids=BAD_ARGUMENTS.keys())
def test_bad_arguments_through_the_top_level_command(argv, capsys):
    rc = top_cli.main(["evaluate", *argv])
    _assert_one_line_error(rc, capsys.readouterr())


def test_bad_arguments_name_the_problem(capsys):
    top_cli.main(["evaluate", "--scenario", "nope"])
    err = capsys.readouterr().err
    assert "nope" in err and "paper_state_feedback" in err  # says what is accepted
    top_cli.main(["evaluate", "--policy", "residual:/nonexistent/file.zip"])
    assert "/nonexistent/file.zip" in capsys.readouterr().err
    top_cli.main(["evaluate", "--seeds", "0"])
    assert "--seeds" in capsys.readouterr().err


def test_top_level_unknown_command(capsys):
    rc = top_cli.main(["evaluat"])
    _assert_one_line_error(rc, capsys.readouterr(), prefix="phantom-mmac: error: ")


@pytest.mark.parametrize("duration", ["0.001", "inf"])
def test_unplayable_durations_exit_2(duration, capsys, tmp_path):
    argv = ["--scenario", "paper_state_feedback", "--policy", "pd", "--duration", duration]
    rc = top_cli.main(["evaluate", *argv, "--workers", "1", "--quiet", "--out", str(tmp_path)])
    _assert_one_line_error(rc, capsys.readouterr())


def test_module_entry_point_bad_seeds():
    proc = subprocess.run(
        [sys.executable, "-m", "phantom_mmac.evaluate", "--seeds", "0"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("phantom-mmac evaluate: error:")
    assert "Traceback" not in proc.stderr
