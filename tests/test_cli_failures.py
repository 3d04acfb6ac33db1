"""How ``phantom-mmac evaluate`` and ``phantom-mmac train`` fail: bad input is one line and exit
2 before any computing, concurrent runs never share a folder, SIGINT/SIGTERM end with 130/143
and keep what finished, reset options name the bad key.

The command-line cases run the installed ``phantom-mmac`` in a subprocess, with tiny budgets;
signals are sent once a readiness line or file has appeared, never after a fixed sleep."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import phantom_mmac  # noqa: F401  (registers the env ids)
import phantom_mmac.cli as top_cli
from phantom_mmac.evaluate import cli as evaluate_cli
from phantom_mmac.evaluate.cli_common import MAX_DURATION, usable_cores
from phantom_mmac.evaluate.scenarios import MAX_SEEDS
from phantom_mmac.pretrained import PRETRAINED_DIR, rl_available

REPO = Path(__file__).resolve().parents[1]
COMMAND = REPO / ".venv" / "bin" / "phantom-mmac"
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
TIMEOUT = 300  # s: a hung command fails the test instead of hanging the suite
DT = 0.005  # s, the control period
needs_rl = pytest.mark.skipif(not rl_available(), reason="needs the rl extra")

pytestmark = pytest.mark.skipif(not COMMAND.is_file(), reason="phantom-mmac is not installed")


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(COMMAND), *args],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=cwd,
        timeout=TIMEOUT,
        check=False,
    )


def one_line(stderr: str, prefix: str) -> str:
    """The single line of ``stderr`` (checks: exactly one, no traceback, ``prefix``)."""
    assert "Traceback" not in stderr, stderr
    assert stderr.endswith("\n") and stderr.count("\n") == 1, stderr
    assert stderr.startswith(prefix), stderr
    return stderr


def last_line(stderr: str) -> str:
    """The last line of a stderr that may hold a progress bar before it (no traceback)."""
    assert "Traceback" not in stderr, stderr
    return stderr.replace("\r", "\n").rstrip("\n").rsplit("\n", 1)[-1]


def wait_for(predicate, proc: subprocess.Popen, what: str) -> None:
    """Poll ``predicate`` until true; fail if ``proc`` ends first or TIMEOUT passes."""
    deadline = time.monotonic() + TIMEOUT
    while not predicate():
        assert proc.poll() is None, f"ended before {what}: {proc.communicate()}"
        assert time.monotonic() < deadline, f"no {what} after {TIMEOUT} s"
        time.sleep(0.02)


EVALUATE = "phantom-mmac evaluate: error: "
TRAIN = "phantom-mmac train: error: "
TINY_EVAL = ["--scenario", "paper_state_feedback", "--policy", "pd", "--seeds", "1"]


# ------------------------------------------------------------------- evaluate: the episode length


def test_evaluate_plays_the_requested_duration_beyond_the_default(tmp_path):
    # 30 s > the scenarios' 24 s: the env owns the episode length (no registered TimeLimit)
    proc = cli("evaluate", *TINY_EVAL, "--duration", "30", "--workers", "1", "--quiet",
               "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    (folder,) = tmp_path.iterdir()
    config = json.loads((folder / "config.json").read_text())
    assert [s["duration"] for s in config["scenarios"]] == [30.0]
    traces = np.load(folder / "traces" / "paper_state_feedback__pd.npz")
    assert traces["t"].shape == (round(30.0 / DT),) == (6000,)
    np.testing.assert_allclose(traces["t"][-1], 30.0)
    assert traces["valid"].all()  # every one of the 6000 steps was played


# ------------------------------------------------------------------- output folders

def _bad_out(tmp_path: Path, case: str) -> Path:
    (tmp_path / "a_file").write_text("not a folder")
    return {
        "a file": tmp_path / "a_file",
        "under a file": tmp_path / "a_file" / "x",
        "in /proc": Path("/proc/phantom_mmac_x"),
    }[case]


OUT_CASES = {
    "a file": "exists and is not a folder",
    "under a file": "a parent of it is a file",
    "in /proc": "cannot create it",
}


@pytest.mark.parametrize("case", OUT_CASES)
def test_evaluate_bad_out_folder_is_one_line_before_any_episode(tmp_path, case):
    out = _bad_out(tmp_path, case)
    proc = cli("evaluate", *TINY_EVAL, "--duration", "0.5", "--out", str(out))
    assert proc.returncode == 2
    assert OUT_CASES[case] in one_line(proc.stderr, EVALUATE + f"--out {out}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@needs_rl
@pytest.mark.parametrize("case", OUT_CASES)
def test_train_bad_out_folder_is_one_line(tmp_path, case):
    out = _bad_out(tmp_path, case)
    proc = cli("train", "--task", "residual", "--algo", "ppo", "--timesteps", "64",
               "--out", str(out), "--quiet")
    assert proc.returncode == 2
    assert OUT_CASES[case] in one_line(proc.stderr, TRAIN + f"--out {out}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_evaluate_unwritable_out_folder(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    rc = top_cli.main(["evaluate", *TINY_EVAL, "--out", str(locked / "x")])
    assert rc == 2 and not (locked / "x").exists()


# ------------------------------------------------------------------- learned agents


def _agent_files(tmp_path: Path, case: str) -> Path:
    """A model file of the broken kind ``case`` (copies of the shipped agents)."""
    model = tmp_path / f"{case.replace(' ', '_')}.zip"
    source = "switching_dqn" if case == "another task" else "residual_sac"
    data = bytearray((PRETRAINED_DIR / f"{source}.zip").read_bytes())
    if case == "corrupted":
        data[len(data) // 2] ^= 0xFF  # a flipped byte inside a member: its CRC fails
    if case == "not a zip":
        data = bytearray(b"PK but not a zip")
    model.write_bytes(bytes(data))
    if case != "no metadata":
        meta = (PRETRAINED_DIR / f"{source}.json").read_text()
        model.with_suffix(".json").write_text(meta)
    return model


AGENT_CASES = {
    "corrupted": "is corrupt",
    "not a zip": "is not a readable zip",
    "no metadata": "no metadata",
    "another task": "an agent of task 'switching', not 'residual'",
}


@needs_rl
@pytest.mark.parametrize("case", AGENT_CASES)
def test_bad_agent_file_is_refused_before_any_episode(tmp_path, case, monkeypatch, capsys):
    model = _agent_files(tmp_path, case)

    def no_episodes(*args, **kwargs):
        raise AssertionError("an episode ran before the agent file was checked")

    monkeypatch.setattr(evaluate_cli, "run_all", no_episodes)
    argv = ["--scenario", "paper_state_feedback", "--policy", f"residual:{model}"]
    rc = top_cli.main(["evaluate", *argv, "--seeds", "1", "--out", str(tmp_path / "out")])
    assert rc == 2
    err = one_line(capsys.readouterr().err, EVALUATE + f"--policy residual:{model}")
    assert AGENT_CASES[case] in err
    assert not (tmp_path / "out").exists()


@needs_rl
def test_corrupted_agent_through_the_command(tmp_path):
    model = _agent_files(tmp_path, "corrupted")
    proc = cli("evaluate", "--policy", f"residual:{model}", "--seeds", "1", "--out",
               str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "is corrupt" in one_line(proc.stderr, EVALUATE)


# ------------------------------------------------------------------- seeds and workers


def test_absurd_seed_count_is_refused_with_the_limit(tmp_path):
    proc = cli("evaluate", "--seeds", "1000000000", "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    err = one_line(proc.stderr, EVALUATE + "argument --seeds")
    assert f"at most {MAX_SEEDS}" in err and "1000000000" in err
    # the limit itself is accepted; one more is not (the scenario seed blocks are 10000 apart)
    parser = top_cli.build_parser()
    assert parser.parse_args(["evaluate", "--seeds", str(MAX_SEEDS)]).seeds == MAX_SEEDS == 10_000
    with pytest.raises(SystemExit) as refused:
        parser.parse_args(["evaluate", "--seeds", str(MAX_SEEDS + 1)])
    assert refused.value.code == 2


def test_a_duration_whose_traces_exceed_the_memory_is_refused(tmp_path, monkeypatch, capsys):
    def no_episodes(*args, **kwargs):
        raise AssertionError("an episode ran")

    monkeypatch.setattr(evaluate_cli, "run_all", no_episodes)
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    # a batch of 128 episodes of this many seconds holds 241 bytes per episode and 5 ms step:
    # twice the memory (within the one-day limit of --duration up to 1.6 TB of memory)
    batch = evaluate_cli.MAX_BATCH
    duration = 2 * total / (evaluate_cli.TRACE_BYTES_PER_STEP * batch) * DT
    assert duration <= MAX_DURATION
    argv = [*TINY_EVAL[:-1], str(batch), "--duration", f"{duration:.6g}", "--workers", "1"]
    assert top_cli.main(["evaluate", *argv, "--out", str(tmp_path / "out")]) == 2
    err = one_line(capsys.readouterr().err, EVALUATE + "--duration ")
    assert f"more than this machine's {total / 1e9:.3g} GB" in err
    assert not (tmp_path / "out").exists()


def test_trace_bytes_per_step_is_what_the_runner_holds():
    import dataclasses

    from phantom_mmac.evaluate import runner
    from phantom_mmac.evaluate.scenarios import SCENARIOS, PolicyRun

    sc = dataclasses.replace(SCENARIOS["paper_state_feedback"], duration=0.05)
    tr, _ = runner.play(sc, PolicyRun("pd", "pd"), [0, 1])
    per_step = [v for v in tr.values() if v.ndim >= 2 and v.shape[:2] == (2, 10)]
    assert sum(v.nbytes for v in per_step) / (2 * 10) == evaluate_cli.TRACE_BYTES_PER_STEP


def test_workers_are_capped_at_the_usable_cores(tmp_path):
    cores = len(os.sched_getaffinity(0))
    assert usable_cores() == cores
    proc = cli("evaluate", *TINY_EVAL, "--duration", "0.5", "--workers", "100", "--quiet",
               "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert f"--workers 100 capped at {cores} (usable cores)" in proc.stderr
    (folder,) = tmp_path.iterdir()
    assert json.loads((folder / "config.json").read_text())["workers"] == cores


# ------------------------------------------------------------------- duplicates


def test_a_scenario_and_a_policy_named_twice_run_once(tmp_path, capsys):
    twice = ["--scenario", "paper_state_feedback"] * 2 + ["--policy", "pd"] * 2
    argv = [*twice, "--seeds", "1", "--duration", "0.05", "--workers", "1", "--quiet"]
    assert top_cli.main(["evaluate", *argv, "--out", str(tmp_path)]) == 0
    (folder,) = tmp_path.iterdir()
    rows = (folder / "summary.csv").read_text().splitlines()[1:]
    assert len(rows) == 1 and rows[0].startswith("paper_state_feedback,pd,")
    capsys.readouterr()
    assert top_cli.main(["evaluate", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert help_text.count("given twice runs once") == 2  # --scenario and --policy say so


# ------------------------------------------------------------------- interrupts: evaluate


def _evaluate_until_interrupted(out: Path, workers: str, sig: int) -> subprocess.CompletedProcess:
    """Three runs of 10 s episodes; ``sig`` as soon as the progress bar shows the first done
    (with 1 worker the second has just started, with 2 the third: neither can have ended)."""
    argv = [str(COMMAND), "evaluate", "--scenario", "paper_state_feedback", "--policy", "pd",
            "--policy", "computed_torque", "--policy", "cac", "--seeds", "1", "--duration", "10",
            "--workers", workers, "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    seen = b""
    deadline = time.monotonic() + TIMEOUT
    while b"1/3" not in seen:
        chunk = os.read(proc.stderr.fileno(), 4096)
        assert chunk and time.monotonic() < deadline, seen.decode(errors="replace")
        seen += chunk
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=TIMEOUT)
    return subprocess.CompletedProcess(argv, proc.returncode, stdout.decode(),
                                       (seen + stderr).decode())


@pytest.mark.parametrize("workers, sig", [("1", signal.SIGINT), ("2", signal.SIGTERM)])
def test_interrupted_evaluate_keeps_the_finished_runs(tmp_path, workers, sig):
    proc = _evaluate_until_interrupted(tmp_path, workers, sig)
    assert proc.returncode == 128 + sig  # 130, 143
    (folder,) = tmp_path.iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    runs = set(summary["scenarios"]["paper_state_feedback"]["runs"])
    # one worker plays the runs in order; two play the first two side by side, either may end
    # first (with a cold compilation cache the order is a race)
    assert runs == {"pd"} if workers == "1" else runs and runs <= {"pd", "computed_torque"}
    line = last_line(proc.stderr)
    assert line == (
        f"phantom-mmac evaluate: interrupted by {signal.Signals(sig).name}; wrote the "
        f"{len(runs)} finished of 3 runs to {folder} (summary marked incomplete)"
    )
    assert summary["config"]["complete"] is False
    assert summary["config"]["interrupted_by"] == signal.Signals(sig).name
    # the scenario did not finish, so no claim is judged on it
    assert {c["verdict"] for c in summary["claims"]} == {"not evaluated"}
    csv_rows = (folder / "summary.csv").read_text().splitlines()[1:]
    assert sorted(r.split(",")[1] for r in csv_rows) == sorted(runs)
    assert "**Incomplete**" in (folder / "report.md").read_text()
    assert not [p for p in folder.rglob("*") if ".tmp" in p.name]


def test_a_signal_while_writing_takes_effect_once_the_folder_is_whole(tmp_path, monkeypatch,
                                                                      capsys):
    from phantom_mmac.evaluate import report

    write = report.write_run_folder

    def signalled_write(*args):
        os.kill(os.getpid(), signal.SIGTERM)  # delivered before the first file is written
        return write(*args)

    monkeypatch.setattr(report, "write_run_folder", signalled_write)
    argv = [*TINY_EVAL, "--duration", "0.05", "--workers", "1", "--quiet", "--out", str(tmp_path)]
    assert top_cli.main(["evaluate", *argv]) == 143
    (folder,) = tmp_path.iterdir()
    assert capsys.readouterr().err == (
        f"phantom-mmac evaluate: interrupted by SIGTERM; wrote all 1 runs to {folder}\n"
    )
    names = {p.name for p in folder.iterdir()}
    assert {"config.json", "summary.json", "summary.csv", "report.md", "traces"} <= names
    assert json.loads((folder / "summary.json").read_text())["config"]["complete"] is True


def test_evaluate_interrupted_before_a_run_finished_leaves_no_run_folder(tmp_path, monkeypatch,
                                                                        capsys):
    from phantom_mmac._runtime import Interrupted

    def interrupted(*args):
        raise Interrupted(signal.SIGINT)

    monkeypatch.setattr(evaluate_cli, "run_all", interrupted)
    argv = [*TINY_EVAL, "--duration", "0.05", "--quiet", "--out", str(tmp_path / "out")]
    assert top_cli.main(["evaluate", *argv]) == 130
    assert capsys.readouterr().err == (
        "phantom-mmac evaluate: interrupted by SIGINT before a run finished; nothing written\n"
    )
    assert list((tmp_path / "out").iterdir()) == []  # its claimed run folder was removed


# ------------------------------------------------------------------- train: folders, interrupts

TINY_TRAIN = {
    "n_envs": 2,
    "env": {"duration": 0.25},
    "eval": {"freq": 128, "n_episodes": 2, "n_envs": 2},
    "final_eval": {"n_episodes": 2},
    # no checkpoint before the interruption of the tests below
    "checkpoint": {"freq": 10**6, "keep": 2},
    "algo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}},
}


def _train_argv(tmp_path: Path, out: Path, *extra: str) -> list[str]:
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY_TRAIN))
    return ["train", "--task", "residual", "--algo", "ppo", "--config", str(config),
            "--out", str(out), "--quiet", *extra]


@needs_rl
def test_concurrent_train_is_refused_and_an_early_interrupt_resumes_from_step_0(
    tmp_path, capsys
):
    """The run that is interrupted is a command in a subprocess (it gets the signal); the
    others run the same command line in this process, the first holding the folder's lock."""
    import torch
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    first = subprocess.Popen(
        [str(COMMAND), *_train_argv(tmp_path, run, "--timesteps", "100000")],
        stderr=subprocess.PIPE, text=True, env=ENV,
    )
    try:
        wait_for((run / "versions.json").is_file, first, "run folder")
        config_before = (run / "config.yaml").read_bytes()

        second = _train_argv(tmp_path, run, "--timesteps", "256", "--seed", "1")
        assert top_cli.main(second) == 2
        err = one_line(capsys.readouterr().err, TRAIN + f"--out {run}: in use by another run")
        assert f"(process {first.pid})" in err
        assert (run / "config.yaml").read_bytes() == config_before  # seed 0's, untouched
        assert yaml.safe_load(config_before)["seed"] == 0

        first.send_signal(signal.SIGTERM)
        _, stderr = first.communicate(timeout=TIMEOUT)
    finally:
        first.kill()
        first.wait()
    assert first.returncode == 143
    hint = one_line(stderr, "phantom-mmac train: interrupted by SIGTERM; continue with: ")
    command = shlex.split(hint.split("continue with: ", 1)[1])
    assert command == ["phantom-mmac", "train", "--resume", str(run)]
    assert not (run / "checkpoints" / "latest.json").exists()  # stopped before a checkpoint
    assert not [p for p in run.rglob("*") if ".tmp" in p.name]

    # the printed command works: it trains from step 0 with the saved config ...
    assert top_cli.main([*command[1:], "--timesteps", "256", "--quiet"]) == 0
    # ... and gives what a run that was never interrupted gives (same config, same seed)
    assert top_cli.main(_train_argv(tmp_path, tmp_path / "fresh", "--timesteps", "256")) == 0
    a, b = PPO.load(run / "model.zip"), PPO.load(tmp_path / "fresh" / "model.zip")
    assert a.num_timesteps == b.num_timesteps == 256
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


