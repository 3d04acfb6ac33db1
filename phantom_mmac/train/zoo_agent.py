"""An agent trained by rl-zoo3 on a direct-torque id, as a :class:`~phantom_mmac.policies.Policy`.

rl-zoo3 writes each run to ``<log folder>/<algo>/<env id>_<k>/``: the final model
``<env id>.zip``, and ``<env id>/vecnormalize.pkl`` (the observation statistics; the shipped
hyperparameter files ``train/zoo/*.yml`` always normalise), beside ``config.yml`` and
``args.yml``. :func:`load_zoo_policy` makes such a folder a policy that plays the agent's
torques, batched over envs like every controller::

    policy = load_zoo_policy("logs/ppo/PhantomTrackingRandomized-v1_1")
    action, _ = policy.predict(obs, episode_start=starts)  # obs (n, 12) -> torques (n, 3) N·m

At test time the observation statistics are frozen (the policy never updates them) and no
reward is normalised (a policy sees none). Loading unpickles the zip and ``vecnormalize.pkl``:
load only run folders you made or trust (see :mod:`phantom_mmac.train.agents`).
Stable-Baselines3 is imported only by :func:`load_zoo_policy`.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from phantom_mmac.envs.observation import OBS_DIM
from phantom_mmac.policies.base import N_JOINTS, Policy
from phantom_mmac.policies.presets import CONTROL_PERIOD
from phantom_mmac.train.metadata import PolicyPredictor, for_prediction, normalize_observation

#: the ids whose action is the joint torque itself [N·m]
TORQUE_ENV_IDS = ("PhantomTracking-v1", "PhantomTrackingRandomized-v1")
#: the algorithms of the shipped zoo files that act on a continuous torque
ZOO_ALGORITHMS = ("ppo", "sac", "td3")


@dataclasses.dataclass(frozen=True)
class ZooRun:
    """The files of one rl-zoo3 run folder (checked to exist by :func:`zoo_run`)."""

    folder: Path
    algo: str
    env_id: str

    @property
    def model(self) -> Path:
        return self.folder / f"{self.env_id}.zip"

    @property
    def vecnormalize(self) -> Path:
        return self.folder / self.env_id / "vecnormalize.pkl"


def zoo_label(folder: str | Path) -> str:
    """``zoo:<algo>/<run folder name>``, e.g. ``zoo:ppo/PhantomTrackingRandomized-v1_1``: the
    zoo numbers runs per algorithm, so the algorithm is needed to tell runs apart."""
    folder = Path(folder).resolve()
    return f"zoo:{folder.parent.name}/{folder.name}"


def zoo_run(folder: str | Path) -> ZooRun:
    """The files of the rl-zoo3 run at ``folder``, checked without unpickling anything.

    ``ValueError`` naming the path if ``folder`` is not a directory, holds no ``<id>.zip`` of
    a direct-torque id (:data:`TORQUE_ENV_IDS`; the zip of another id is named), is not inside
    a folder named after its algorithm (:data:`ZOO_ALGORITHMS`, the zoo's layout) or lacks
    ``<id>/vecnormalize.pkl``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"zoo run folder {folder} is not a directory")
    env_ids = [e for e in TORQUE_ENV_IDS if (folder / f"{e}.zip").is_file()]
    if len(env_ids) != 1:
        others = sorted(p.name for p in folder.glob("*.zip"))
        found = f"it holds {', '.join(others)}" if others else "it holds no .zip"
        raise ValueError(
            f"zoo run folder {folder}: needs exactly one model <env id>.zip of a direct-torque "
            f"id ({', '.join(TORQUE_ENV_IDS)}); {found}"
        )
    algo = folder.resolve().parent.name
    if algo not in ZOO_ALGORITHMS:
        raise ValueError(
            f"zoo run folder {folder}: its parent folder {algo!r} is not an algorithm "
            f"({', '.join(ZOO_ALGORITHMS)}); rl-zoo3 writes <log>/<algo>/<env id>_<k>"
        )
    run = ZooRun(folder, algo, env_ids[0])
    if not run.vecnormalize.is_file():
        raise ValueError(
            f"{run.vecnormalize} not found: the zoo run {folder} has no observation "
            "statistics (the shipped zoo files normalise observations)"
        )
    return run


def load_zoo_policy(folder: str | Path, device: str = "cpu") -> ZooPolicy:
    """The agent of the rl-zoo3 run at ``folder`` (see :func:`zoo_run`) on ``device``, with
    its frozen observation statistics. ``ValueError`` naming the path for a bad folder, a
    ``vecnormalize.pkl`` that is not a VecNormalize, or a model whose observation is not
    ``(12,)`` or whose action is not ``(3,)``. Unpickles both files (trusted folders only)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from phantom_mmac.train.config import algorithm_class

    run = zoo_run(folder)
    with open(run.vecnormalize, "rb") as f:
        norm = pickle.load(f)  # noqa: S301  (a run folder the user chose to trust)
    if not isinstance(norm, VecNormalize):
        raise ValueError(f"{run.vecnormalize} is not a VecNormalize ({type(norm).__name__})")
    model = for_prediction(algorithm_class(run.algo).load(run.model, device=device))
    if model.observation_space.shape != (OBS_DIM,) or model.action_space.shape != (N_JOINTS,):
        raise ValueError(
            f"{run.model}: observation {model.observation_space.shape} and action "
            f"{model.action_space.shape} are not the tracking task's ({OBS_DIM},) and "
            f"({N_JOINTS},)"
        )
    stats = None
    if norm.norm_obs:
        stats = {"mean": norm.obs_rms.mean, "var": norm.obs_rms.var, "clip_obs": norm.clip_obs,
                 "epsilon": norm.epsilon}  # fmt: skip
    return ZooPolicy(model, stats, name=zoo_label(folder))


class ZooPolicy(Policy):
    """An SB3 model acting on the tracking task directly: ``τ = model(normalised obs)``.

    The model is a feed-forward policy (no memory), so episode starts restart nothing.
    ``predict`` hands ``deterministic`` (default True) to the model; torques are float64
    [N·m] as the model returns them (SB3 clips them to the env's limits).

    Args:
        model: the SB3 model (anything with SB3's ``predict``), observation ``(12,)``.
        obs_normalization: VecNormalize statistics (``mean``, ``var``, ``clip_obs``,
            ``epsilon``) or None.
        dt: control period [s] the agent was trained at.
        name: label of the agent.
    """

    def __init__(
        self,
        model: PolicyPredictor,
        obs_normalization: dict[str, Any] | None,
        dt: float = CONTROL_PERIOD,
        name: str = "zoo",
    ) -> None:
        super().__init__(dt)
        self.model = model
        self.obs_normalization = obs_normalization
        self.name = name
        self._deterministic = True

    def _allocate(self, n: int) -> None:
        pass  # no per-env state

    def _reset_envs(self, mask: np.ndarray, obs: np.ndarray) -> None:
        pass  # no per-env state

    def _step(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(
            normalize_observation(obs, self.obs_normalization), deterministic=self._deterministic
        )
        return np.asarray(action, dtype=np.float64).reshape(obs.shape[0], N_JOINTS)
