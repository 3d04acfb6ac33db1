"""Saved Stable-Baselines3 agents as :class:`~phantom_mmac.policies.base.Policy` objects, used
like the fixed controllers (same ``predict``, same per-env state handling)::

    policy = load_learned_policy("residual", "runs/residual-sac/model.zip")
    action, _ = policy.predict(obs, episode_start=starts)   # obs (12,) or (n, 12), torques N·m

A saved agent is a model plus its metadata file (:mod:`phantom_mmac.train.metadata`): the
task it was trained on rebuilds the agent's inputs from the encoder-only observation, through
the controller the agent acts on (:class:`AgentOnController`): the residual task's base
controller (:class:`LearnedResidualPolicy`) or the switching task's Algorithm 2
(:class:`SwitchingAgentPolicy`). rl-zoo3 runs of direct-torque agents load through
:mod:`phantom_mmac.train.zoo_agent`.

**Safety**: loading a model unpickles data (SB3's zip holds pickled objects), which can run
arbitrary code. Load only files you trained yourself, were given by someone you trust, or that
ship with this package — never a file from an untrusted source.

Stable-Baselines3 and torch are imported only when a model is loaded (the ``rl`` extra).

This module is what the ``evaluate`` side uses of ``train``: :func:`load_learned_policy`,
:func:`load_plain_model` (a plain SB3 zip, ``sb3:ALGO:PATH``, ALGO one of ``ALGORITHMS``),
and, before anything is loaded, :func:`agent_label`, :func:`check_saved_agent` and
:func:`read_metadata` (a saved agent's metadata, from :mod:`phantom_mmac.train.metadata`).
"""

from __future__ import annotations

import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from phantom_mmac._validate import integer
from phantom_mmac.policies import ControllerPolicy, Policy
from phantom_mmac.train.config import ALGORITHMS as ALGORITHMS  # for evaluate: sb3:ALGO:PATH
from phantom_mmac.train.config import algorithm_class
from phantom_mmac.train.metadata import (
    PolicyPredictor,
    check_metadata,
    for_prediction,
    model_file,
    normalize_observation,
    read_metadata,
)
from phantom_mmac.train.residual import (
    as_residual_bound,
    make_base_policy,
    residual_observation,
    validate_residual_action,
)
from phantom_mmac.train.switching import (
    decision_state,
    make_controller,
    validate_switching_action,
)
from phantom_mmac.train.tasks import get_task
from phantom_mmac.train.zoo_agent import load_zoo_policy, zoo_label, zoo_run

#: members every Stable-Baselines3 model zip has (SB3 save_to_zip_file)
SB3_MEMBERS = ("data", "policy.pth")


class AgentOnController(Policy):
    """A learned SB3 ``model`` acting through a fixed ``controller`` that keeps its own per-env
    state: the parts every learned policy shares. ``predict`` hands ``deterministic`` to the
    model (default True); env i's controller restarts in the same call that acts on it, so a
    subclass's ``_step`` passes ``self._starts`` to the controller and then clears it."""

    def __init__(
        self, model: PolicyPredictor, controller: Policy, dt: float | None = None
    ) -> None:
        super().__init__(controller.dt if dt is None else dt)
        self.model = model
        self.controller = controller
        self._deterministic = True
        self._starts = np.zeros(0, dtype=bool)

    @property
    def check_finite(self) -> bool:  # type: ignore[override]
        """One switch for the agent and its controller (the controller's torque is summed)."""
        return self.controller.check_finite

    @check_finite.setter
    def check_finite(self, value: bool) -> None:
        self.controller.check_finite = bool(value)

    def reset(self) -> None:
        """Forget all per-env state, the controller's too; the next ``predict`` starts every env
        afresh."""
        super().reset()
        self.controller.reset()

    def _allocate(self, n: int) -> None:
        self._starts = np.ones(n, dtype=bool)

    def _reset_envs(self, mask: np.ndarray, obs: np.ndarray) -> None:
        self._starts |= mask


