"""``phantom-mmac evaluate --policy [LABEL=]SPEC`` for every spec kind, and ``--list-policies``:
plug-ins checked before any episode (one line, exit 2), a plug-in failing mid-run ends only its
own runs, the numbers are compare()'s."""

from __future__ import annotations

import json
from pathlib import Path

import byo_plugins
import pytest

import phantom_mmac.cli as top_cli
from phantom_mmac.evaluate import compare
from phantom_mmac.evaluate import policy_sources as ps
from phantom_mmac.evaluate.metrics import aggregate

ERROR = "phantom-mmac evaluate: error: "
SCENARIO = ["--scenario", "paper_state_feedback"]
DURATION = 0.25  # s: 50 control steps, past byo_plugins.FAIL_STEP


def _evaluate(out: Path, *policies: str, seeds: str = "2") -> tuple[int, dict | None]:
    argv = ["evaluate", *SCENARIO, "--seeds", seeds, "--duration", str(DURATION)]
    for p in policies:
        argv += ["--policy", p]
    rc = top_cli.main([*argv, "--workers", "1", "--quiet", "--out", str(out)])
    folders = list(out.iterdir()) if out.exists() else []
    summary = json.loads((folders[0] / "summary.json").read_text()) if folders else None
    return rc, summary


def _runs(summary: dict) -> dict:
    return summary["scenarios"]["paper_state_feedback"]["runs"]


def test_plugins_labelled_and_not_play_as_compare_plays_them(tmp_path, capsys):
    rc, summary = _evaluate(
        tmp_path, "pd", "soft=byo_plugins:Spring", "byo_plugins:stiff_spring", "mycac=cac"
    )
    assert rc == 0
    runs = _runs(summary)
    assert list(runs) == ["pd", "soft", "byo_plugins:stiff_spring", "mycac"]
    assert runs["soft"]["policy"] == "byo_plugins:Spring"
    want = compare(
        {"soft": "byo_plugins:Spring", "stiff": "byo_plugins:stiff_spring", "cac": "cac"},
        scenario="paper_state_feedback",
        seeds=2,
        duration=DURATION,
    )
    pairs = (("soft", "soft"), ("byo_plugins:stiff_spring", "stiff"), ("mycac", "cac"))
    for label, theirs in pairs:
        for metric in ("rms_error_norm", "effort", "peak_error"):
            expected = aggregate(want.result(theirs).metrics[metric])
            assert runs[label]["metrics"][metric] == json.loads(json.dumps(expected)), label
    assert capsys.readouterr().err == ""  # no failure to note


BAD = {
    "factory raises": ("x=byo_plugins:raising_factory", "OSError: no such device"),
    "no predict": ("byo_plugins:no_predict", "built a object, which has no predict()"),
    "module missing": (
        "byo_no_such_module:Thing",
        "ModuleNotFoundError: No module named 'byo_no_such_module'",
    ),
    "attribute missing": (
        "byo_plugins:Missing",
        "AttributeError: module 'byo_plugins' has no attribute 'Missing'",
    ),
}


@pytest.mark.parametrize(("value", "cause"), BAD.values(), ids=BAD.keys())
def test_a_bad_plugin_is_one_line_naming_the_value_before_any_episode(
    value, cause, tmp_path, capsys
):
    rc, _ = _evaluate(tmp_path / "out", "pd", value)
    captured = capsys.readouterr()
    assert rc == 2 and captured.out == ""
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.err == f"{ERROR}--policy {value}: {cause}\n"
    assert not (tmp_path / "out").exists()


def test_a_plugin_breaking_the_contract_is_refused_before_any_episode(tmp_path, capsys):
    """check_policy runs on every plug-in first: KeepsState carries its integral into the next
    episode, which the episode_start rule catches (its replay on a fresh copy differs)."""
    rc, _ = _evaluate(tmp_path / "out", "pd", "k=byo_plugins:KeepsState")
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and not (tmp_path / "out").exists()
    assert err.startswith(
        f"{ERROR}--policy k=byo_plugins:KeepsState: breaks the policy contract: episode_start: "
        "episode 2 (restarted by episode_start) against a fresh copy: env 0's torque at step 0 "
        "differs by "
    )


def test_the_labelled_classic_errors_keep_their_cause(tmp_path, capsys):
    _evaluate(tmp_path / "out", "c=cac:/etc/hostname")
    assert capsys.readouterr().err == (
        f"{ERROR}--policy c=cac:/etc/hostname: a model path goes with "
        "('residual', 'switching', 'zoo')\n"
    )
    _evaluate(tmp_path / "out", "r=residual")
    assert capsys.readouterr().err == (
        f"{ERROR}--policy r=residual needs a model path: residual:PATH\n"
    )


def test_an_unknown_name_says_what_is_accepted(tmp_path, capsys):
    rc, _ = _evaluate(tmp_path, "nope_policy")
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"{ERROR}--policy nope_policy: unknown policy; expected ")
    assert "pd, computed_torque" in err and "sb3:ALGO:PATH" in err and err.count("\n") == 1


