"""A trained agent as files: ``model.zip`` (SB3) and its ``model.json`` metadata (the format
is :mod:`phantom_mmac.train.metadata`'s; :mod:`phantom_mmac.train.agents` loads them)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phantom_mmac._io import atomic_write, write_json
from phantom_mmac.train.metadata import METADATA_FORMAT, METADATA_VERSION, metadata_path
from phantom_mmac.train.tasks import TaskSpec

if TYPE_CHECKING:  # torch and SB3 load only when training starts
    from stable_baselines3.common.base_class import BaseAlgorithm


def agent_metadata(
    spec: TaskSpec, algo: str, model: BaseAlgorithm, env_kwargs: Mapping[str, Any]
) -> dict[str, Any]:
    """The ``model.json`` of a saved agent (see :mod:`phantom_mmac.train.metadata`)."""
    venv = model.get_env()
    vecnorm = model.get_vec_normalize_env()
    normalization = None
    if vecnorm is not None and vecnorm.norm_obs:
        normalization = {
            "mean": vecnorm.obs_rms.mean,
            "var": vecnorm.obs_rms.var,
            "clip_obs": vecnorm.clip_obs,
            "epsilon": vecnorm.epsilon,
        }
    return {
        "format": METADATA_FORMAT,
        "format_version": METADATA_VERSION,
        "task": spec.name,
        "obs_layout": spec.obs_layout,
        **venv.unwrapped.task.metadata(),
        "algo": algo,
        "env": dict(env_kwargs),
        "obs_normalization": normalization,
        "num_timesteps": int(model.num_timesteps),
    }


def save_agent(path: Path, model: BaseAlgorithm, metadata: Mapping[str, Any]) -> None:
    """``path`` (a ``.zip``) and its ``.json`` metadata, each written atomically."""
    atomic_write(path, lambda p: model.save(p))
    write_json(metadata_path(path), dict(metadata))
