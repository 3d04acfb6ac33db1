"""Training configuration: the YAML files shipped in ``configs/``, user overlays, validation.

A run's configuration is ``configs/<task>_<algo>.yaml`` (complete, commented), deep-merged
with the user's ``--config FILE.yaml`` (any subset of the keys), then with the command-line
flags. Every key and value is checked against :data:`SCHEMA` (the ``algo`` section against the
Stable-Baselines3 constructor, the ``env`` section by the task's constructor when it is built);
an unknown key or a wrong-typed value raises :class:`~phantom_mmac.train.tasks.TrainError`
naming the key. Files are parsed with ``yaml.safe_load`` (no code runs).

Note on YAML: ``3e-4`` without a decimal point is a *string* in YAML 1.1; write ``3.0e-4``.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from phantom_mmac import _io
from phantom_mmac.train.tasks import TrainError

ALGORITHMS = ("ppo", "sac", "td3", "dqn")
DISCRETE_ONLY = ("dqn",)
CONTINUOUS_ONLY = ("sac", "td3")
OFF_POLICY = ("sac", "td3", "dqn")

# Constructor arguments the runner sets itself (from the top-level keys or the run folder).
_RUNNER_ARGS = {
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
# Float-valued arguments whose SB3 default happens to be written as an int.
_FLOAT_ARGS = {"max_grad_norm"}
# Arguments with a None default and a known YAML type.
_MAPPING_ARGS = {"policy_kwargs", "replay_buffer_kwargs", "rollout_buffer_kwargs"}
_NUMBER_ARGS = {"clip_range_vf", "target_kl"}


@dataclasses.dataclass(frozen=True)
class Field:
    """One scalar config value: its type (``int``, ``float``, ``bool``, ``str``), an optional
    lower bound, allowed choices, and whether null is allowed."""

    kind: type
    minimum: float | None = None
    choices: tuple[str, ...] | None = None
    nullable: bool = False

    def check(self, key: str, value: Any) -> Any:
        if value is None and self.nullable:
            return None
        value = check_type(key, value, self.kind)
        if self.minimum is not None and value < self.minimum:
            raise TrainError(f"config {key!r} must be >= {self.minimum}, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise TrainError(f"config {key!r} must be one of {list(self.choices)}, got {value!r}")
        return value


_NAMES = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


def check_type(key: str, value: Any, kind: type) -> Any:
    """``value`` as ``kind`` (an int is accepted for a float), else TrainError naming ``key``."""
    ok = isinstance(value, kind) and not (kind is not bool and isinstance(value, bool))
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not ok:
        raise TrainError(
            f"config {key!r} must be {_NAMES[kind]}, got {value!r} ({type(value).__name__})"
        )
    return value


FREE = "free"  # a mapping checked elsewhere (env: by the task; algo: by check_algo_kwargs)
SCHEMA: dict[str, Any] = {
    "total_timesteps": Field(int, minimum=1),
    "n_envs": Field(int, minimum=1),
    "seed": Field(int, minimum=0),
    "torch_threads": Field(int, minimum=1),
    "device": Field(str, choices=("cpu", "cuda", "auto")),
    "env": FREE,
    "normalize": {
        "norm_obs": Field(bool),
        "norm_reward": Field(bool),
        "clip_obs": Field(float, minimum=0.0),
        "clip_reward": Field(float, minimum=0.0),
    },
    "algo": FREE,
    "eval": {
        "freq": Field(int, minimum=0),
        "n_episodes": Field(int, minimum=1),
        "n_envs": Field(int, minimum=1),
        "seed": Field(int, minimum=0),
        "deterministic": Field(bool),
    },
    "final_eval": {
        "n_episodes": Field(int, minimum=0),
        "seed": Field(int, minimum=0),
    },
    "checkpoint": {
        "freq": Field(int, minimum=1),
        "keep": Field(int, minimum=1),
    },
}
_NULLABLE_SECTIONS = {"normalize"}


def algorithm_class(name: Any) -> Any:
    """The Stable-Baselines3 class of algorithm ``name`` (imports SB3); TrainError if unknown."""
    if name not in ALGORITHMS:
        raise TrainError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    import stable_baselines3

    return getattr(stable_baselines3, name.upper())


def shipped_config_path(task: str, algo: str) -> Path:
    """The packaged default config of ``task`` with ``algo``; TrainError if there is none."""
    if algo not in ALGORITHMS:
        raise TrainError(f"unknown algorithm {algo!r}; known: {', '.join(ALGORITHMS)}")
    path = Path(str(resources.files("phantom_mmac.train") / "configs" / f"{task}_{algo}.yaml"))
    if not path.is_file():
        raise TrainError(f"no shipped config for task {task!r} with algorithm {algo!r}")
    return path


def read_yaml(path: str | Path, what: str = "config") -> dict[str, Any]:
    """:func:`phantom_mmac._io.read_yaml`, its ValueError a TrainError (one line, exit 2)."""
    try:
        return _io.read_yaml(path, what)
    except ValueError as err:
        raise TrainError(str(err)) from None


def merge(base: Mapping[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge: mappings merge key by key, anything else in ``overlay`` replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in overlay.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def check_keys(config: Mapping[str, Any], source: str) -> None:
    """Reject keys not in :data:`SCHEMA` (top level and sections), naming ``source``."""
    for key, value in config.items():
        if key not in SCHEMA:
            raise TrainError(f"unknown config key {key!r} in {source}; known: {', '.join(SCHEMA)}")
        section = SCHEMA[key]
        if isinstance(section, dict) and isinstance(value, Mapping):
            unknown = sorted(set(value) - set(section))
            if unknown:
                raise TrainError(
                    f"unknown config key {key}.{unknown[0]!r} in {source}; "
                    f"known: {', '.join(section)}"
                )


def validate(
    config: Mapping[str, Any],
    algo_class: Any,
    algo: str,
    env_defaults: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Check a complete config (types, bounds, sections, the algo's arguments, and the types of
    the ``env`` arguments against ``env_defaults``); returns it with ints promoted to floats
    where numbers are expected."""
    check_keys(config, "the config")
    missing = sorted(set(SCHEMA) - set(config))
    if missing:
        raise TrainError(f"config is missing key {missing[0]!r}")
    out: dict[str, Any] = {}
    for key, spec in SCHEMA.items():
        value = config[key]
        if spec == FREE:
            if not isinstance(value, Mapping):
                raise TrainError(f"config {key!r} must be a mapping, got {value!r}")
            out[key] = dict(value)
        elif isinstance(spec, dict):
            if value is None and key in _NULLABLE_SECTIONS:
                out[key] = None
                continue
            if not isinstance(value, Mapping):
                raise TrainError(f"config {key!r} must be a mapping, got {value!r}")
            absent = sorted(set(spec) - set(value))
            if absent:
                raise TrainError(f"config is missing key {key}.{absent[0]}")
            out[key] = {k: f.check(f"{key}.{k}", value[k]) for k, f in spec.items()}
        else:
            out[key] = spec.check(key, value)
    out["algo"] = check_algo_kwargs(out["algo"], algo_class, algo)
    check_env_types(out["env"], env_defaults or {})
    return out