def test_one_label_for_two_policies_is_refused(tmp_path, capsys):
    rc, _ = _evaluate(tmp_path, "a=pd", "a=cac")
    assert rc == 2
    assert capsys.readouterr().err == (
        f"{ERROR}--policy a=cac: label 'a' is already taken by --policy a=pd; give it another "
        "label (LABEL=SPEC)\n"
    )


def test_a_plugin_failing_mid_run_ends_only_its_own_runs(tmp_path, capsys):
    rc, summary = _evaluate(tmp_path, "pd", "bad=byo_plugins:FailsAtStep", seeds="3")
    assert rc == 0
    runs = _runs(summary)
    reason = "policy_error: RuntimeError: the plug-in broke"
    assert runs["bad"]["termination_reasons"] == [reason] * 3
    assert runs["pd"]["termination_reasons"] == [""] * 3
    alone = compare({"pd": "pd"}, scenario="paper_state_feedback", seeds=3, duration=DURATION)
    expected = aggregate(alone.result("pd").metrics["rms_error_norm"])
    assert runs["pd"]["metrics"]["rms_error_norm"] == json.loads(json.dumps(expected))
    assert capsys.readouterr().err == (
        "phantom-mmac evaluate: note: run 'bad' of paper_state_feedback: its policy ended 3 of 3 "
        f"episodes: {reason}\n"
    )


def test_a_plugin_with_nan_torques_ends_only_those_episodes(tmp_path, capsys):
    """NaNForEnv1 returns a NaN torque for env 1 of its batch from step FAIL_STEP on: that episode
    ends (controller_non_finite), its other episode and the other policy run whole."""
    rc, summary = _evaluate(tmp_path, "pd", "nan=byo_plugins:NaNForEnv1", seeds="3")
    assert rc == 0
    runs = _runs(summary)
    assert runs["nan"]["termination_reasons"] == ["", "controller_non_finite", ""]
    assert runs["pd"]["termination_reasons"] == [""] * 3
    alone = compare({"pd": "pd"}, scenario="paper_state_feedback", seeds=3, duration=DURATION)
    expected = aggregate(alone.result("pd").metrics["rms_error_norm"])
    assert runs["pd"]["metrics"]["rms_error_norm"] == json.loads(json.dumps(expected))
    assert capsys.readouterr().err == (
        "phantom-mmac evaluate: note: run 'nan' of paper_state_feedback: its policy ended 1 of 3 "
        "episodes: controller_non_finite\n"
    )


def test_list_policies_prints_every_name_with_its_origin_and_state(capsys):
    assert top_cli.main(["evaluate", "--list-policies"]) == 0
    lines = capsys.readouterr().out.splitlines()
    every = ps.list_policies()
    assert len(lines) == len(every)
    for line, info in zip(lines, every, strict=True):
        state = {None: "state unknown", True: "stateful", False: "stateless"}[info.stateful]
        assert line.split()[0] == info.name
        assert line.endswith(f"  {info.description}  [{info.origin}; {state}]")
    assert any(line.startswith("mm_instant ") and "[built-in; stateful]" in line for line in lines)


@pytest.fixture(scope="module")
def sb3_zips(tmp_path_factory):
    """Untrained PPO models saved on the torque env and on Pendulum's spaces."""
    pytest.importorskip("stable_baselines3")
    return byo_plugins.untrained_sb3_zips(tmp_path_factory.mktemp("sb3"))


def test_an_sb3_zip_plays_and_one_of_other_spaces_is_refused(sb3_zips, tmp_path, capsys):
    from stable_baselines3 import PPO

    rc, summary = _evaluate(tmp_path / "ok", f"net=sb3:ppo:{sb3_zips['torque']}", seeds="1")
    assert rc == 0
    model = PPO.load(sb3_zips["torque"], device="cpu")
    want = compare(
        {"net": model}, scenario="paper_state_feedback", seeds=1, duration=DURATION
    )
    expected = aggregate(want.result("net").metrics["rms_error_norm"])
    assert _runs(summary)["net"]["metrics"]["rms_error_norm"] == json.loads(json.dumps(expected))
    value = f"sb3:ppo:{sb3_zips['pendulum']}"
    rc, _ = _evaluate(tmp_path / "bad", value)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith(f"{ERROR}--policy {value}: its observation space Box(")
    assert "does not match the env's Box(" in err and "(12,)" in err
    assert not (tmp_path / "bad").exists()


def test_a_label_is_what_precedes_an_equals_sign_outside_a_path():
    from phantom_mmac.evaluate.cli_policies import split_label

    assert split_label("a b=b:c") == ("a b", "b:c")
    assert split_label("sb3:ppo:/x/a=b.zip") == (None, "sb3:ppo:/x/a=b.zip")
    assert split_label("mod:attr") == (None, "mod:attr")
