"""The config files' schemas (phantom_mmac/schemas): every file the project ships is valid under
the pydantic models and under the JSON Schema ``phantom-mmac schema`` prints (which refuse the
same bad values), every key is described, the train models declare exactly Stable-Baselines3's
arguments, and a check that does not name its argument is blamed on the right key."""

from __future__ import annotations

import ast
import inspect
import json
import re
from pathlib import Path

import jsonschema
import pytest
import yaml
from pydantic import ValidationError

import phantom_mmac.cli as top_cli
from phantom_mmac.evaluate.study import load_study
from phantom_mmac.schemas.errors import accepted_keys, culprit, key_path
from phantom_mmac.schemas.study import StudyFile
from phantom_mmac.schemas.sweep import SweepFile
from phantom_mmac.schemas.train import CONFIGS, PolicyKwargs
from phantom_mmac.train import config as cfg
from phantom_mmac.train.sweep_config import load_sweep
from phantom_mmac.train.tasks import TASKS

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
SHIPPED_CONFIGS = REPO / "phantom_mmac" / "train" / "configs"
ZOO = REPO / "phantom_mmac" / "train" / "zoo"


def json_validator(kind: str) -> jsonschema.Draft202012Validator:
    schema = top_cli.json_schema(kind)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def read(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


# ------------------------------------------------------------------ the command


@pytest.mark.parametrize("kind", list(top_cli.SCHEMA_FILES))
def test_the_command_prints_the_json_schema(kind, capsys):
    assert top_cli.main(["schema", kind]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == top_cli.json_schema(kind)
    assert printed["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_an_unknown_kind_is_exit_2_with_the_accepted_ones(capsys):
    assert top_cli.main(["schema", "config"]) == 2
    assert capsys.readouterr().err == (
        "phantom-mmac schema: error: argument kind: invalid choice: 'config' (choose from "
        "'train', 'sweep', 'study')\n"
    )


def _properties(node):
    """Every (name, schema) of a property anywhere in a JSON Schema."""
    if isinstance(node, dict):
        yield from node.get("properties", {}).items()
        for value in node.values():
            yield from _properties(value)
    elif isinstance(node, list):
        for value in node:
            yield from _properties(value)


@pytest.mark.parametrize("kind", list(top_cli.SCHEMA_FILES))
def test_every_key_is_described(kind):
    props = list(_properties(top_cli.json_schema(kind)))
    assert len(props) > 10
    undescribed = sorted({name for name, sub in props if not sub.get("description")})
    assert undescribed == []


# ------------------------------------------------------------------ every shipped file is valid


def shipped_train_files():
    """(path, task, algo) of every train config the project ships: the full ones
    ``configs/<task>_<algo>.yaml`` and the overlays beside them (``<task>_<algo>_<x>.yaml``),
    and the examples (their task and algorithm from the command in their comment)."""
    for path in sorted(SHIPPED_CONFIGS.glob("*.yaml")):
        task, algo = path.stem.split("_")[:2]
        yield path, task, algo
    for path in sorted(EXAMPLES.glob("*.yaml")):
        command = re.search(r"phantom-mmac train --task (\w+) --algo (\w+)", path.read_text())
        assert command, f"{path.name}: no 'phantom-mmac train --task T --algo A' comment"
        yield path, command[1], command[2]


TRAIN_FILES = list(shipped_train_files())


def test_the_shipped_train_files_are_found():
    names = {p.name for p, _, _ in TRAIN_FILES}
    assert {"residual_sac.yaml", "switching_dqn_sf.yaml", "residual_on_ofb.yaml"} <= names
    assert {(task, algo) for _, task, algo in TRAIN_FILES} >= {
        ("residual", a) for a in ("ppo", "sac", "td3")
    }


@pytest.mark.parametrize("path, task, algo", TRAIN_FILES, ids=[p.name for p, _, _ in TRAIN_FILES])
def test_every_shipped_train_file_is_valid(path, task, algo):
    assert task in TASKS and algo in CONFIGS
    data = read(path)
    json_validator("train").validate(data)
    resolved = cfg.resolve(task, algo, path)  # the models, then the env
    if path.parent == SHIPPED_CONFIGS and path.stem == f"{task}_{algo}":  # complete already
        CONFIGS[algo].model_validate(data)
        assert resolved == cfg.schema_checked(data, algo)


SWEEPS = sorted((EXAMPLES / "sweeps").glob("*.yaml"))
STUDIES = sorted((EXAMPLES / "studies").glob("*.yaml"))


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.name)
def test_every_example_sweep_is_valid(path):
    data = read(path)
    json_validator("sweep").validate(data)
    SweepFile.model_validate(data)


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.name)
def test_every_example_study_is_valid(path):
    data = read(path)
    json_validator("study").validate(data)
    StudyFile.model_validate(data)  # load_study (env, policies too): tests/test_study.py


def every_example_file():
    return sorted(p for p in EXAMPLES.rglob("*") if p.suffix in (".yaml", ".yml"))


def test_no_example_file_goes_unchecked():
    covered = {p for p, _, _ in TRAIN_FILES} | set(SWEEPS) | set(STUDIES)
    assert every_example_file() and set(every_example_file()) <= covered


# rl-zoo3's own keys of a hyperparameter file; the rest are the SB3 algorithm's arguments
ZOO_KEYS = {"n_envs", "n_timesteps", "normalize", "noise_type", "noise_std", "policy_kwargs"}


def _zoo_literal(node: ast.expr):
    """rl-zoo3's ``policy_kwargs`` text (``dict(net_arch=dict(pi=[64]))``) as data."""
    if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "dict":
        return {kw.arg: _zoo_literal(kw.value) for kw in node.keywords}
    return ast.literal_eval(node)


@pytest.mark.parametrize("path", sorted(ZOO.glob("*.yml")), ids=lambda p: p.name)
def test_the_zoo_hyperparameters_are_valid_sb3_arguments(path):
    algo = path.stem
    model = CONFIGS[algo].model_fields["algo"].annotation
    for env_id, entry in read(path).items():
        args = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
        assert len(args) >= 5, env_id
        model.model_validate(args)
        if "policy_kwargs" in entry:
            text = entry["policy_kwargs"]
            PolicyKwargs.model_validate(_zoo_literal(ast.parse(text, mode="eval").body))


# ------------------------------------------------------------------ JSON Schema and models agree

TRAIN = SHIPPED_CONFIGS / "residual_sac.yaml"
SWEEP = EXAMPLES / "sweeps" / "residual_sac.yaml"
STUDY = EXAMPLES / "studies" / "payload_step.yaml"
BAD_VALUES = [  # (kind, a shipped file, key path, value): refused by both
    ("train", TRAIN, ("n_envs",), 0),
    ("train", TRAIN, ("algo", "gamma"), 1.5),
    ("train", TRAIN, ("algo", "learning_rate"), "3e-4"),
    ("train", TRAIN, ("eval", "frequency"), 10),
    ("train", TRAIN, ("algo", "train_freq"), "8"),
    ("train", TRAIN, ("algo", "ent_coef"), "auto_x"),
    ("sweep", SWEEP, ("sampler", "seed"), -1),
    ("sweep", SWEEP, ("search", "algo.gamma", "low"), "low"),
    ("sweep", SWEEP, ("config", "n_envs"), 0),
    ("study", STUDY, ("scenarios", 0, "n_seeds"), 10001),
    ("study", STUDY, ("scenarios", 0, "name"), "a/b"),
    ("study", STUDY, ("scenarios", 0, "runs"), []),
    ("study", STUDY, ("scenarios", 0, "runs", 0, "factory"), "pd"),
    ("study", STUDY, ("scenarios", 0, "runs", 0, "sb3"), "model.zip"),
]
LOADERS = {
    "train": lambda path: cfg.resolve("residual", "sac", path),
    "sweep": load_sweep,
    "study": load_study,
}


@pytest.mark.parametrize(
    "kind, path, loc, value", BAD_VALUES, ids=[f"{k}:{key_path(at)}" for k, _, at, _ in BAD_VALUES]
)
def test_the_json_schema_and_the_loaders_refuse_the_same_bad_values(
    kind, path, loc, value, tmp_path
):
    data = read(path)
    node = data
    for part in loc[:-1]:
        node = node[part]
    node[loc[-1]] = value
    assert not json_validator(kind).is_valid(data)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=re.escape(f"{bad}: {key_path(loc)}: ")):
        LOADERS[kind](bad)


