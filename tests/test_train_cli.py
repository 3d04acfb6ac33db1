"""``phantom-mmac train``: smoke runs, the run folder, resume, and bad input (exit 2)."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

import phantom_mmac.cli as top_cli  # noqa: E402
from phantom_mmac.train.agents import load_learned_policy  # noqa: E402
from phantom_mmac.train.checkpoints import Checkpoints  # noqa: E402
from phantom_mmac.train.config import algorithm_class  # noqa: E402
from phantom_mmac.train.runner import TrainingRun  # noqa: E402

# Small and fast: 2 envs, 50-step episodes, frequent evaluations and checkpoints.
TINY = {
    "n_envs": 2,
    "env": {"duration": 0.25},
    "eval": {"freq": 128, "n_episodes": 2, "n_envs": 2},
    "final_eval": {"n_episodes": 2},
    "checkpoint": {"freq": 128, "keep": 2},
}
TINY_ALGO = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}},
    "sac": {"learning_starts": 100, "batch_size": 32, "train_freq": 4, "gradient_steps": 2},
    "td3": {"learning_starts": 100, "batch_size": 32, "train_freq": 4, "gradient_steps": 2},
}
for _algo in ("sac", "td3"):
    TINY_ALGO[_algo].update(buffer_size=2000, policy_kwargs={"net_arch": [16]})


def main(argv: list[str]) -> int:
    """``phantom-mmac train ARGV``: its exit status."""
    return top_cli.main(["train", *argv])


def tiny_config(tmp_path, algo, **changes):
    path = tmp_path / f"tiny_{algo}.yaml"
    path.write_text(yaml.safe_dump({**TINY, "algo": TINY_ALGO[algo], **changes}))
    return str(path)


def train(tmp_path, algo, *extra, out="run"):
    args = ["--task", "residual", "--algo", algo, "--config", tiny_config(tmp_path, algo)]
    return main([*args, "--out", str(tmp_path / out), "--quiet", *extra])


def one_line_error(capsys, *words):
    err = capsys.readouterr().err
    assert err.startswith("phantom-mmac train: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err
    return err


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_smoke_run_writes_a_loadable_model(tmp_path, algo):
    assert train(tmp_path, algo, "--timesteps", "500") == 0
    run = tmp_path / "run"
    for name in ("config.yaml", "versions.json", "model.zip", "model.json", "final_eval.json"):
        assert (run / name).is_file(), name
    assert (run / "best" / "model.zip").is_file() and (run / "eval" / "evaluations.npz").is_file()
    assert any((run / "tensorboard").rglob("events.out.tfevents.*"))
    assert json.loads((run / "checkpoints" / "latest.json").read_text())["num_timesteps"] >= 500
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["run"] == {"task": "residual", "algo": algo} and config["n_envs"] == 2
    versions = json.loads((run / "versions.json").read_text())
    assert {"python", "numpy", "torch", "stable_baselines3", "gymnasium"} <= set(versions)
    result = json.loads((run / "final_eval.json").read_text())
    assert set(result["agents"]) == {"final", "best", "baseline"}

    policy = load_learned_policy("residual", run / "model.zip")
    obs = np.tile(np.r_[0.0, 0.1, 0.5, 0.0, 0.0, 0.5, np.zeros(6)], (2, 1))
    first, _ = policy.predict(obs, episode_start=[True, True])
    second, _ = policy.predict(obs, episode_start=[True, True])
    assert first.shape == (2, 3)
    np.testing.assert_array_equal(first, second)


class Interrupt(BaseCallback):
    """Ctrl-C in the middle of a rollout, after some checkpoints."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt
        return True


class Capture(BaseCallback):
    """Records the timesteps and parameters the (resumed) training starts from."""

    def _on_training_start(self) -> None:
        self.start_timesteps = self.model.num_timesteps
        self.start_params = {k: v.clone() for k, v in self.model.policy.state_dict().items()}

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_resume_continues_the_interrupted_run_exactly(tmp_path, algo):
    total = {"total_timesteps": 1024}
    config = tiny_config(tmp_path, algo)
    whole = TrainingRun.create("residual", algo, config, total, tmp_path / "whole")
    whole.train(quiet=True)

    cut = TrainingRun.create("residual", algo, config, total, tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):
        cut.train(quiet=True, callbacks=[Interrupt(at=700)])
    saved = cut.checkpoints.latest()
    assert not (tmp_path / "cut" / "model.zip").exists()

    cls = algorithm_class(algo)
    checkpoint = cls.load(saved / "model.zip")
    capture = Capture()
    TrainingRun.open(tmp_path / "cut").train(resume=True, quiet=True, callbacks=[capture])
    assert capture.start_timesteps == checkpoint.num_timesteps < 700
    params = checkpoint.policy.state_dict()
    assert all(torch.equal(capture.start_params[k], params[k]) for k in params)

    # Same results as the uninterrupted run: final weights and every evaluation.
    a = cls.load(tmp_path / "whole" / "model.zip")
    b = cls.load(tmp_path / "cut" / "model.zip")
    assert a.num_timesteps == b.num_timesteps >= 1024
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    ea = np.load(tmp_path / "whole" / "eval" / "evaluations.npz")
    eb = np.load(tmp_path / "cut" / "eval" / "evaluations.npz")
    np.testing.assert_array_equal(ea["timesteps"], eb["timesteps"])
    np.testing.assert_array_equal(ea["results"], eb["results"])


