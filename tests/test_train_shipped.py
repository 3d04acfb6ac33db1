"""The agents shipped in phantom_mmac/pretrained: their metadata, their training record, the
config their recorded command resolves to, and the task they were trained on agree."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

import pytest

from phantom_mmac.pretrained import SHIPPED, shipped_agents, training_record

pytest.importorskip("stable_baselines3")

from phantom_mmac.evaluate.report import agent_base  # noqa: E402
from phantom_mmac.train import config as cfg  # noqa: E402
from phantom_mmac.train.agents import load_learned_policy  # noqa: E402
from phantom_mmac.train.cli import add_train_arguments, config_overrides  # noqa: E402
from phantom_mmac.train.metadata import read_metadata  # noqa: E402
from phantom_mmac.train.tasks import get_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]  # the recorded commands run from the repository root
AGENTS = shipped_agents()
# the Algorithm 2 variant each agent must run on (docs/training.md, "Shipped agents")
EXPECTED_BASE = {
    "residual_sac": "mm_instant",
    "residual_sac_ofb": "mm_instant_ofb",
    "switching_dqn": "mm_instant_ofb",
    "switching_dqn_sf": "mm_instant",
}
BASE_KEY = {"residual": "base", "switching": "controller"}


def test_every_shipped_agent_is_present():
    assert sorted(path.stem for _, path in AGENTS) == sorted(SHIPPED) == sorted(EXPECTED_BASE)
    for _, path in AGENTS:
        assert training_record(path) is not None, path


def resolved_command_config(command: str) -> dict:
    """The config that ``phantom-mmac train …`` (``command``) resolves to, as a run writes it."""
    words = shlex.split(command)
    assert words[:2] == ["phantom-mmac", "train"]
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    args = parser.parse_args(words[2:])
    overrides = config_overrides(args)
    user = None if args.config is None else ROOT / args.config
    config = cfg.resolve(args.task, args.algo, user, overrides)
    return {"run": {"task": args.task, "algo": args.algo}, **config}


@pytest.mark.parametrize("kind, path", AGENTS, ids=[p.stem for _, p in AGENTS])
def test_metadata_record_and_task_agree(kind, path):
    meta = read_metadata(path)
    record = training_record(path)
    base = EXPECTED_BASE[path.stem]
    assert meta["task"] == kind == record["config"]["run"]["task"]
    assert meta["algo"] == record["config"]["run"]["algo"]
    # trained on the env it says, on the Algorithm 2 variant the docs name, and evaluate holds
    # it to that same controller
    assert meta["env"] == record["config"]["env"]
    assert meta[BASE_KEY[kind]] == meta["env"][BASE_KEY[kind]] == base
    assert agent_base(str(path)) == base
    assert record["seed"] == record["config"]["seed"] == 0
    assert record["config"]["torch_threads"] == 1  # reproducible on CPU (docs: bit-identical)

    # the task built from the metadata is the one the model acts in
    task = get_task(kind).make_task(1, **meta["env"])
    assert task.observation_space.shape == (meta["obs_dim"],)
    assert {k: meta[k] for k in task.metadata()} == task.metadata()
    policy = load_learned_policy(kind, path)
    assert policy.model.observation_space == task.observation_space
    assert policy.model.action_space == task.action_space


@pytest.mark.parametrize("kind, path", AGENTS, ids=[p.stem for _, p in AGENTS])
def test_recorded_command_resolves_to_recorded_config(kind, path):
    """Re-running the recorded command would train with exactly the recorded config."""
    record = training_record(path)
    expected = resolved_command_config(record["command"])
    recorded = record["config"]
    if recorded["algo"].get("policy_kwargs", {}).get("use_sde") is False:
        # SB3's SAC writes its use_sde argument into the policy_kwargs mapping it is given,
        # before the run folder's config.yaml is written; the default, not a config choice
        expected["algo"]["policy_kwargs"]["use_sde"] = False
    assert recorded == expected


def test_state_feedback_overlay_changes_only_the_controller_and_the_action_set():
    shipped = cfg.resolve("switching", "dqn")
    overlay = ROOT / "phantom_mmac" / "train" / "configs" / "switching_dqn_sf.yaml"
    sf = cfg.resolve("switching", "dqn", overlay)
    assert (shipped["env"]["controller"], shipped["env"]["n_candidates"]) == ("mm_instant_ofb", 8)
    assert (sf["env"]["controller"], sf["env"]["n_candidates"]) == ("mm_instant", 1)
    sf["env"].update(controller="mm_instant_ofb", n_candidates=8)
    assert sf == shipped


@pytest.mark.parametrize("kind, path", AGENTS[::2], ids=[p.stem for _, p in AGENTS[::2]])
def test_a_loaded_agent_predicts_as_sb3_and_still_switches_to_training(kind, path):
    """load_learned_policy's model is in evaluation mode for good (metadata.for_prediction):
    its predictions equal, to the bit, those of the same zip loaded by SB3 alone, and a switch
    to training mode still sets every module as SB3's does (and the next predict switches
    back)."""
    import numpy as np

    model = load_learned_policy(kind, path).model
    plain = cfg.algorithm_class(read_metadata(path)["algo"]).load(path, device="cpu")
    obs = np.random.default_rng(0).uniform(-2, 2, (7, *model.observation_space.shape))
    obs = obs.astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  plain.predict(obs, deterministic=True)[0])  # fmt: skip

    def modes(m):
        return [module.training for module in m.policy.modules()]

    assert not any(modes(model))
    for m in (model, plain):
        m.policy.set_training_mode(True)
    assert modes(model) == modes(plain) and any(modes(model))
    model.predict(obs, deterministic=True)
    assert not any(modes(model))