class LearnedResidualPolicy(AgentOnController):
    """A residual agent with its base controller: ``τ = τ_base + b ⊙ clip(a, −1, 1)``.

    Per step the base controller (its own per-env state) gives τ_base [N·m] and its estimates;
    they form the agent's observation exactly as in ``PhantomResidual-v1``, so the agent acts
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
        model: PolicyPredictor,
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
    def from_metadata(
        cls, model: PolicyPredictor, meta: Mapping[str, Any]
    ) -> LearnedResidualPolicy:
        """Rebuild from a saved agent's metadata (base controller, bound, dt, normalisation)."""
        base = make_base_policy(meta["base"], meta["dt"], meta.get("base_overrides"))
        return cls(model, base, meta["residual_bound"], meta.get("obs_normalization"), meta["dt"])

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        self._residual = np.zeros((n, 3))

    def _step(self, obs: np.ndarray) -> np.ndarray:
        tau_base = self.base._predict_valid(obs, self._starts)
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

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        """The base controller's (``Policy.recorded_diagnostics``)."""
        self._require_state()
        return self.base.recorded_diagnostics()

    def switch_times(self, i: int) -> list[float]:
        """Times [s since the episode start] of env ``i``'s switches: its base controller's."""
        return self.base.switch_times(i)


class SwitchingAgentPolicy(AgentOnController):
    """A switching agent with its Algorithm 2 controller, used like the fixed controllers.

    Per control step the controller takes in the measurement (``prepare``); at the decision
    steps of each env's episode (k = 0, k_d, 2·k_d, … with k_d = ``decision_steps``) the agent
    gets the observation of ``PhantomSwitching-v1`` and its choice is applied exactly as in the
    env; then the controller acts. So the agent acts as it did in training.

    Args:
        model: the SB3 model (anything with SB3's ``predict``).
        controller: Algorithm 2 in external-decision mode (:func:`make_controller`).
        decision_steps: k_d.
        n_candidates: K.
        obs_normalization: the run's VecNormalize statistics or None.
        dt: control period [s].
    """

    def __init__(
        self,
        model: PolicyPredictor,
        controller: ControllerPolicy,
        decision_steps: int,
        n_candidates: int,
        obs_normalization: Mapping[str, Any] | None = None,
        dt: float | None = None,
    ) -> None:
        super().__init__(model, controller, dt)
        self.decision_steps = integer("decision_steps", decision_steps)
        self.n_candidates = integer("n_candidates", n_candidates)
        self.obs_normalization = obs_normalization

    @classmethod
    def from_metadata(
        cls, model: PolicyPredictor, meta: Mapping[str, Any]
    ) -> SwitchingAgentPolicy:
        """Rebuild from a saved agent's metadata (controller, k_d, K, dt, normalisation)."""
        controller = make_controller(
            meta["controller"], meta["dt"], meta.get("controller_overrides")
        )
        return cls(
            model,
            controller,
            meta["decision_steps"],
            meta["n_candidates"],
            meta.get("obs_normalization"),
            meta["dt"],
        )

    def _step(self, obs: np.ndarray) -> np.ndarray:
        self.controller._prepare_valid(obs, self._starts)
        self._starts[:] = False
        deciding = self.step_index() % self.decision_steps == 0
        if deciding.any():
            state = decision_state(self.controller, self.n_candidates)
            action, _ = self.model.predict(
                normalize_observation(state["obs"], self.obs_normalization),
                deterministic=self._deterministic,
            )
            a = validate_switching_action(action, obs.shape[0], self.n_candidates)
            rows = np.flatnonzero(deciding & (a > 0) & state["theta_ls_available"])
            if rows.size:
                index = state["candidate_index"][rows, a[rows] - 1]
                self.controller.supervisor.request_reset(rows, index)
        return self.controller.act()

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The controller's diagnostics (θ̂, θ_LS, ΔW, switches, …)."""
        self._require_state()
        return self.controller.diagnostics()

    def recorded_diagnostics(self) -> dict[str, np.ndarray]:
        """The controller's (``Policy.recorded_diagnostics``)."""
        self._require_state()
        return self.controller.recorded_diagnostics()

    def switch_times(self, i: int) -> list[float]:
        """Times [s since the episode start] of env ``i``'s θ̂ resets, the agent's choices."""
        return self.controller.switch_times(i)


