"""The benchmark track and ``phantom-mmac leaderboard``: the track's seeds are its own, the
page's numbers are compare()'s and the statistics module's, the committed page is the
documented track's, bad arguments are one line with exit 2 and write nothing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import phantom_mmac.cli as top_cli
from phantom_mmac.evaluate import compare, leaderboard, track
from phantom_mmac.evaluate.metrics import aggregate
from phantom_mmac.evaluate.scenarios import MAX_SEEDS, SCENARIOS
from phantom_mmac.evaluate.statistics import DEFAULT_RESAMPLES, compare_paired
from phantom_mmac.pretrained import PRETRAINED_DIR

REPO = Path(__file__).resolve().parents[1]
ERROR = "phantom-mmac leaderboard: error: "
SEEDS = 2
DURATION = 0.25  # s: 50 control steps, past byo_plugins.FAIL_STEP
# the bad-argument tests' shipped policies (nothing plays)
SHIPPED = {"pd": "pd", "cac": "cac"}
# the tiny leaderboard: --no-shipped with two built-ins and three plug-ins (two failing
# mid-run: an exception, a NaN torque), 4 x 5 short runs
PLUGINS = {
    "spring": "byo_plugins:Spring",
    "bad": "byo_plugins:FailsAtStep",
    "nan": "byo_plugins:NaNForEnv1",
}
ENTRIES = ["pd", "cac", *(f"{k}={v}" for k, v in PLUGINS.items())]


def _train_seed_blocks(config: dict, source: str) -> dict[str, range]:
    """The root seeds a train config plays: training env j seed + j, its evaluation env j
    eval.seed + j, the final evaluation's episode k final_eval.seed + k."""
    ev, fe = config["eval"], config["final_eval"]
    return {
        f"{source} training": range(config["seed"], config["seed"] + config["n_envs"]),
        f"{source} eval": range(ev["seed"], ev["seed"] + ev["n_envs"]),
        f"{source} final_eval": range(fe["seed"], fe["seed"] + fe["n_episodes"]),
    }


def package_seed_blocks() -> dict[str, range]:
    """Every block of seeds the package plays outside the track: each built-in scenario's
    (``--seeds`` takes up to MAX_SEEDS), the shipped train configs' and the shipped agents'."""
    blocks = {
        f"scenario {sc.name}": range(sc.seed_base, sc.seed_base + MAX_SEEDS)
        for sc in SCENARIOS.values()
    }
    configs = sorted((REPO / "phantom_mmac" / "train" / "configs").glob("*.yaml"))
    for path in configs:
        config = yaml.safe_load(path.read_text())
        if "eval" in config:
            blocks.update(_train_seed_blocks(config, path.name))
        else:  # an overlay of a complete config: it keeps that config's seeds
            assert not {"seed", "n_envs", "eval", "final_eval"} & set(config), path.name
    records = sorted(PRETRAINED_DIR.glob("*.training.json"))
    for path in records:
        blocks.update(_train_seed_blocks(json.loads(path.read_text())["config"], path.name))
    assert len(configs) >= 6 and len(records) >= 4  # the folders were found
    return blocks


def _overlap(a: range, b: range) -> bool:
    return max(a.start, b.start) < min(a.stop, b.stop)


