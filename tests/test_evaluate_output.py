"""What ``evaluate`` prints: a short summary by default (a line per claim, the results table,
the run folder), report.md's full tables with ``--verbose``, and every relative change worded
with its direction by one function."""

from __future__ import annotations

import contextlib
import io
import math
import re
from pathlib import Path

import numpy as np
import pytest

import phantom_mmac.cli as top_cli
from phantom_mmac.evaluate import report
from phantom_mmac.evaluate.claims import CLAIM_CHECKS, CONDITIONAL, evaluate_claims
from phantom_mmac.evaluate.metrics import METRICS
from phantom_mmac.evaluate.scenarios import SCENARIOS
from phantom_mmac.evaluate.statistics import change_words, compare_paired, compared_words

# ---------------------------------------------------------------- the wording of a change


@pytest.mark.parametrize(
    ("a", "b", "words"),
    [
        (0.59, 1.0, "41 % lower"),  # (a − b) / |b| = −0.41: a is below b
        (1.12, 1.0, "12 % higher"),
        (3.0, 1.0, "200 % higher"),  # three times b
        (0.0, 2.0, "100 % lower"),
        (-1.1, -1.0, "10 % lower"),  # relative to |b|: −1.1 lies below −1.0
        (-0.9, -1.0, "10 % higher"),
        (1.004, 1.0, "0.4 % higher"),  # rounds to 0 %: one significant digit instead
        (0.99996, 1.0, "0.004 % lower"),
        (1.0, 1.0, "equal"),  # no change has no direction
    ],
)
def test_a_change_is_worded_lower_or_higher_by_the_sign_of_a_minus_b(a, b, words):
    assert change_words((a - b) / abs(b)) == words


def test_decimals_and_changes_without_a_value():
    assert change_words(-0.1234, 1) == "12.3 % lower"
    assert change_words(0.0004, 1) == "0.04 % higher"
    assert change_words(-0.0, 1) == "equal"
    for x in (math.nan, math.inf, -math.inf):
        assert change_words(x) == "not comparable"


def test_compared_words_names_both_sides():
    assert compared_words("mm_instant", "cac", "error", -0.41) == (
        "mm_instant's error is 41 % lower than cac's"
    )
    assert compared_words("a", "b", "effort", 0.12) == "a's effort is 12 % higher than b's"
    assert compared_words("a", "b", "effort", 0.0) == "a's effort is equal to b's"
    assert compared_words("a", "b", "effort", math.nan) == "a's effort is not comparable with b's"


def test_the_paired_sentence_uses_the_same_words():
    b = np.linspace(1.0, 2.0, 10)
    c = compare_paired(0.8 * b, b, n_resamples=200)  # 20 % below on every seed
    assert c.sentence("cac").startswith(f"better than cac: {change_words(-0.2, 1)} [95 % CI")


# ---------------------------------------------------------------- the claim lines


def _metrics(a: dict, b: dict) -> dict:
    """Claim 1's paper setting with mm_instant's values ``a`` and CAC's ``b`` (2 seeds), every
    other metric filled."""
    filled = {
        name: np.ones((2, 3)) if per_joint else np.zeros(2)
        for name, (per_joint, _, _) in METRICS.items()
    }
    return {"paper_state_feedback": {"mm_instant": {**filled, **a}, "cac": {**filled, **b}}}


def test_a_claim_line_says_which_way_each_metric_moved():
    a = {"rms_error_transient": np.full((2, 3), 0.6), "peak_error_transient": np.full((2, 3), 1.2)}
    b = {"rms_error_transient": np.full((2, 3), 0.9), "peak_error_transient": np.full((2, 3), 1.0)}
    line = report.claim_line(evaluate_claims(_metrics(a, b))[0])
    # one metric holds in the paper's setting, the other does not
    assert line.startswith(f" 1  {CONDITIONAL}: Theorem 2 gives smaller transient tracking")
    assert "In the paper's setting: " in line
    # 0.6 against 0.9: a third lower; 1.2 against 1.0: a fifth higher
    assert "mm_instant's RMS e, 1st period, worst joint is 33 % lower than cac's" in line
    assert "mm_instant's peak e, 1st period, worst joint is 20 % higher than cac's" in line
    assert "\n" not in line


