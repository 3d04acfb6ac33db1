"""A saved Stable-Baselines3 agent as a :class:`~phantom_mmac.policies.base.Policy`, used like
the fixed controllers (same ``predict``, same per-env state handling)::

    policy = load_learned_policy("residual", "runs/residual-sac/model.zip")
    action, _ = policy.predict(obs, episode_start=starts)   # obs (12,) or (n, 12), torques N·m

Every saved agent has a metadata file next to it, ``<model>.json`` for ``<model>.zip``
(written by ``phantom-mmac train``): the task, the observation-layout version, the algorithm,
and what the task needs to rebuild the agent's inputs (for ``residual``: the base controller's
name and overrides, the residual bound, the control period, the observation normalisation if
the run used one). A model of another task or another layout is refused with a
``ValueError`` naming both.

**Safety**: loading a model unpickles data (SB3's zip holds pickled objects), which can run
arbitrary code. Load only files you trained yourself, were given by someone you trust, or that
ship with this package — never a file from an untrusted source.

Stable-Baselines3 and torch are imported only when a model is loaded (the ``rl`` extra).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from phantom_mmac.policies.base import AgentOnController, Policy
from phantom_mmac.train.residual import (
    as_residual_bound,
    make_base_policy,
    residual_observation,
    validate_residual_action,
)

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


def load_learned_policy(kind: str, path: str | Path, device: str = "cpu") -> Policy:
    """The agent saved at ``path`` (``.zip``, suffix optional) as a Policy of task ``kind``
    (``"residual"`` or ``"switching"``), or the rl-zoo3 run folder ``path`` of a direct-torque
    agent (``"zoo"``, see :mod:`phantom_mmac.train.zoo_agent`).

    Raises ``FileNotFoundError`` if the model is missing and ``ValueError`` if its metadata is
    missing, of another task or of another observation layout. Unpickles the file: only load
    files from a source you trust (see the module docstring).
    """
    from phantom_mmac.train.config import algorithm_class
    from phantom_mmac.train.tasks import get_task

    if kind == "zoo":  # no metadata: the zoo's own run folder
        from phantom_mmac.train.zoo_agent import load_zoo_policy

        return load_zoo_policy(path, device)
    spec = get_task(kind)
    path = model_file(path)
    if not path.is_file():
        raise FileNotFoundError(f"no agent at {path}")
    meta = read_metadata(path)
    check_metadata(meta, kind, spec.obs_layout, path)
    model = algorithm_class(meta.get("algo")).load(path, device=device)
    if model.observation_space.shape != (meta.get("obs_dim"),):
        raise ValueError(
            f"{path}: observation shape {model.observation_space.shape} does not match its "
            f"metadata ({meta.get('obs_dim')},)"
        )
    return spec.learned_policy(model, meta)


def normalize_observation(obs: np.ndarray, normalization: Mapping[str, Any] | None) -> np.ndarray:
    """Apply a run's VecNormalize observation statistics as VecNormalize does (float32 out)."""
    if normalization is None:
        return obs
    mean = np.asarray(normalization["mean"])
    var = np.asarray(normalization["var"])
    clip = normalization["clip_obs"]
    scaled = (obs - mean) / np.sqrt(var + normalization["epsilon"])
    return np.clip(scaled, -clip, clip).astype(np.float32)


class LearnedResidualPolicy(AgentOnController):
    """A residual agent with its base controller: ``τ = τ_base + b ⊙ clip(a, −1, 1)``.

    Per step the base controller (its own per-env state) gives τ_base [N·m] and its estimates;
    they form the agent's observation exactly as in ``PhantomResidual-v0``, so the agent acts
    as it did in training. ``predict`` takes ``deterministic`` to the SB3 model (default True).

    Args:
        model: the SB3 model (anything with SB3's ``predict``).
        base: the base controller policy.
        bound: residual bound b [N·m], scalar or (3,).
        obs_normalization: the run's VecNormalize statistics (``mean``, ``var``,
            ``clip_obs``, ``epsilon``) or None.
        dt: control period [s].
    """

    def __init__(
        self,
        model: Any,
        base: Policy,
        bound: ArrayLike,
        obs_normalization: Mapping[str, Any] | None = None,
        dt: float | None = None,
    ) -> None:
        super().__init__(model, base, dt)
        self.base = base
        self.bound = as_residual_bound(bound)
        self.obs_normalization = obs_normalization
        self._residual = np.zeros((0, 3))

    @classmethod
    def from_metadata(cls, model: Any, meta: Mapping[str, Any]) -> LearnedResidualPolicy:
        """Rebuild from a saved agent's metadata (base controller, bound, dt, normalisation)."""
        base = make_base_policy(meta["base"], meta["dt"], meta.get("base_overrides"))
        return cls(model, base, meta["residual_bound"], meta.get("obs_normalization"), meta["dt"])

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        self._residual = np.zeros((n, 3))

    def _step(self, obs: np.ndarray) -> np.ndarray:
        tau_base, _ = self.base.predict(obs, episode_start=self._starts)
        self._starts[:] = False
        features = residual_observation(obs, tau_base, self.base.diagnostics())
        action, _ = self.model.predict(
            normalize_observation(features, self.obs_normalization),
            deterministic=self._deterministic,
        )
        self._residual = validate_residual_action(action, obs.shape[0]) * self.bound
        return tau_base + self._residual

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The base controller's diagnostics plus ``residual_torque (n, 3)`` [N·m]."""
        self._require_state()
        out = self.base.diagnostics()
        out["residual_torque"] = self._residual.copy()
        return out

    def switch_times(self, i: int) -> list[float]:
        return self.base.switch_times(i)
