"""An rl-zoo3 run folder of a direct-torque agent as a Policy (``--policy zoo:FOLDER``): the
same actions as the model on VecNormalize's own normalisation, refusal of bad folders."""

from __future__ import annotations

import csv
import json
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO, SAC, TD3  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import phantom_mmac  # noqa: F401, E402  (registers the ids)
import phantom_mmac.cli as top_cli  # noqa: E402
from phantom_mmac.evaluate.claims import compare_smaller  # noqa: E402
from phantom_mmac.train.agents import load_learned_policy  # noqa: E402
from phantom_mmac.train.zoo_agent import ZooPolicy, zoo_label, zoo_run  # noqa: E402

ENV_ID = "PhantomTrackingRandomized-v1"
ALGOS = {"ppo": PPO, "sac": SAC, "td3": TD3}


def _venv() -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make(ENV_ID, duration=0.05)])


def _zoo_folder(root: Path, algo: str) -> Path:
    """An untrained agent saved in rl-zoo3's layout ``<root>/<algo>/<id>_1/`` with observation
    statistics far from (0, 1), so that a missing or wrong normalisation changes the actions."""
    torch.set_num_threads(1)
    folder = root / algo / f"{ENV_ID}_1"
    (folder / ENV_ID).mkdir(parents=True)
    venv = VecNormalize(_venv(), norm_obs=True, norm_reward=True, clip_obs=5.0)
    rng = np.random.default_rng(40_000)
    venv.obs_rms.mean = rng.normal(0.0, 0.5, 12)
    venv.obs_rms.var = rng.uniform(0.01, 4.0, 12)
    ALGOS[algo]("MlpPolicy", venv, seed=0, device="cpu").save(folder / f"{ENV_ID}.zip")
    venv.save(folder / ENV_ID / "vecnormalize.pkl")
    return folder


@pytest.fixture(scope="module")
def zoo_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("zoo")
    for algo in ALGOS:
        _zoo_folder(root, algo)
    return root


def _observations() -> np.ndarray:
    """Observations of the randomized plant under random torques (seeds 40000…), plus two rows
    beyond the clip (±5 std) so that clipping is exercised: ``(n, 12)``."""
    env = gym.make(ENV_ID, duration=0.05)
    rng = np.random.default_rng(40_001)
    rows = []
    for seed in range(40_000, 40_003):
        obs, _ = env.reset(seed=seed)
        for _ in range(5):
            rows.append(obs)
            obs, *_ = env.step(env.action_space.sample() * rng.uniform())
    rows += [np.full(12, 50.0), np.full(12, -50.0)]
    return np.array(rows)


@pytest.mark.parametrize("algo", ALGOS)
def test_zoo_policy_acts_as_the_model_on_vecnormalize_observations(zoo_root, algo):
    """Batched torques equal ``model.predict(VecNormalize.normalize_obs(obs))`` with SB3's own
    loader and normaliser (frozen: training off), bit for bit; and differ from the model on raw
    observations, so the statistics are really applied."""
    folder = zoo_root / algo / f"{ENV_ID}_1"
    policy = load_learned_policy("zoo", folder)
    assert isinstance(policy, ZooPolicy)
    obs = _observations()
    model = ALGOS[algo].load(folder / f"{ENV_ID}.zip", device="cpu")
    norm = VecNormalize.load(str(folder / ENV_ID / "vecnormalize.pkl"), _venv())
    norm.training = False
    expected, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    starts = np.ones(len(obs), dtype=bool)
    action, state = policy.predict(obs, state="s", episode_start=starts)
    assert action.dtype == np.float64 and action.shape == (len(obs), 3) and state == "s"
    np.testing.assert_array_equal(action, expected.astype(np.float64))
    raw, _ = model.predict(obs.astype(np.float32), deterministic=True)
    assert not np.allclose(raw, expected)
    single, _ = policy.predict(obs[0])  # one env: (3,) (a batch of one rounds its own way)
    one, _ = model.predict(norm.normalize_obs(obs[:1]), deterministic=True)
    np.testing.assert_array_equal(single, one[0])
    # the statistics stay frozen across steps: a second call gives the same torques
    np.testing.assert_array_equal(policy.predict(obs)[0], action)


def _folder_with(tmp_path: Path, algo: str, files: list[str]) -> Path:
    folder = tmp_path / algo / f"{ENV_ID}_1"
    for name in files:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(b"")
    return folder


