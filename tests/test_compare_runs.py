"""benchmarks/compare_runs.py: two runs of one evaluation hold the same report; a changed
number, trace bit or pixel is found."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

import phantom_mmac.cli as top_cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import compare_runs  # noqa: E402

# one run with traces and one figure, half a second: the smallest folder with every kind of file
ARGV = ["--scenario", "friction_step", "--policy", "cac", "--duration", "0.5", "--workers", "1"]


def _evaluate(out: Path) -> Path:
    assert top_cli.main(["evaluate", *ARGV, "--quiet", "--out", str(out)]) == 0
    (folder,) = list(out.iterdir())
    return folder


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("runs")
    return _evaluate(root / "a"), _evaluate(root / "b")


def test_two_runs_of_one_evaluation_hold_the_same_report(folders):
    a, b = folders
    # what differs between any two runs: the start time and the wall times
    run_a, run_b = (
        json.loads((f / "summary.json").read_text())["scenarios"]["friction_step"]["runs"]["cac"]
        for f in folders
    )
    assert run_a["wall_time_s"] != run_b["wall_time_s"]
    assert compare_runs.compare(a, b) == []


def _copy(folder: Path, to: Path) -> Path:
    return Path(shutil.copytree(folder, to / folder.name))


def test_a_changed_metric_trace_bit_or_pixel_is_found(folders, tmp_path):
    a, b = folders
    b = _copy(b, tmp_path)
    summary = json.loads((b / "summary.json").read_text())
    metrics = summary["scenarios"]["friction_step"]["runs"]["cac"]["metrics"]
    mean = metrics["rms_error"]["mean"]  # per joint
    mean[1] = float(np.nextafter(mean[1], np.inf))  # one number, by one ulp
    (b / "summary.json").write_text(json.dumps(summary))
    (trace,) = (b / "traces").glob("*.npz")
    with np.load(trace) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["tau"].view(np.uint32)[0, 3, 1] ^= 1  # the last bit of one float32
    np.savez_compressed(trace, **arrays)
    (figure,) = (b / "figures").glob("*.png")
    pixels = matplotlib.image.imread(figure)
    pixels[10, 10, :3] = 1.0 - pixels[10, 10, :3]
    matplotlib.image.imsave(figure, pixels)
    found = compare_runs.compare(a, b)
    where = "summary.json.scenarios.friction_step.runs.cac.metrics.rms_error.mean[1]: "
    assert found[0].startswith(where), found
    assert f"traces/{trace.name}[tau] differs" in found
    assert f"figures/{figure.name}: {1 / pixels[..., 0].size:.3%} of the pixels differ" in found
    assert len(found) == 3, found
