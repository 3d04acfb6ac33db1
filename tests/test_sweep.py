"""``phantom-mmac sweep`` with the real Optuna: the storage, the trial table and the run folders
agree; resuming continues the same study and draws what an uninterrupted sweep draws; an
interrupted trial is retried; bad sweep files are exit 2 with one line; a LocalCluster sweep
gives the in-process numbers."""

from __future__ import annotations

import copy
import csv
import json
import os
import signal
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")
optuna = pytest.importorskip("optuna")

import phantom_mmac.cli as top_cli  # noqa: E402
from phantom_mmac.train import config as cfg  # noqa: E402
from phantom_mmac.train import sweep  # noqa: E402
from phantom_mmac.train.sweep_config import load_sweep  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
# Tiny trials (about a second each): 2 envs, 50-step episodes, 200 steps, 2 held-out plants.
SWEEP = {
    "task": "residual",
    "algo": "sac",
    "config": {
        "n_envs": 2,
        "env": {"duration": 0.25},
        "eval": {"freq": 0, "n_episodes": 1, "n_envs": 1},
        "final_eval": {"n_episodes": 2},
        "checkpoint": {"freq": 100000, "keep": 1},
        "algo": {
            "learning_starts": 100,
            "batch_size": 32,
            "train_freq": 4,
            "gradient_steps": 2,
            "buffer_size": 2000,
            "policy_kwargs": {"net_arch": [16]},
        },
    },
    "search": {
        "algo.learning_rate": {"type": "float", "low": 1.0e-4, "high": 1.0e-2, "log": True},
        "algo.gamma": {"type": "float", "low": 0.9, "high": 0.999},
        "algo.batch_size": {"type": "int", "low": 16, "high": 64, "step": 16},
        "algo.policy_kwargs.net_arch": {"type": "categorical", "choices": [[16], [32, 32]]},
    },
    "sampler": {"seed": 3},
    "vary_seed": True,
    "study_name": "tiny",
}


def write_sweep(folder: Path, data=SWEEP, name="tiny.yaml") -> str:
    path = folder / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def run_sweep(config: str, out: Path, trials: int, *extra: str) -> int:
    argv = ["sweep", "--config", config, "--trials", str(trials), "--timesteps", "200"]
    return top_cli.main([*argv, "--out", str(out), "--quiet", *extra])


def study_of(out: Path):
    return optuna.load_study(study_name="tiny", storage=f"sqlite:///{out / 'study.db'}")