@needs_rl
def test_train_interrupted_while_making_the_folder_leaves_nothing(tmp_path, monkeypatch, capsys):
    from phantom_mmac.train import runner

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "provenance", interrupted)  # after config.yaml is written
    out = tmp_path / "run"
    assert top_cli.main(_train_argv(tmp_path, out)) == 130
    err = one_line(capsys.readouterr().err, "phantom-mmac train: interrupted by SIGINT before")
    assert "nothing saved" in err and "--resume" not in err
    assert not out.exists()  # the folder it had made is gone, so no hint is owed


# ------------------------------------------------------------------- train: bad configs


@needs_rl
@pytest.mark.parametrize(
    "text, words",
    [
        # 1000 levels: beyond what PyYAML's recursive composer survives (about 500); its scanner
        # takes time growing with the square of the depth, so not more
        ("algo: " + "[" * 1000 + "]" * 1000 + "\n", ["nests 1001 levels deep", "at most 16"]),
        ("".join("  " * i + f"k{i}:\n" for i in range(17)) + "  " * 17 + "x: 1\n",
         ["nests 18 levels deep"]),
        ("# padding\n" * 110_000, ["1100000 bytes", "at most 1048576"]),
        ("algo: {policy_kwargs: {net_arch: [-1]}}\n",
         ["algo.policy_kwargs.net_arch[0]: got -1; Input should be greater than or equal to 1"]),
        ("algo: {policy_kwargs: {net_arch: {pi: [16, 0], vf: [16]}}}\n",
         ["algo.policy_kwargs.net_arch.pi[1]: got 0; Input should be greater than or equal to 1"]),
        ("algo: {policy_kwargs: {ortho_initt: true}}\n",
         ["algo.policy_kwargs.ortho_initt: got True; Extra inputs", "ortho_init, use_sde"]),
    ],
    ids=["1000 levels", "18 levels", "1.1 MB", "net_arch -1", "net_arch pi 0", "SB3 kwarg"],
)
def test_configs_sb3_or_the_parser_would_reject_exit_2(tmp_path, text, words, capsys):

    path = tmp_path / "bad.yaml"
    path.write_text(text)
    argv = ["train", "--task", "residual", "--algo", "ppo", "--config", str(path)]
    assert top_cli.main([*argv, "--out", str(tmp_path / "run")]) == 2
    err = one_line(capsys.readouterr().err, TRAIN)
    assert all(w in err for w in words), err
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------- env reset options