@pytest.mark.parametrize(
    ("algo", "files", "named", "says"),
    [
        ("ppo", [f"{ENV_ID}/vecnormalize.pkl"], "", "holds no .zip"),
        ("ppo", [f"{ENV_ID}.zip"], f"{ENV_ID}/vecnormalize.pkl", "not found"),
        ("ppo", ["PhantomResidual-v1.zip", "PhantomResidual-v1/vecnormalize.pkl"], "",
         "PhantomResidual-v1.zip"),
        ("dqn", [f"{ENV_ID}.zip", f"{ENV_ID}/vecnormalize.pkl"], "", "'dqn'"),
    ],
)  # fmt: skip
def test_bad_zoo_folders_are_value_errors_naming_the_path(tmp_path, algo, files, named, says):
    """Missing zip, missing vecnormalize.pkl, another id's zip, a non-torque algorithm: each a
    ValueError naming the file or folder, found before anything is unpickled (empty files)."""
    folder = _folder_with(tmp_path, algo, files)
    with pytest.raises(ValueError, match="zoo run") as err:
        zoo_run(folder)
    assert str(folder / named).rstrip("/") in str(err.value) and says in str(err.value)
    with pytest.raises(ValueError, match=says):
        load_learned_policy("zoo", folder)
    with pytest.raises(ValueError, match="not a directory"):
        zoo_run(folder / f"{ENV_ID}.zip")


def test_a_vecnormalize_file_of_another_type_is_refused(tmp_path, zoo_root):
    folder = tmp_path / "sac" / f"{ENV_ID}_1"
    (folder / ENV_ID).mkdir(parents=True)
    good = zoo_root / "sac" / f"{ENV_ID}_1"
    (folder / f"{ENV_ID}.zip").write_bytes((good / f"{ENV_ID}.zip").read_bytes())
    (folder / ENV_ID / "vecnormalize.pkl").write_bytes(pickle.dumps({"mean": 0.0}))
    with pytest.raises(ValueError, match="vecnormalize.pkl is not a VecNormalize"):
        load_learned_policy("zoo", folder)


def test_evaluate_compares_a_zoo_agent_with_pd_cac_and_mm_instant(tmp_path, zoo_root, capsys):
    """``--policy zoo:FOLDER`` runs beside the controllers on the held-out plants; the report
    compares it with pd, cac and mm_instant (it has no base controller), with the numbers of
    the paired comparison on the runs' own per-episode RMS ‖e‖ (summary.csv, 6 digits)."""
    folder = zoo_root / "td3" / f"{ENV_ID}_1"
    label = zoo_label(folder)
    assert label == f"zoo:td3/{ENV_ID}_1"
    argv = ["--scenario", "randomized", "--policy", "pd", "--policy", "cac", "--policy",
            "mm_instant", "--policy", f"zoo:{folder}", "--seeds", "2", "--duration", "0.05",
            "--workers", "1", "--quiet", "--out", str(tmp_path / "out")]  # fmt: skip
    assert top_cli.main(["evaluate", *argv]) == 0
    (run_folder,) = (tmp_path / "out").iterdir()
    summary = json.loads((run_folder / "summary.json").read_text())
    comparison = summary["learned_comparison"]
    assert set(comparison["runs"]) == {"pd", "cac", "mm_instant", label}
    assert comparison["against_base"] == {}
    rms: dict[str, list[float]] = {}
    with open(run_folder / "summary.csv") as f:
        for row in csv.DictReader(f):
            rms.setdefault(row["run"], []).append(float(row["rms_error_norm"]))
    verdicts = comparison["from_scratch"][label]
    assert set(verdicts) == {"pd", "cac", "mm_instant"}
    for ref, verdict in verdicts.items():
        _, numbers = compare_smaller(np.array(rms[label]), np.array(rms[ref]))
        reduction = numbers["relative_reduction"]
        assert verdict["relative_reduction"] == pytest.approx(reduction, abs=1e-4)
        assert verdict["fraction_of_seeds"] == numbers["fraction_of_seeds"]
    report = (run_folder / "report.md").read_text()
    assert f"**{label}**" in report and "from scratch" in report
    bad = tmp_path / "ppo" / "nothing_here"
    bad.mkdir(parents=True)
    assert top_cli.main(["evaluate", "--policy", f"zoo:{bad}", "--out", str(tmp_path / "o2")]) == 2
    assert str(bad) in capsys.readouterr().err