def test_resume_via_cli_extends_a_finished_run(tmp_path, capsys):
    assert train(tmp_path, "ppo", "--timesteps", "256") == 0
    run = str(tmp_path / "run")
    assert main(["--resume", run, "--quiet"]) == 2
    one_line_error(capsys, "already has 256 of 256")
    assert main(["--resume", run, "--timesteps", "512", "--quiet"]) == 0
    assert json.loads((tmp_path / "run" / "model.json").read_text())["num_timesteps"] == 512
    assert yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["total_timesteps"] == 512


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("finished")
    assert train(tmp_path, "ppo", "--timesteps", "128") == 0
    return tmp_path / "run"


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--task", "nope", "--algo", "ppo"], ["unknown task 'nope'", "residual"]),
        (["--task", "residual", "--algo", "a2c"], ["unknown algorithm 'a2c'"]),
        (["--task", "residual", "--algo", "dqn"], ["needs a discrete action space"]),
        (["--task", "residual"], ["--task and --algo are required"]),
        (["--task", "residual", "--algo", "ppo", "--timesteps", "0"], ["--timesteps"]),
        (["--task", "residual", "--algo", "ppo", "--config", "/no/such.yaml"], ["cannot read"]),
        (["--resume", "/no/such/run"], ["not a run folder"]),
        # 10^12 plants need ~64 TB for θ alone: refused by the dry build, not a MemoryError
        (["--task", "residual", "--algo", "ppo", "--n-envs", str(10**12)], ["not enough memory"]),
    ],
)
def test_bad_arguments_exit_2(argv, words, capsys):
    assert main(argv) == 2
    one_line_error(capsys, *words)