RUNS = [  # (a run, whether it names exactly one policy)
    ({"policy": "cac"}, True),
    ({"factory": "my_pkg.control:make"}, True),
    ({"sb3": "PPO:agent.zip"}, True),
    ({"label": "x"}, False),
    ({"policy": "cac", "sb3": "ppo:agent.zip"}, False),
    ({"factory": "a:b", "sb3": "ppo:agent.zip", "policy": "pd"}, False),
]


@pytest.mark.parametrize("run, one", RUNS, ids=[", ".join(r) for r, _ in RUNS])
def test_the_json_schema_and_the_model_want_exactly_one_policy_per_run(run, one):
    data = {"scenarios": [{"name": "s", "runs": [run]}]}
    assert json_validator("study").is_valid(data) is one
    try:
        StudyFile.model_validate(data)
    except ValidationError as err:
        assert not one and err.errors()[0]["type"] == "one_policy"
    else:
        assert one


# ------------------------------------------------------------------ the train models are SB3's

# SB3's arguments the runner sets itself (from the top-level keys, the run folder, the noise)
RUNNER_ARGS = {
    "self",
    "env",
    "seed",
    "device",
    "verbose",
    "tensorboard_log",
    "_init_setup_model",
    "action_noise",
    "replay_buffer_class",
    "rollout_buffer_class",
}