def one_line_error(capsys, *words):
    err = capsys.readouterr().err
    assert err.startswith("phantom-mmac sweep: error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err, err
    return err


@pytest.fixture(scope="module")
def two_trials(tmp_path_factory):
    """A 2-trial sweep run in one go (shared: several tests compare against it)."""
    folder = tmp_path_factory.mktemp("sweep")
    config = write_sweep(folder)
    assert run_sweep(config, folder / "out", 2) == 0
    return folder / "out"


def params_and_values(study):
    return [
        (t.params, t.value, t.user_attrs["train_seed"])
        for t in study.trials
        if t.state == optuna.trial.TrialState.COMPLETE
    ]


def test_storage_table_and_run_folders_agree(two_trials):
    study = study_of(two_trials)
    trials = study.trials
    assert [t.state.name for t in trials] == ["COMPLETE", "COMPLETE"]
    with open(two_trials / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["trial"]) for r in rows] == [0, 1]
    for t, row in zip(trials, rows, strict=True):
        run = two_trials / "trials" / f"{t.number:04d}"
        final_eval = json.loads((run / "final_eval.json").read_text())
        # the objective in the storage is what the run folder reports, and the table's, exactly
        assert t.value == final_eval["agents"]["final"]["mean_reward"] == float(row["value"])
        assert row["run"] == f"trials/{t.number:04d}"
        resolved = yaml.safe_load((run / "config.yaml").read_text())
        # vary_seed: slot k trains with seed 0 + k, recorded in the storage and the table
        assert t.user_attrs["train_seed"] == t.number == resolved["seed"] == int(row["train_seed"])
        assert resolved["total_timesteps"] == 200 == final_eval["num_timesteps"]
        assert (
            resolved["algo"]["learning_rate"]
            == t.params["algo.learning_rate"]
            == float(row["algo.learning_rate"])
        )
        assert resolved["algo"]["gamma"] == t.params["algo.gamma"]
        assert resolved["algo"]["batch_size"] == t.params["algo.batch_size"] in (16, 32, 48, 64)
        assert 1.0e-4 <= t.params["algo.learning_rate"] <= 1.0e-2
        net_arch = resolved["algo"]["policy_kwargs"]["net_arch"]
        assert json.dumps(net_arch) == t.params["algo.policy_kwargs.net_arch"]
        assert json.loads(row["algo.policy_kwargs.net_arch"]) == net_arch
        # the trial's overlay file is a train --config that resolves to the run's config
        overlay = run.with_suffix(".yaml")
        again = cfg.resolve("residual", "sac", overlay, {})
        # (SB3's SAC writes use_sde into the policy_kwargs it is given, and config.yaml is
        # written after the model is built)
        resolved["algo"]["policy_kwargs"].pop("use_sde", None)
        assert {"run": resolved["run"], **again} == resolved
    assert trials[0].params != trials[1].params
    best = max(trials, key=lambda t: t.value)
    markdown = (two_trials / "trials.md").read_text()
    assert f"Best: trial {best.number}, final.mean_reward = {best.value:.6g}." in markdown
    assert (two_trials / "objective.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    recorded = json.loads((two_trials / "sweep.json").read_text())
    assert recorded["study_name"] == "tiny" and recorded["sweep"] == study.user_attrs["sweep"]


def test_resume_continues_the_study_and_draws_as_one_run(two_trials, tmp_path):
    config = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert run_sweep(config, out, 1) == 0
    assert len(study_of(out).trials) == 1
    assert run_sweep(config, out, 2) == 0  # the same command with more trials adds to it
    assert len(optuna.get_all_study_names(f"sqlite:///{out / 'study.db'}")) == 1
    # the sampler of slot k is seeded seed + k: stopped after 1 trial and resumed, the sweep
    # draws the same parameters and trains to the same objective bit for bit
    assert params_and_values(study_of(out)) == params_and_values(study_of(two_trials))
    assert run_sweep(config, out, 2) == 0  # already there: nothing runs
    assert len(study_of(out).trials) == 2


def test_an_interrupted_trial_is_kept_out_and_retried(two_trials, tmp_path, monkeypatch, capsys):
    config = write_sweep(tmp_path)
    out = tmp_path / "out"
    real = sweep.run_trial

    def interrupted(*args, **kwargs):  # Ctrl-C while the first trial trains
        os.kill(os.getpid(), signal.SIGINT)
        raise AssertionError("the signal handler raises before this line")

    monkeypatch.setattr(sweep, "run_trial", interrupted)
    assert run_sweep(config, out, 2) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted by SIGINT; 0 of 2 trials done" in err, err
    command = err.split("continue with: ")[1].split()
    (trial,) = study_of(out).trials
    assert trial.state.name == "FAIL" and trial.user_attrs["failure"] == "interrupted"

    monkeypatch.setattr(sweep, "run_trial", real)
    assert top_cli.main(command[1:]) == 0  # the printed command continues the study
    study = study_of(out)
    assert [t.state.name for t in study.trials] == ["FAIL", "COMPLETE", "COMPLETE"]
    assert study.trials[1].user_attrs["retry_of"] == 0
    assert study.trials[1].params == trial.params
    # the retry keeps the slot (train seed 0) and the draws go on as if never stopped
    assert params_and_values(study) == params_and_values(study_of(two_trials))
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["state"], r["error"]) for r in rows] == [
        ("FAIL", "interrupted"),
        ("COMPLETE", ""),
        ("COMPLETE", ""),
    ]


def test_a_trial_a_killed_sweep_left_running_is_failed_and_retried(two_trials, tmp_path):
    config = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert run_sweep(config, out, 1) == 0
    # what a SIGKILLed sweep leaves: trial 1 asked (slot 1, its parameters drawn) and RUNNING
    study = study_of(out)
    spec = load_sweep(config, 200)
    study.sampler = sweep.make_sampler(spec, 1)
    orphan = study.ask()
    for p in spec.params:
        p.suggest(orphan)
    orphan.set_user_attr("sweep_folder", str(out.absolute()))
    orphan.set_user_attr("slot", 1)
    assert run_sweep(config, out, 2) == 0
    study = study_of(out)
    assert [t.state.name for t in study.trials] == ["COMPLETE", "FAIL", "COMPLETE"]
    assert "failure" not in study.trials[1].user_attrs  # killed: not counted, retried
    assert study.trials[2].user_attrs["retry_of"] == 1
    assert params_and_values(study) == params_and_values(study_of(two_trials))
    with open(out / "trials.csv") as f:
        assert [r["error"] for r in csv.DictReader(f)] == ["", "killed", ""]