BAD_RESET_OPTIONS = [
    ("theta", {}),
    ("theta", "abc"),
    ("theta", None),
    ("theta", [1.0, 2.0]),
    ("theta", [np.nan] * 8),
    ("parameters", {"I_a": 5}),
    ("parameters", {"I_a": [1e-5, 1e-5, "x"]}),
    ("parameters", {"m_a": "x"}),
    ("parameters", {"m_a": True}),
    ("parameters", {"m_a": -1.0}),
    ("parameters", {"m_a": np.inf}),
    ("parameters", {"nope": 1.0}),
    ("parameters", 3),
    ("disturbance", {}),
    ("disturbance", "abc"),
    ("disturbance", [1.0, 2.0]),
    ("payload", {}),
    ("payload", -1.0),
    ("encoder_noise", "x"),
    ("delay", 1.5),
    ("payload_schedule", "abc"),
    ("friction_schedule", [[0.0, "x"]]),
    ("reference", "abc"),
    ("initial_state", {"q": {}}),
    ("initial_state", {"dq": "abc"}),
    ("initial_state", 5),
]


@pytest.mark.parametrize("key, value", BAD_RESET_OPTIONS, ids=[
    f"{k}={v!r}"[:40] for k, v in BAD_RESET_OPTIONS])
def test_bad_reset_option_is_a_value_error_naming_the_key(key, value):
    env = gym.make("PhantomTracking-v1")
    with pytest.raises(ValueError) as info:
        env.reset(seed=0, options={key: value})
    assert f"'{key}" in str(info.value) or f"{key}." in str(info.value), str(info.value)


