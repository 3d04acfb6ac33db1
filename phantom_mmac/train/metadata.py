"""What is saved next to every agent, and the observation statistics it records (torch-free).

Every saved agent has a metadata file next to it, ``<model>.json`` for ``<model>.zip``
(written by ``phantom-mmac train``): the task, the observation-layout version, the algorithm,
and what the task needs to rebuild the agent's inputs (for ``residual``: the base controller's
name and overrides, the residual bound, the control period, the observation normalisation if
the run used one). A model of another task or another layout is refused with a
``ValueError`` naming both. :class:`PolicyPredictor` is the one thing a policy asks of the
saved model. Reading metadata unpickles nothing (see :mod:`phantom_mmac.train.agents`
for loading the model itself).
"""

from __future__ import annotations

import json
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np


class PolicyPredictor(Protocol):
    """What a policy needs of a saved model: SB3's ``predict`` (``BaseAlgorithm.predict``).

    ``observation (n, d)`` float32 as the model was trained on; returns the actions ``(n, …)``
    and the recurrent state (None for the feed-forward policies of this package)."""

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The actions for ``observation`` and the next recurrent state, as SB3's ``predict``."""
        ...


METADATA_FORMAT = "phantom_mmac.learned_agent"
METADATA_VERSION = 1


def metadata_path(model_path: str | Path) -> Path:
    """``model.zip`` → ``model.json``."""
    return Path(model_path).with_suffix(".json")


def model_file(path: str | Path) -> Path:
    """The model file for ``path`` given with or without its ``.zip`` suffix."""
    path = Path(path)
    return path if path.suffix == ".zip" else path.with_name(path.name + ".zip")


def read_metadata(model_path: str | Path) -> dict[str, Any]:
    """The metadata of a saved agent; ``ValueError`` if it is missing or not ours."""
    meta_path = metadata_path(model_file(model_path))
    try:
        meta = json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise ValueError(
            f"{meta_path} not found: {model_path} is not a phantom_mmac agent (no metadata)"
        ) from None
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read agent metadata {meta_path}: {err}") from None
    if not isinstance(meta, dict) or meta.get("format") != METADATA_FORMAT:
        raise ValueError(f"{meta_path} is not phantom_mmac agent metadata")
    if meta.get("format_version") != METADATA_VERSION:
        raise ValueError(
            f"{meta_path}: metadata version {meta.get('format_version')!r} is not supported "
            f"(this version reads {METADATA_VERSION})"
        )
    return meta


def check_metadata(meta: Mapping[str, Any], kind: str, obs_layout: str, source: Any) -> None:
    """``ValueError`` unless ``meta`` is of task ``kind`` with observation layout ``obs_layout``."""
    if meta.get("task") != kind:
        raise ValueError(f"{source} is an agent of task {meta.get('task')!r}, not {kind!r}")
    if meta.get("obs_layout") != obs_layout:
        raise ValueError(
            f"{source} has observation layout {meta.get('obs_layout')!r}; task {kind!r} now "
            f"uses {obs_layout!r} (retrain the agent)"
        )


def for_prediction(model: Any) -> Any:
    """``model`` (a loaded SB3 algorithm) with its policy in evaluation mode from now on, and
    returned. SB3's ``predict`` switches the policy to evaluation mode at every call, which
    walks every module (a SAC policy's critics too, which predicting does not use): 40 % of a
    residual agent's prediction at one env. Afterwards the switch walks only when it changes
    the mode (training switches to training mode, and the next ``predict`` back), so every
    prediction is SB3's own."""
    policy = model.policy
    policy.set_training_mode(False)
    policy.set_training_mode = types.MethodType(set_training_mode, policy)
    return model


def set_training_mode(policy: Any, mode: bool) -> None:
    """The ``set_training_mode`` of a policy made by :func:`for_prediction`: its class's, when
    it changes the mode. (Named as the method, so that a pickled policy is restored with its
    class's own.)"""
    if bool(mode) != policy.training:
        type(policy).set_training_mode(policy, mode)


def normalize_observation(obs: np.ndarray, normalization: Mapping[str, Any] | None) -> np.ndarray:
    """Apply a run's VecNormalize observation statistics as VecNormalize does (float32 out)."""
    if normalization is None:
        return obs
    mean = np.asarray(normalization["mean"])
    var = np.asarray(normalization["var"])
    clip = normalization["clip_obs"]
    scaled = (obs - mean) / np.sqrt(var + normalization["epsilon"])
    return np.clip(scaled, -clip, clip).astype(np.float32)