def test_a_failing_trial_is_recorded_and_counted(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise ValueError("policy torque is not finite\nsecond line")

    monkeypatch.setattr(sweep, "run_trial", broken)
    out = tmp_path / "out"
    assert run_sweep(write_sweep(tmp_path), out, 2) == 0
    study = study_of(out)
    assert [t.state.name for t in study.trials] == ["FAIL", "FAIL"]
    assert study.trials[0].user_attrs["error"] == "ValueError: policy torque is not finite"
    assert "No trial has completed yet." in (out / "trials.md").read_text()


def bad(path: str, value):
    data = copy.deepcopy(SWEEP)
    *parents, leaf = path
    node = data
    for key in parents:
        node = node[key]
    if value is KeyError:
        del node[leaf]
    else:
        node[leaf] = value
    return data


LR = ("search", "algo.learning_rate")
ACCEPTED_TOP = "accepted keys: task, algo, config, search, objective, sampler, vary_seed"
BAD = [
    (bad(("colour",), 1), f"colour: got 1; Extra inputs are not permitted; {ACCEPTED_TOP}"),
    (bad(("search",), {}), "search: got {}; Dictionary should have at least 1 item"),
    (
        bad(("search", "algo.gammma"), {"type": "float", "low": 0.9, "high": 0.99}),
        "search.algo.gammma: not a key of the train config",
    ),
    (
        bad(("search", "env.duratio"), {"type": "float", "low": 0.1, "high": 0.2}),
        "search.env.duratio: not a key of the train config",
    ),
    (
        bad((*LR, "type"), "uniform"),
        "search.algo.learning_rate: got {'high': 0.01, 'log': True, 'low': 0.0001, 'type': "
        "'uniform'}; Input tag 'uniform' found using 'type' does not match any of the expected "
        "tags: 'float', 'int', 'categorical'",
    ),
    (bad((*LR, "high"), 1.0e-4), "search.algo.learning_rate.high: got 0.0001; must be > low"),
    (bad((*LR, "low"), 0.0), "search.algo.learning_rate.log: got True; needs low > 0 (low: 0.0)"),
    (bad((*LR, "low"), KeyError), "search.algo.learning_rate.low: Field required"),
    (
        bad((*LR, "low"), "small"),
        "search.algo.learning_rate.low: got 'small'; Input should be a valid number",
    ),
    (bad((*LR, "log"), "yes"), "search.algo.learning_rate.log: got 'yes'; Input should be a valid"),
    (
        bad((*LR, "step"), 0.1),
        "search.algo.learning_rate.step: got 0.1; a step cannot be combined with log: true",
    ),
    (
        bad((*LR, "scale"), 2),
        "search.algo.learning_rate.scale: got 2; Extra inputs are not permitted; accepted keys: "
        "type, low, high, log, step",
    ),
    (
        bad(("search", "algo.batch_size", "low"), 16.5),
        "search.algo.batch_size.low: got 16.5; Input should be a valid integer",
    ),
    (
        bad(("search", "algo.batch_size", "step"), 0),
        "search.algo.batch_size.step: got 0; Input should be greater than 0",
    ),
    (
        bad(("search", "algo.gamma", "type"), "int"),
        "search.algo.gamma.low: got 0.9; Input should be a valid integer",
    ),
    (
        bad(("search", "algo.policy_kwargs.net_arch", "choices"), []),
        "search.algo.policy_kwargs.net_arch.choices: got []; List should have at least 1 item",
    ),
    (
        bad(("search", "algo.policy_kwargs.net_arch", "choices"), [[16], [16]]),
        "search.algo.policy_kwargs.net_arch.choices: got [[16], [16]]; [16] is listed twice",
    ),
    (  # a choice the train config's schema refuses
        bad(("search", "algo.policy_kwargs.net_arch", "choices"), [[16], [0]]),
        "search.algo.policy_kwargs.net_arch.choices[1]: got 0; Input should be greater than or "
        "equal to 1",
    ),
    (
        bad(("search", "algo.learning_starts"), {"type": "float", "low": 1, "high": 9}),
        "search.algo.learning_starts.low: got 1.0; Input should be a valid integer",
    ),
    (  # a bound the env refuses
        bad(("search", "env.residual_bound"), {"type": "float", "low": -0.1, "high": 0.1}),
        "search.env.residual_bound.low: residual_bound must be finite real numbers > 0",
    ),
    (
        bad(("search", "seed"), {"type": "int", "low": 0, "high": 9}),
        "vary_seed: got True; cannot be true while search has seed",
    ),
    (
        bad(("objective",), {"metric": "final.return"}),
        "objective.metric: got 'final.return'; Input should be 'final.mean_reward', "
        "'final.tracking_rms_rad', 'best.mean_reward' or 'best.tracking_rms_rad'",
    ),
    (
        bad(("objective",), {"direction": "up"}),
        "objective.direction: got 'up'; Input should be 'maximize' or 'minimize'",
    ),
    (
        bad(("objective",), {"metric": "best.mean_reward"}),
        "objective.metric: best.mean_reward needs evaluations (eval.freq >= 1)",
    ),
    (bad(("sampler",), {"name": "grid"}), "sampler.name: got 'grid'; Input should be 'tpe' or "),
    (bad(("sampler",), {"seed": -1}), "sampler.seed: got -1; Input should be greater than or "),
    (bad(("vary_seed",), "no"), "vary_seed: got 'no'; Input should be a valid boolean"),
    (bad(("task",), "juggle"), "task: got 'juggle'; Input should be 'residual' or 'switching'"),
    (bad(("algo",), "a2c"), "algo: got 'a2c'; Input should be 'ppo', 'sac', 'td3' or 'dqn'"),
    (bad(("algo",), KeyError), "algo: Field required"),
    (bad(("algo",), "dqn"), "algo: algorithm 'dqn' needs a discrete action space"),
    (bad(("config", "n_envs"), 0), "config.n_envs: got 0; Input should be greater than or equal"),
    (
        bad(("config", "colour"), 1),
        "config.colour: got 1; Extra inputs are not permitted; accepted keys: total_timesteps, ",
    ),
]


@pytest.mark.parametrize(("data", "message"), BAD, ids=[m.split(": ")[0] for _, m in BAD])
def test_a_bad_sweep_file_is_exit_2_with_the_key_path(tmp_path, capsys, data, message):
    config = write_sweep(tmp_path, data)
    assert run_sweep(config, tmp_path / "out", 2) == 2
    one_line_error(capsys, f"{config}: {message}")
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--trials", "0"], "--trials must be an integer >= 1, got 0"),
        (["--timesteps", "0"], "--timesteps must be an integer >= 1, got 0"),
        (["--workers", "2"], "--workers goes with --scheduler local"),
        (["--storage", "no-url"], "--storage 'no-url': not a database URL"),
        (["--storage", "nosuchdb://h/x"], "--storage nosuchdb://h/x: "),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1: cannot connect"),
    ],
)
def test_bad_arguments_are_exit_2_before_anything_runs(tmp_path, capsys, argv, message):
    config = write_sweep(tmp_path)
    args = ["sweep", "--config", config, "--trials", "2", "--out", str(tmp_path / "out")]
    assert top_cli.main([*args, *argv]) == 2
    one_line_error(capsys, message)
    assert not (tmp_path / "out" / "trials").exists()