def check_env_types(env: Mapping[str, Any], defaults: Mapping[str, Any]) -> None:
    """The YAML type of each ``env`` argument against its default's: a number (or a list of
    numbers, or null) for a float default, an integer for an int, true/false (or a mapping:
    e.g. ``randomize``) for a bool, a string for a string. Values and unknown names are the
    env's to check."""
    for key, value in env.items():
        default = defaults.get(key)
        if value is None or default is None:
            continue
        name = f"env.{key}"
        if isinstance(default, bool):
            if not isinstance(value, bool | Mapping):
                raise TrainError(f"config {name!r} must be true or false, got {value!r}")
        elif isinstance(default, int):
            check_type(name, value, int)
        elif isinstance(default, float | tuple):
            items = value if isinstance(value, list) else [value]
            if not items or not all(_is_number(x) for x in items):
                raise TrainError(
                    f"config {name!r} must be a number or a list of numbers, got {value!r}"
                )
        elif isinstance(default, str):
            check_type(name, value, str)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def check_algo_kwargs(kwargs: Mapping[str, Any], algo_class: Any, algo: str) -> dict[str, Any]:
    """Check the ``algo`` section against ``algo_class.__init__``: known argument names, types
    of the SB3 defaults; plus ``action_noise_sigma`` (Gaussian exploration noise in units of
    the action bound) for the off-policy continuous algorithms."""
    params = inspect.signature(algo_class.__init__).parameters
    allowed = set(params) - _RUNNER_ARGS - {"self"}
    if algo in CONTINUOUS_ONLY:
        allowed.add("action_noise_sigma")
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        name = f"algo.{key}"
        if key not in allowed:
            hint = " (set by the runner)" if key in _RUNNER_ARGS else ""
            raise TrainError(
                f"unknown config key {name!r}{hint}: not an argument of {algo_class.__name__}"
            )
        if key == "action_noise_sigma":
            out[key] = Field(float, minimum=0.0).check(name, value)
            continue
        default = params[key].default if key != "policy" else "MlpPolicy"
        out[key] = _check_algo_value(name, key, value, default)
    return out