#: the policy class of each task's saved agents (every task of ``tasks.TASKS``; tested)
AGENT_POLICIES: dict[str, type[LearnedResidualPolicy] | type[SwitchingAgentPolicy]] = {
    "residual": LearnedResidualPolicy,
    "switching": SwitchingAgentPolicy,
}


def load_learned_policy(kind: str, path: str | Path, device: str = "cpu") -> Policy:
    """The agent saved at ``path`` (``.zip``, suffix optional) as a Policy of task ``kind``
    (``"residual"`` or ``"switching"``), or the rl-zoo3 run folder ``path`` of a direct-torque
    agent (``"zoo"``, see :mod:`phantom_mmac.train.zoo_agent`).

    Raises ``FileNotFoundError`` if the model is missing and ``ValueError`` if its metadata is
    missing, of another task or of another observation layout. Unpickles the file: only load
    files from a source you trust (see the module docstring).
    """
    if kind == "zoo":  # no metadata: the zoo's own run folder
        return load_zoo_policy(path, device)
    spec = get_task(kind)
    path = model_file(path)
    if not path.is_file():
        raise FileNotFoundError(f"no agent at {path}")
    meta = read_metadata(path)
    check_metadata(meta, kind, spec.obs_layout, path)
    model = for_prediction(algorithm_class(meta.get("algo")).load(path, device=device))
    if model.observation_space.shape != (meta.get("obs_dim"),):
        raise ValueError(
            f"{path}: observation shape {model.observation_space.shape} does not match its "
            f"metadata ({meta.get('obs_dim')},)"
        )
    return AGENT_POLICIES[kind].from_metadata(model, meta)


def load_plain_model(algo: str, path: str | Path, device: str = "cpu") -> Any:
    """A plain Stable-Baselines3 model, ``ALGO.load(path)`` for ``algo`` one of
    :data:`ALGORITHMS`, with no metadata file: its ``predict`` is SB3's, on the env's raw
    observation (evaluate checks its spaces), the policy in evaluation mode
(:func:`~phantom_mmac.train.metadata.for_prediction`). Unpickles the zip: see **Safety** above."""
    return for_prediction(algorithm_class(algo).load(str(path), device=device))


def agent_label(kind: str, path: str | Path) -> str:
    """The run label of the agent of task ``kind`` at ``path``: ``kind:<file stem>``, or for an
    rl-zoo3 run folder ``zoo:<algo>/<folder>`` (:func:`~phantom_mmac.train.zoo_agent.zoo_label`)."""
    return zoo_label(path) if kind == "zoo" else f"{kind}:{Path(path).stem}"


def check_saved_agent(kind: str, path: str | Path) -> None:
    """``ValueError`` unless :func:`load_learned_policy` can load ``path`` as an agent of
    ``kind``: its metadata names the task and the current observation layout (a zoo folder: its
    files), and its zip is whole (table of contents, SB3's members, every member's CRC).
    Nothing is unpickled."""
    model = Path(path)
    if kind == "zoo":  # no metadata: the folder's files, then its zip as below
        model = zoo_run(model).model
    else:
        check_metadata(read_metadata(model), kind, get_task(kind).obs_layout, model)
    try:
        with zipfile.ZipFile(model) as archive:
            missing = [m for m in SB3_MEMBERS if m not in archive.namelist()]
            broken = archive.testzip()
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as err:
        raise ValueError(f"{model} is not a readable zip ({err})") from None
    if missing:
        raise ValueError(f"{model} is not a Stable-Baselines3 model (no {missing[0]})")
    if broken is not None:
        raise ValueError(f"{model} is corrupt ({broken} fails its checksum)")