def test_a_study_made_with_another_definition_is_refused(two_trials, tmp_path, capsys):
    changed = copy.deepcopy(SWEEP)
    changed["search"]["algo.gamma"]["high"] = 0.99
    storage = f"sqlite:///{two_trials / 'study.db'}"
    assert run_sweep(write_sweep(tmp_path, changed), tmp_path / "o", 3, "--storage", storage) == 2
    one_line_error(capsys, "study 'tiny' in", "(search.algo.gamma.high differs)")
    assert len(study_of(two_trials).trials) == 2


def test_the_shipped_sweep_file_is_valid():
    spec = load_sweep(REPO / "examples" / "sweeps" / "residual_sac.yaml")
    assert (spec.task, spec.algo, spec.study_name) == ("residual", "sac", "residual_sac")
    assert {
        "algo.learning_rate",
        "algo.gamma",
        "algo.tau",
        "algo.policy_kwargs.net_arch",
        "env.residual_bound",
    } <= {p.path for p in spec.params}
    assert (spec.metric, spec.direction) == ("final.tracking_rms_rad", "minimize")


@pytest.mark.parametrize(
    ("objective", "direction"),
    [
        ({}, "maximize"),
        ({"metric": "final.tracking_rms_rad"}, "minimize"),
        ({"metric": "best.mean_reward", "direction": "minimize"}, "minimize"),
    ],
)
def test_the_objective_is_read_from_final_eval(two_trials, tmp_path, objective, direction):
    data = copy.deepcopy(SWEEP)
    data["objective"] = objective
    data["config"]["eval"]["freq"] = 100  # best.* needs evaluations
    spec = load_sweep(write_sweep(tmp_path, data))
    assert spec.direction == direction
    final_eval = json.loads((two_trials / "trials" / "0000" / "final_eval.json").read_text())
    final_eval["agents"]["best"] = {"mean_reward": -1.5, "tracking_rms_rad": [0.01, 0.02, 0.06]}
    expected = {
        "final.mean_reward": final_eval["agents"]["final"]["mean_reward"],
        "final.tracking_rms_rad": sum(final_eval["agents"]["final"]["tracking_rms_rad"]) / 3,
        "best.mean_reward": -1.5,
    }[spec.metric]
    assert spec.objective(final_eval) == expected


def test_a_local_cluster_sweep_gives_the_in_process_numbers(two_trials, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    assert run_sweep(write_sweep(tmp_path), out, 2, "--scheduler", "local") == 0
    # both trials are startup draws (seeded by slot), so the order the two workers finish in
    # does not matter: the same parameters, the same objective bit for bit
    assert sorted(map(repr, params_and_values(study_of(out)))) == sorted(
        map(repr, params_and_values(study_of(two_trials)))
    )