def test_the_track_seeds_are_disjoint_from_every_other_seed_block():
    blocks = {
        sc.name: range(sc.seed_base, sc.seed_base + track.SEED_BLOCK)
        for sc in track.TRACK_SCENARIOS
    }
    assert len(blocks) == 4
    names = list(blocks)
    for i, a in enumerate(names):  # the track's scenarios do not share seeds either
        assert not any(_overlap(blocks[a], blocks[b]) for b in names[i + 1 :]), a
    others = package_seed_blocks()
    clashes = [
        (mine, theirs)
        for mine, r in blocks.items()
        for theirs, s in others.items()
        if _overlap(r, s)
    ]
    assert clashes == []
    # the leaderboard's --seeds stays inside each block
    assert track.DEFAULT_SEEDS <= track.SEED_BLOCK
    assert track.track_scenarios()[0].seeds(track.SEED_BLOCK)[-1] < blocks[names[1]].start


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A leaderboard of pd, cac and three plug-ins, none of the other shipped policies: 2
    seeds, 0.25 s."""
    out = tmp_path_factory.mktemp("board") / "board.md"
    argv = ["leaderboard", "--no-shipped", "--seeds", str(SEEDS), "--duration", str(DURATION)]
    for entry in ENTRIES:
        argv += ["--policy", entry]
    assert top_cli.main([*argv, "--workers", "1", "--quiet", "--out", str(out)]) == 0
    doc = json.loads(out.with_suffix(".json").read_text())
    return doc, out.read_text()


@pytest.fixture(scope="module")
def independent():
    """The same episodes played by compare() on each track scenario, and the paired
    statistics computed from them here."""
    labels = {"pd": "pd", "cac": "cac", **PLUGINS}
    out = {}
    for sc in track.track_scenarios(DURATION):
        c = compare(labels, sc, seeds=SEEDS)
        cac = np.asarray(c.result("cac").metrics[track.METRIC])
        out[sc.name] = {
            "comparison": c,
            "paired": {
                k: compare_paired(np.asarray(c.result(k).metrics[track.METRIC]), cac)
                for k in labels
                if k != "cac"
            },
        }
    return out


def test_the_json_holds_compares_numbers_and_the_paired_statistics(tiny, independent):
    doc, _ = tiny
    assert doc["track"] == track.TRACK and list(doc["scenarios"]) == list(independent)
    assert doc["configuration"]["policies"] == {"pd": "pd", "cac": "cac", **PLUGINS}
    for name, mine in independent.items():
        s = doc["scenarios"][name]
        c = mine["comparison"]
        assert s["seeds"] == c.seeds == [c.scenario.seed_base + i for i in range(SEEDS)]
        for label, p in s["policies"].items():
            r = c.result(label)
            assert p[track.METRIC] == r.metrics[track.METRIC].tolist()
            mean = aggregate(r.metrics["rms_error_norm"])["mean"]
            assert p["means"]["rms_error_norm"] == pytest.approx(mean, rel=1e-15)
            assert p["termination_reasons"] == r.termination_reasons
            if label == "cac":
                assert "vs_reference" not in p
                continue
            want = mine["paired"][label]
            vs = p["vs_reference"]
            assert vs["mean_relative"] == want.mean_relative
            assert vs["ci"] == list(want.ci) and vs["verdict"] == want.verdict
            assert vs["p_value"] == (None if math.isnan(want.p_value) else want.p_value)
            assert vs["sentence"] == want.relative_sentence("cac")
            # and again from the JSON's own per-seed values, as a reader would check it
            again = compare_paired(p[track.METRIC], s["policies"]["cac"][track.METRIC])
            assert (again.mean_relative, list(again.ci)) == (vs["mean_relative"], vs["ci"])
        # the failing plug-ins ended their own episodes, the reason recorded; the others ran
        # to the end (and their numbers are compare()'s without the failing ones, above)
        reason = "policy_error: RuntimeError: the plug-in broke"
        assert s["policies"]["bad"]["failure"] == reason
        assert s["policies"]["bad"]["termination_reasons"] == [reason] * SEEDS
        assert s["policies"]["nan"]["failure"] == "controller_non_finite"
        assert s["policies"]["nan"]["termination_reasons"] == ["", "controller_non_finite"]
        for label in ("pd", "cac", "spring"):
            assert s["policies"][label]["termination_reasons"] == [""] * SEEDS
    assert doc["configuration"]["n_resamples"] == DEFAULT_RESAMPLES


def test_the_ranking_is_the_mean_over_the_scenarios(tiny, independent):
    doc, _ = tiny
    means = {
        k: float(np.mean([mine["paired"][k].mean_relative for mine in independent.values()]))
        for k in ("pd", *PLUGINS)
    }
    means["cac"] = 0.0
    ranking = doc["ranking"]
    assert [row["policy"] for row in ranking] == sorted(means, key=means.get)
    for row in ranking:
        assert row["mean_relative"] == pytest.approx(means[row["policy"]], rel=1e-12, abs=0)
        if row["policy"] != "cac":
            verdicts = [m["paired"][row["policy"]].verdict for m in independent.values()]
            assert row["better"] == verdicts.count("better")
            assert row["worse"] == verdicts.count("worse")
            assert row["better"] + row["worse"] + row["not_distinguishable"] == 4


def test_the_page_names_the_episodes_a_policy_ended(tiny):
    _, markdown = tiny
    line = (
        "Episodes ended by their policy: bad (policy_error: RuntimeError: the plug-in broke); "
        "nan (controller_non_finite)."
    )
    assert markdown.count(line) == 4  # under each scenario's table


def _table(markdown: str, heading: str) -> list[list[str]]:
    """The rows of the table of section ``heading`` (its header and rule dropped), as cells."""
    section = markdown.split(f"\n{heading}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in rows[2:]]


def _words(change: float) -> str:
    """The page's wording of a relative change, written out here: its size to one decimal and
    its direction."""
    return f"{abs(change) * 100:.1f} % {'lower' if change < 0 else 'higher'}"


def test_the_page_shows_the_jsons_numbers(tiny):
    doc, markdown = tiny
    assert markdown == leaderboard.leaderboard_markdown(doc)  # the page is the JSON's
    ranking = _table(markdown, "## Ranking")
    assert [row[1] for row in ranking] == [r["policy"] for r in doc["ranking"]]
    for cells, row in zip(ranking, doc["ranking"], strict=True):
        if row["policy"] == "cac":
            assert cells[2] == "reference"
            continue
        assert cells[2] == _words(row["mean_relative"])
        for cell, s in zip(cells[4:], doc["scenarios"].values(), strict=True):
            vs = s["policies"][row["policy"]]["vs_reference"]
            lo, hi = vs["ci"]
            text = (
                f"{_words(vs['mean_relative'])} [{_words(lo)} to {_words(hi)}], "
                f"p = {vs['p_value']:.2g}"
            )
            assert cell == (text if vs["verdict"] == "not distinguishable" else f"**{text}**")
    for name, s in doc["scenarios"].items():
        rows = {cells[0]: cells for cells in _table(markdown, f"## {name}")}
        assert list(rows) == list(s["policies"])
        for label, p in s["policies"].items():
            assert rows[label][1] == f"{p['means']['rms_error_norm'] * 1000:.2f}"
            assert rows[label][2] == f"{max(p['means']['peak_error']) * 1000:.2f}"
            assert rows[label][4] == f"{p['diverged']} of {SEEDS}"
            assert rows[label][5] == p.get("vs_reference", {}).get("sentence", "reference")
    assert "not the track's 20 seeds of 8 s" in markdown  # a tiny run says it is not the track


def test_the_committed_leaderboard_is_the_documented_track():
    doc = json.loads((REPO / "docs" / "leaderboard.json").read_text())
    cfg = doc["configuration"]
    assert (cfg["seeds"], cfg["duration_s"]) == (track.DEFAULT_SEEDS, track.TRACK_DURATION)
    assert doc["track"] == track.TRACK and cfg["reference"] == track.REFERENCE
    assert set(leaderboard.shipped_policies()) <= set(cfg["policies"])
    assert (REPO / "docs" / "leaderboard.md").read_text() == leaderboard.leaderboard_markdown(doc)
    text = (REPO / "docs" / "benchmark_track.md").read_text()
    assert f"{track.DEFAULT_SEEDS} seeds" in text and f"{track.TRACK_DURATION:g} s" in text
    for sc in track.TRACK_SCENARIOS:
        assert f"`{sc.name}`" in text and f"{sc.seed_base}" in text
    # the command's defaults are the track
    args = top_cli.build_parser().parse_args(["leaderboard"])
    assert (args.seeds, args.duration) == (track.DEFAULT_SEEDS, track.TRACK_DURATION)


BAD = {
    "one seed": (["--seeds", "1"], "argument --seeds: expected from 2 (the paired test needs "
                 f"two) to {track.SEED_BLOCK} seeds, got 1"),
    "too many seeds": (["--seeds", str(track.SEED_BLOCK + 1)], "argument --seeds: expected "
                       f"from 2 (the paired test needs two) to {track.SEED_BLOCK} seeds, got "
                       f"{track.SEED_BLOCK + 1}"),
    "not a number": (["--seeds", "many"], "argument --seeds: expected a positive integer, got "
                     "'many'"),
    "duration": (["--duration", "0"], "argument --duration: expected a duration from 0.005 s "
                 "(one control step) to 86400 s (one day), got 0"),
    "out": (["--out", "board.txt"], "--out board.txt: expected a .md file (the JSON is written "
            "beside it)"),
    "reference": (["--reference", "nobody"], "--reference nobody: not among the policies; "
                  "accepted: pd, cac"),
    "label taken": (["--policy", "pd=byo_plugins:Spring"], "--policy pd=byo_plugins:Spring: "
                    "label 'pd' is a shipped policy's; give it another label (LABEL=SPEC)"),
    "no policies": (["--no-shipped"], "--no-shipped: name the policies with --policy, the "
                    "reference among them (--policy cac)"),
    "no reference": (["--no-shipped", "--policy", "pd"], "--reference cac: not among the "
                     "policies; accepted: pd"),
    "module": (["--policy", "byo_no_such_module:Thing"], "--policy byo_no_such_module:Thing: "
               "ModuleNotFoundError: No module named 'byo_no_such_module'"),
    "no predict": (["--policy", "x=byo_plugins:no_predict"], "--policy "
                   "x=byo_plugins:no_predict: built a object, which has no predict()"),
    "factory raises": (["--policy", "byo_plugins:raising_factory"], "--policy "
                       "byo_plugins:raising_factory: OSError: no such device"),
}


@pytest.mark.parametrize(("argv", "message"), BAD.values(), ids=BAD.keys())
def test_bad_arguments_are_one_line_and_exit_2_writing_nothing(
    argv, message, tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(leaderboard, "shipped_policies", lambda: dict(SHIPPED))
    monkeypatch.setattr(leaderboard, "run_track", pytest.fail)  # never reached
    monkeypatch.chdir(tmp_path)
    out = ["--out", str(tmp_path / "board.md")] if "--out" not in argv else []
    assert top_cli.main(["leaderboard", *argv, *out, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == f"{ERROR}{message}\n"
    assert list(tmp_path.iterdir()) == []