@pytest.mark.parametrize(
    "config, words",
    [
        (
            {"total_timestep": 10},
            ["bad.yaml: total_timestep: got 10; Extra inputs are not permitted", "total_timesteps"],
        ),
        (
            {"eval": {"frequency": 10}},
            ["bad.yaml: eval.frequency: got 10; Extra", "accepted keys: freq, n_episodes, n_envs"],
        ),
        ({"algo": {"n_step": 64}}, ["algo.n_step: got 64; Extra inputs", "n_steps, n_epochs"]),
        ({"algo": {"seed": 1}}, ["algo.seed: got 1; Extra inputs are not permitted"]),
        ({"algo": {"n_steps": "64"}}, ["algo.n_steps: got '64'; Input should be a valid integer"]),
        (
            {"algo": {"learning_rate": "3e-4"}},
            ["algo.learning_rate: got '3e-4'; Input should be a valid number"],
        ),
        (
            {"algo": {"learning_rate": 0.0}},
            ["algo.learning_rate: got 0.0; Input should be greater than 0"],
        ),
        (
            {"algo": {"normalize_advantage": 1}},
            ["algo.normalize_advantage: got 1; Input should be a valid boolean"],
        ),
        (
            {"algo": {"policy_kwargs": {"net_arch": {"pi": [0]}}}},
            ["algo.policy_kwargs.net_arch.pi[0]: got 0; Input should be greater than or equal"],
        ),
        (
            {"algo": {"policy_kwargs": {"activation_fn": "swish"}}},
            ["activation_fn: got 'swish'; Input should be 'tanh', 'relu', 'elu', 'leaky_relu'"],
        ),
        ({"n_envs": 2.5}, ["bad.yaml: n_envs: got 2.5; Input should be a valid integer"]),
        ({"seed": -1}, ["bad.yaml: seed: got -1; Input should be greater than or equal to 0"]),
        ({"device": "tpu"}, ["device: got 'tpu'; Input should be 'cpu', 'cuda' or 'auto'"]),
        (
            {"normalize": {"norm_obs": "yes"}},
            ["normalize.norm_obs: got 'yes'; Input should be a valid boolean"],
        ),
        # the env's own checks, at the key they refuse
        (
            {"env": {"colour": "red"}},
            ["bad.yaml: env.colour: got an unexpected keyword argument 'colour'; accepted: "],
        ),
        ({"env": {"base": "nope"}}, ["bad.yaml: env.base: unknown policy name 'nope'; known: "]),
        (
            {"env": {"residual_bound": -1}},
            ["env.residual_bound: residual_bound must be finite real numbers > 0", "got -1"],
        ),
        ({"env": []}, ["bad.yaml: env: got []; Input should be a valid dictionary"]),
        (
            {"env": {"duration": "long"}},
            ["env.duration: duration must be a number of seconds or None, got 'long'"],
        ),
        ({"env": {"randomize": "maybe"}}, ["env.randomize: randomize must be a bool", "'maybe'"]),
        ({"env": {"delay": 1.5}}, ["env.delay: reset option 'delay' must be an integer in [0, 8]"]),
    ],
)
def test_bad_config_exits_2(tmp_path, config, words, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    out = str(tmp_path / "run")
    assert main(["--task", "residual", "--algo", "ppo", "--config", str(path), "--out", out]) == 2
    one_line_error(capsys, *words)
    assert not (tmp_path / "run").exists()


def test_unparsable_yaml_and_type_errors_of_argparse_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("algo: [unclosed\n")
    assert main(["--task", "residual", "--algo", "ppo", "--config", str(path)]) == 2
    one_line_error(capsys, "not valid YAML")
    assert main(["--task", "residual", "--algo", "ppo", "--timesteps", "many"]) == 2
    one_line_error(capsys, "--timesteps")


def test_existing_run_folder_is_not_overwritten(finished_run, capsys):
    argv = ["--task", "residual", "--algo", "ppo", "--out", str(finished_run), "--quiet"]
    assert main(argv) == 2
    one_line_error(capsys, "exists and is not empty", "--resume")
    assert main(["--resume", str(finished_run), "--seed", "3"]) == 2
    one_line_error(capsys, "--seed cannot be changed")
    assert main(["--resume", str(finished_run), "--algo", "sac"]) == 2
    one_line_error(capsys, "--algo sac does not match the run's ppo")


def test_missing_or_corrupt_checkpoint_exits_2(finished_run, tmp_path, capsys):
    run = tmp_path / "copy"
    shutil.copytree(finished_run, run)
    pointer_path = run / "checkpoints" / "latest.json"
    pointer = json.loads(pointer_path.read_text())
    folder = run / "checkpoints" / pointer["checkpoint"]
    resume = ["--resume", str(run), "--timesteps", "512", "--quiet"]

    model = folder / "model.zip"
    original = model.read_bytes()
    corrupted = bytearray(original)
    corrupted[len(corrupted) // 2] ^= 0xFF
    model.write_bytes(bytes(corrupted))
    assert main(resume) == 2
    one_line_error(capsys, "corrupt", "model.zip")
    model.write_bytes(original)

    # A consistent checkpoint (checksums updated) of another observation layout.
    meta_path = folder / "model.json"
    meta = json.loads(meta_path.read_text())
    meta["obs_layout"] = "residual-v0"
    meta_path.write_text(json.dumps(meta))
    pointer["sha256"]["model.json"] = hashlib.sha256(meta_path.read_bytes()).hexdigest()
    pointer_path.write_text(json.dumps(pointer))
    assert main(resume) == 2
    one_line_error(capsys, "observation layout 'residual-v0'")

    pointer_path.unlink()
    assert main(resume) == 2
    one_line_error(capsys, "no checkpoint")


def test_interrupted_checkpoint_write_keeps_the_last_one(finished_run, tmp_path):
    run = tmp_path / "copy"
    shutil.copytree(finished_run, run)
    checkpoints = Checkpoints(run / "checkpoints")
    before = checkpoints.latest()

    class Interrupted:
        """A model whose save is cut short, as by Ctrl-C or a crash."""

        num_timesteps = 10**6

        def save(self, path):
            path.write_bytes(b"half a zip")
            raise KeyboardInterrupt

        def get_vec_normalize_env(self):
            return None

    with pytest.raises(KeyboardInterrupt):
        checkpoints.save(Interrupted(), {}, {})
    assert checkpoints.latest() == before
    assert not list((run / "checkpoints").glob(".tmp-*"))  # the half-written one is gone


def test_resume_after_an_interrupted_final_evaluation_finishes_the_run(finished_run, tmp_path):
    # stopped after its last checkpoint, before the final model and evaluation were written
    run = tmp_path / "copy"
    shutil.copytree(finished_run, run)
    expected = json.loads((run / "final_eval.json").read_text())
    for name in ("model.zip", "model.json", "final_eval.json"):
        (run / name).unlink()
    assert main(["--resume", str(run), "--quiet"]) == 0
    assert json.loads((run / "final_eval.json").read_text()) == expected  # same model, seeds
    assert json.loads((run / "model.json").read_text())["num_timesteps"] == 128


def test_leftovers_of_a_killed_process_are_removed_on_resume(finished_run, tmp_path):
    # what SIGKILL during a checkpoint write and during an atomic file write leaves
    run = tmp_path / "copy"
    shutil.copytree(finished_run, run)
    tmp_checkpoint = run / "checkpoints" / ".tmp-step_000000099999-12345"
    tmp_checkpoint.mkdir()
    (tmp_checkpoint / "replay_buffer.pkl").write_bytes(b"x" * 1000)
    tmp_file = run / ".final_eval.json.tmp-12345"
    tmp_file.write_text("{")
    assert main(["--resume", str(run), "--timesteps", "256", "--quiet"]) == 0
    assert not tmp_checkpoint.exists() and not tmp_file.exists()
    assert json.loads((run / "final_eval.json").read_text())["num_timesteps"] == 256