def test_a_claim_without_its_scenarios_says_so_in_one_line():
    lines = [report.claim_line(c) for c in evaluate_claims({})]
    assert len(lines) == len(CLAIM_CHECKS)
    for number, line in enumerate(lines, start=1):
        claim = CLAIM_CHECKS[number - 1]({}).claim
        assert line == f"{number:>2}  not evaluated: {claim} (its scenarios were not run)"


# ---------------------------------------------------------------- the command's output

SCENARIO = "paper_output_feedback"
TINY = ["--scenario", SCENARIO, "--duration", "0.5", "--workers", "1"]  # 100 steps: the runs differ


@pytest.fixture(scope="module")
def printed(tmp_path_factory) -> dict[str, tuple[str, Path]]:
    """stdout of the tiny evaluation, by default and with --verbose, and its run folder."""
    out = {}
    for mode in ("default", "verbose"):
        parent = tmp_path_factory.mktemp(mode)
        extra = ["--verbose"] if mode == "verbose" else []
        stdout = io.StringIO()
        with contextlib.redirect_stdout(stdout):
            assert top_cli.main(["evaluate", *TINY, *extra, "--out", str(parent)]) == 0
        (folder,) = parent.iterdir()
        out[mode] = (stdout.getvalue().rstrip("\n"), folder)
    return out


def test_the_default_output_is_a_line_per_claim_the_results_table_and_the_folder(printed):
    text, folder = printed["default"]
    lines = text.split("\n")
    rows = len(SCENARIOS[SCENARIO].runs)
    # the claims' title, the results' title, its header and rule, two blank lines, "wrote": 7
    assert len(CLAIM_CHECKS) + rows <= len(lines) <= len(CLAIM_CHECKS) + rows + 7
    for number in range(1, len(CLAIM_CHECKS) + 1):
        assert sum(ln.startswith(f"{number:>2}  ") for ln in lines) == 1
    assert lines[-1] == f"wrote {folder}"
    for run in SCENARIOS[SCENARIO].runs:
        assert any(ln.startswith(run.label + " ") for ln in lines)
    # the direction of every change is a word; no signed percentage is left to decode
    assert "% lower" in text or "% higher" in text
    assert not re.search(r"[+\-−]\d+(\.\d+)? ?%", text)


def test_verbose_adds_the_full_tables_that_the_default_leaves_in_the_run_folder(printed):
    default, _ = printed["default"]
    verbose, folder = printed["verbose"]
    full = report.full_tables(folder)
    # report.md's tables: the claims with every setting's numbers, one table per scenario
    for table_head in ("| # | claim of the paper | measured, per setting | verdict |",
                       f"## {SCENARIO}", "| run | RMS ‖e‖ [rad] |"):  # fmt: skip
        assert table_head in full and table_head in verbose and table_head not in default
    assert full in verbose and "![" not in full
    # and the short summary still ends the output (the same numbers: the same episodes)
    assert verbose.endswith(default.replace(str(printed["default"][1]), str(folder)))


def test_quiet_and_verbose_exclude_each_other(capsys, tmp_path):
    argv = ["evaluate", *TINY, "--quiet", "--verbose", "--out", str(tmp_path)]
    assert top_cli.main(argv) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()[-1:]
    assert "--verbose: not allowed with argument --quiet" in error
    assert list(tmp_path.iterdir()) == []  # refused before anything is written


def test_the_learned_agents_lines_word_their_change_too():
    run = {"rms_error_norm_mean": 0.02, "rms_error_norm_std": 0.001, "peak_error_mean": 0.05,
           "effort_mean": 0.2, "diverged": 0}  # fmt: skip
    verdict = {"beats_it": "yes", "relative_reduction": 0.123, "fraction_of_seeds": 1.0,
               "a_mean": 0.877, "b_mean": 1.0}  # fmt: skip
    comparison = {
        "n_plants": 2,
        "seeds": [0, 1],
        "runs": {"mm_instant": run, "agent": run, "scratch": run},
        "against_base": {"agent": {**verdict, "against": "mm_instant"}},
        "from_scratch": {"scratch": {"pd": {**verdict, "relative_reduction": -0.5}}},
    }
    text = report.learned_markdown(comparison)
    # relative_reduction is (b − a) / b: 0.123 is a 12.3 % lower mean, −0.5 a 50 % higher one
    assert "agent's mean RMS ‖e‖ is 12.3 % lower than mm_instant's, better on 100 %" in text
    assert "scratch's mean RMS ‖e‖ is 50 % higher than pd's" in text
    assert "reduction" not in text