def check_net_arch(name: str, value: Any) -> None:
    """TrainError unless ``value`` is SB3's ``net_arch``: a list of layer widths (integers
    >= 1), or a mapping of such lists (``pi``/``vf``/``qf``); torch would fail on it later."""
    lists = value.items() if isinstance(value, Mapping) else [("", value)]
    for part, widths in lists:
        where = f"{name}.{part}" if part else name
        if not isinstance(widths, list) or not all(
            isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in widths
        ):
            raise TrainError(
                f"config {where!r} must be a list of layer widths (integers >= 1), got {widths!r}"
            )


def _check_algo_value(name: str, key: str, value: Any, default: Any) -> Any:
    if key in _MAPPING_ARGS:
        if value is not None and not isinstance(value, Mapping):
            raise TrainError(f"config {name!r} must be a mapping, got {value!r}")
        if key == "policy_kwargs" and value is not None and "net_arch" in value:
            check_net_arch(f"{name}.net_arch", value["net_arch"])
        return None if value is None else dict(value)
    if key in _NUMBER_ARGS:
        return None if value is None else check_type(name, value, float)
    if key == "train_freq" and isinstance(value, list):
        # SB3's (frequency, unit) form, e.g. [1, "episode"]
        if len(value) != 2 or not isinstance(value[0], int) or value[1] not in ("step", "episode"):
            raise TrainError(f"config {name!r} must be an integer or [n, 'step'|'episode']")
        return tuple(value)
    if isinstance(default, str) and default == "auto":
        # e.g. SAC's ent_coef / target_entropy: "auto", "auto_0.1" or a number
        if isinstance(value, str):
            return value
        return check_type(name, value, float)
    if key in _FLOAT_ARGS:
        return check_type(name, value, float)
    if isinstance(default, bool | int | float | str):
        return check_type(name, value, type(default))
    return value


def resolve(
    task: str,
    algo: str,
    algo_class: Any,
    user_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    env_defaults: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The validated config of a new run: shipped ⊕ ``user_file`` ⊕ ``overrides``."""
    config = read_yaml(shipped_config_path(task, algo))
    if user_file is not None:
        user = read_yaml(user_file)
        check_keys(user, str(user_file))
        config = merge(config, user)
    config = merge(config, dict(overrides or {}))
    return validate(config, algo_class, algo, env_defaults)


def dump(config: Mapping[str, Any]) -> str:
    """The config as YAML text (tuples as lists, so ``safe_load`` reads it back)."""

    def plain(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [plain(v) for v in x]
        return x

    return yaml.safe_dump(plain(config), sort_keys=False)
