"""The README's speed table is the one benchmarks/speed_table.py makes from the newest records."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import records  # noqa: E402
import speed_table  # noqa: E402


def test_readme_holds_the_table_of_the_newest_records() -> None:
    assert speed_table.readme_table(speed_table.README.read_text()) == speed_table.table()


def test_every_row_comes_from_the_newest_record(tmp_path: Path, monkeypatch) -> None:
    """Two records of one benchmark: the table shows the newer one's figures, and a verdict
    that follows from them (3.5 M against a 4 M target is missed, 4.5 M met)."""
    monkeypatch.setattr(records, "RESULTS", tmp_path)
    for stamp, rate in (("20000101T000000Z", 4.5e6), ("20000102T000000Z", 3.5e6)):
        figures = {"vector env N=4096, PD torques": {
            "instance_steps_per_s": rate, "Reacher-v5_steps_per_s": 2e4,
            "target_instance_steps_per_s": 4e6}}  # fmt: skip
        (tmp_path / f"env-{stamp}.json").write_text(json.dumps({"figures": figures}))
    rows = speed_table.table().splitlines()
    assert len(rows) == 3
    assert "| 3.50 M instance-steps/s | 175× Reacher-v5's steps/s | ≥ 4 M: **missed** |" in rows[2]


def test_missing_markers_are_named() -> None:
    with pytest.raises(ValueError, match="lacks the markers"):
        speed_table.readme_table("# a README without a table\n")


def test_a_policys_ratios_share_a_row_that_is_met_only_when_every_one_is() -> None:
    """mm_instant at n = 1 within its target and at n = 1024 beyond it: one row, missed."""
    figures = {
        "mm_instant / cac, n = 1": {"ratio": 1.5, "target_ratio": 2.0},
        "mm_instant / cac, n = 1024": {"ratio": 2.25, "target_ratio": 2.0},
        "mm_instant, brute force": {"ratio": 900.0},
    }
    (row,) = speed_table._policy_rows(figures)
    assert row == ("mm_instant / cac, cost per step", "1.50× (n = 1), 2.25× (n = 1024)",
                   "cac in the same run", "≤ 2×: **missed**")  # fmt: skip


def test_a_partial_run_renews_only_its_own_figures(tmp_path: Path, monkeypatch) -> None:
    """A fresh-clone record of both commands, then one of `make test` alone: the table shows
    the newer `make test` time and keeps the older `make evaluate` one."""
    monkeypatch.setattr(records, "RESULTS", tmp_path)
    row = {"load_before": 1.0, "load_after": 1.0}
    both = {"make test": {**row, "wall_s": 400.0, "target_s": 360.0},
            "make evaluate": {**row, "wall_s": 150.0, "target_s": 240.0}}  # fmt: skip
    only_test = {"make test": {**row, "wall_s": 350.0, "target_s": 360.0}}
    for stamp, figures in (("20000101T000000Z", both), ("20000102T000000Z", only_test)):
        (tmp_path / f"fresh_clone-{stamp}.json").write_text(json.dumps({"figures": figures}))
    rows = speed_table.table().splitlines()[2:]
    assert len(rows) == 2
    assert "| `make test`, fresh clone, install included | 350 s |" in rows[0]
    assert "≤ 360 s: met" in rows[0]
    assert "| `make evaluate`, fresh clone, install included | 150 s |" in rows[1]
