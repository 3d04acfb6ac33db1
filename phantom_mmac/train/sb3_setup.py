"""What a run hands SB3: the task as a monitored VecEnv, its normalization, the algorithm's
constructor arguments from the config, torch's thread count, and the algorithm/task check.

torch and SB3 are imported inside the functions: importing this module loads neither.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from phantom_mmac.train import config as cfg
from phantom_mmac.train.tasks import TaskSpec, TrainError


def make_vec_env(spec: TaskSpec, n_envs: int, env_kwargs: Mapping[str, Any]) -> Any:
    """The task over ``n_envs`` plants as SB3 VecEnv, with ``VecMonitor`` (episode stats)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from phantom_mmac.train.vec_env import TaskVecEnv

    try:
        task = spec.make_task(n_envs, **env_kwargs)
    except (TypeError, ValueError) as err:
        raise TrainError(f"config env: {err}") from None
    except MemoryError:
        raise TrainError(f"not enough memory for {n_envs} simulated plants (n_envs)") from None
    return VecMonitor(TaskVecEnv(task))


def normalized(venv: Any, config: Mapping[str, Any], training: bool) -> Any:
    """``venv`` wrapped in ``VecNormalize`` as the config's ``normalize`` says (as is if null);
    an evaluation env (``training=False``) neither updates statistics nor scales rewards."""
    norm = config["normalize"]
    if norm is None:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(
        venv,
        training=training,
        norm_obs=norm["norm_obs"],
        norm_reward=norm["norm_reward"] and training,
        clip_obs=norm["clip_obs"],
        clip_reward=norm["clip_reward"],
        gamma=config["algo"].get("gamma", 0.99),
    )


def algo_kwargs(config: Mapping[str, Any], action_dim: int) -> tuple[str, dict[str, Any]]:
    """``(policy, constructor kwargs)`` from the config's ``algo`` section: the YAML-only forms
    (``action_noise_sigma``, an ``activation_fn`` by name) turned into SB3 objects."""
    kwargs = dict(config["algo"])
    policy = kwargs.pop("policy", "MlpPolicy")
    sigma = kwargs.pop("action_noise_sigma", None)
    if sigma:
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(action_dim), np.full(action_dim, sigma))
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    if "activation_fn" in policy_kwargs:
        import torch

        name = policy_kwargs["activation_fn"]  # one of schemas.train.ACTIVATIONS
        classes = {"leaky_relu": "LeakyReLU", "silu": "SiLU", "gelu": "GELU", "elu": "ELU"}
        policy_kwargs["activation_fn"] = getattr(torch.nn, classes.get(name, name.capitalize()))
        kwargs["policy_kwargs"] = policy_kwargs
    return policy, kwargs


def torch_threads(n: int) -> None:
    """Let torch use ``n`` threads (the config's ``torch_threads``)."""
    import torch

    torch.set_num_threads(n)


def check_algorithm(spec: TaskSpec, algo: str) -> None:
    """TrainError unless ``algo`` is known and suits the task's action space."""
    if algo not in cfg.ALGORITHMS:
        raise TrainError(f"unknown algorithm {algo!r}; known: {', '.join(cfg.ALGORITHMS)}")
    if algo in cfg.DISCRETE_ONLY and not spec.discrete:
        raise TrainError(
            f"algorithm {algo!r} needs a discrete action space; task {spec.name!r} is continuous"
        )
    if algo in cfg.CONTINUOUS_ONLY and spec.discrete:
        raise TrainError(
            f"algorithm {algo!r} needs a continuous action space; task {spec.name!r} is discrete"
        )