@pytest.mark.parametrize("algo", list(CONFIGS))
def test_the_algo_section_declares_exactly_the_sb3_arguments(algo):
    sb3 = pytest.importorskip("stable_baselines3")
    params = set(inspect.signature(getattr(sb3, algo.upper()).__init__).parameters)
    declared = set(CONFIGS[algo].model_fields["algo"].annotation.model_fields)
    noise = {"action_noise_sigma"} if algo in cfg.CONTINUOUS_ONLY else set()
    assert declared == (params - RUNNER_ARGS) | noise


def test_policy_kwargs_declares_the_yaml_arguments_of_the_sb3_policies():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.dqn.policies import DQNPolicy
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    params = set()
    for policy in (ActorCriticPolicy, SACPolicy, TD3Policy, DQNPolicy):
        params |= set(inspect.signature(policy.__init__).parameters)
    # set by SB3 (spaces, schedule) or Python classes YAML cannot name (and their kwargs)
    not_yaml = {"self", "observation_space", "action_space", "lr_schedule"}
    classes = {"features_extractor_class", "features_extractor_kwargs", "optimizer_class"}
    assert set(PolicyKwargs.model_fields) == params - not_yaml - classes


# ------------------------------------------------------------------ the error formatter


def test_the_key_path_is_written_as_in_the_file():
    assert key_path(("scenarios", 0, "runs", 2, "label")) == "scenarios[0].runs[2].label"
    assert key_path(("search", "algo.gamma", "low")) == "search.algo.gamma.low"
    assert key_path(()) == "(top level)"


def test_the_accepted_keys_follow_the_tag_of_a_discriminated_union():
    # pydantic's loc of a categorical entry's key holds the member's tag, "categorical"
    at = ("search", "algo.net_arch", "categorical")
    assert accepted_keys(SweepFile, at) == ["type", "choices"]
    assert accepted_keys(SweepFile, ("search", "algo.gamma", "int")) == [
        "type",
        "low",
        "high",
        "log",
        "step",
    ]


def _check(a: float = 1.0, b: float = 1.0, c: float | None = None) -> None:
    """A check whose errors are not at a key: c needed and a number, a, b > 0, a + b < 10."""
    if c is None:
        raise ValueError("c is needed")
    if not isinstance(c, float):
        raise ValueError(f"c must be a number, got {c!r}")
    for name, value in (("a", a), ("b", b)):
        if value <= 0:
            raise ValueError(f"{name} must be > 0, got {value}")
    if a + b >= 10:
        raise ValueError("the sum must be < 10")


def test_the_culprit_is_the_key_the_check_refuses():
    attempt = lambda kwargs: _check(**kwargs)  # noqa: E731
    assert culprit({"c": 1.0, "a": -1.0}, attempt) == "a"  # without a: passes
    assert culprit({"a": 6.0, "c": 1.0, "b": 6.0}, attempt) == "a"  # the first that fixes it
    # two bad keys: removing either changes the message (so does removing c, which the check
    # needs); the message names a
    assert culprit({"c": 1.0, "b": -2.0, "a": -1.0}, attempt) == "a"
    # c cannot be removed (the check needs it), but its removal changes the message
    assert culprit({"a": 1.0, "c": "x"}, attempt) == "c"
    # what is wrong is a key that is not given
    assert culprit({"a": 1.0}, attempt) is None
    assert culprit({}, attempt) is None