# ------------------------------------------------------------------- numbers stay finite


def _euler_bound_by_bisection(h1: float, h2: float) -> float:
    """The ε where the Euler observer's largest |eigenvalue of I + dt·A| crosses 1, found
    numerically (independent of the closed form in HighGainObserver.min_epsilon)."""

    def modulus(eps: float) -> float:
        a = np.array([[-h1 / eps, 1.0], [-h2 / eps**2, 0.0]])
        return float(np.abs(np.linalg.eigvals(np.eye(2) + DT * a)).max())

    lo, hi = 1e-6, 1.0  # unstable, stable
    assert modulus(lo) > 1 > modulus(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if modulus(mid) >= 1 else (lo, mid)
    return hi


@pytest.mark.parametrize("h1, h2", [(15.0, 5.0), (1.0, 5.0)], ids=["real poles", "complex"])
def test_euler_observer_epsilon_bound_is_the_stability_boundary(h1, h2):
    from phantom_mmac.policies.observer import HighGainObserver

    bound = HighGainObserver(DT, h1=h1, h2=h2, epsilon=1.0).min_epsilon()
    np.testing.assert_allclose(bound, _euler_bound_by_bisection(h1, h2), rtol=1e-9)
    if h1 == 15.0:  # the paper's gains: ε must exceed 36.65 ms at 5 ms sampling
        assert 0.0366 < bound < 0.0367
    else:  # complex poles: dt/ε < H1/H2
        np.testing.assert_allclose(bound, DT * h2 / h1, rtol=1e-12)
    above = HighGainObserver(DT, h1=h1, h2=h2, epsilon=bound * (1 + 1e-6))
    assert 1 - 1e-4 < np.abs(above.discrete_poles).max() < 1
    with pytest.raises(ValueError, match=f"must be > {bound:.5g} s for the forward-Euler"):
        HighGainObserver(DT, h1=h1, h2=h2, epsilon=bound * (1 - 1e-6))
    studied = HighGainObserver(DT, h1=h1, h2=h2, epsilon=bound * 0.9, allow_unstable=True)
    assert np.abs(studied.discrete_poles).max() > 1
    # the exact discretisation is stable for every ε > 0: |z| = exp(Re(s)·dt) < 1
    exact = HighGainObserver(DT, h1=h1, h2=h2, epsilon=1e-9, discretization="exact")
    assert exact.min_epsilon() == 0.0 and np.abs(exact.discrete_poles).max() < 1


def test_policies_refuse_an_unstable_epsilon_and_non_finite_torques():
    from phantom_mmac.evaluate.runner import build_policy
    from phantom_mmac.evaluate.scenarios import SCENARIOS, PolicyRun
    from phantom_mmac.policies.registry import make_policy
    from phantom_mmac.train.agents import AgentOnController

    with pytest.raises(ValueError, match="epsilon = 1e-09 s must be > 0.036647 s"):
        make_policy("cac_ofb", epsilon=1e-9)
    with pytest.raises(ValueError, match="allow_unstable must be True or False"):
        make_policy("cac_ofb", epsilon=0.03, allow_unstable="yes")
    # the ε study keeps its unstable Euler runs on purpose
    assert any(r.overrides["epsilon"] < 0.0366 for r in SCENARIOS["observer_epsilon"].runs)
    for r in SCENARIOS["observer_epsilon"].runs:
        make_policy(r.policy, **dict(r.overrides))

    obs = np.zeros((2, 12))
    obs[1] = 1e300  # finite, but the regressor's squared velocities overflow
    policy = make_policy("cac")
    with np.errstate(all="ignore"), pytest.raises(ValueError, match=r"env\(s\) \[1\] is not fin"):
        policy.predict(obs, episode_start=[True, True])
    policy.check_finite = False
    with np.errstate(all="ignore"):
        tau, _ = policy.predict(obs, episode_start=[True, True])
    assert np.isfinite(tau[0]).all() and not np.isfinite(tau[1]).all()
    # evaluation asks for the raw torque (it marks that env diverged), for agents too
    assert build_policy(PolicyRun("cac", "cac"), DT).check_finite is False
    agent = AgentOnController(model=None, controller=make_policy("cac"))
    agent.check_finite = False
    assert agent.controller.check_finite is False
