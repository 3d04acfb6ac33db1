"""``PhantomSwitching-v1``: learn Algorithm 2's switching choices.

:class:`PhantomSwitchingEnv` (its docstring is the env's specification: spaces, reward,
starting state, episode end, arguments, version history), the batched task behind it
(:class:`SwitchingTask`), and the decision state its observation is made of.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from phantom_mmac._validate import integer
from phantom_mmac.envs.core import ERROR_SCALE
from phantom_mmac.policies import ControllerPolicy, make_policy
from phantom_mmac.policies.presets import THETA_BOUND
from phantom_mmac.policies.switching import InstantaneousSupervisor
from phantom_mmac.train.residual import VELOCITY_ERROR_SCALE
from phantom_mmac.train.task import (
    BatchedTask,
    TaskEnv,
    TaskStep,
    TrackingTask,
)

ENV_ID = "PhantomSwitching-v1"  # registered by phantom_mmac.train (its ENV_IDS)
OBS_LAYOUT = "switching-v1"
CONTROLLERS = ("mm_instant", "mm_instant_ofb")
DEFAULT_CONTROLLER = "mm_instant"
DEFAULT_DECISION_STEPS = 10  # 50 ms at the 5 ms control period
DEFAULT_N_CANDIDATES = 8
OBS_BASE_DIM = 27  # the observation without the K ΔW entries
OBS_CLIP = 100.0
DELTA_W_UNIT = 1e-5  # J: the unit of the symlog of ΔW and W_0

_DECISION_KEYS = ("theta_ls_available", "candidate_index", "delta_w")


def symlog(x: np.ndarray) -> np.ndarray:
    """sign(x)·log10(1 + |x| / DELTA_W_UNIT), NaN as 0 (the ΔW scaling of the observation)."""
    out = np.sign(x) * np.log10(1.0 + np.abs(x) / DELTA_W_UNIT)
    return np.where(np.isnan(out), 0.0, out)


def decision_state(policy: ControllerPolicy, n_candidates: int) -> dict[str, np.ndarray]:
    """The agent's observation at a decision point and the candidates behind it.

    ``policy``: an Algorithm 2 controller between ``prepare()`` and ``act()`` of the step.
    Returns ``obs (n, 27 + K)`` float32 (layout: :class:`PhantomSwitchingEnv`), the offered
    candidates' ``candidate_theta (n, K, 8)`` (NaN while θ_LS is unavailable),
    ``candidate_index (n, K)`` int64 (−1 while unavailable) and ``delta_w (n, K)`` [J] (+inf
    while unavailable: no candidate beats keeping), and ``theta_ls_available (n,)`` bool."""
    sup = policy.supervisor
    sig = policy.signals
    theta_hat = policy.law.theta_hat
    theta, index, dw = sup.ranked_candidates(n_candidates, theta_hat)
    available = sup.available.copy()
    theta_ls = np.where(available[:, None], sup.theta_ls, 0.0)
    raw = np.empty((theta_hat.shape[0], OBS_BASE_DIM + n_candidates))
    raw[:, 0:3] = sig.e1 / ERROR_SCALE
    raw[:, 3:6] = sig.e2 / VELOCITY_ERROR_SCALE
    raw[:, 6:9] = sig.dq
    raw[:, 9:17] = theta_hat / THETA_BOUND
    raw[:, 17:25] = theta_ls / THETA_BOUND
    raw[:, 25] = available
    w_keep = 0.5 * sup.gamma.inverse_quadratic(theta_hat - theta_ls)
    raw[:, 26] = np.where(available, symlog(w_keep), 0.0)
    raw[:, OBS_BASE_DIM:] = np.where(available[:, None], symlog(dw), 0.0)
    obs = np.clip(raw, -OBS_CLIP, OBS_CLIP).astype(np.float32)
    return {
        "obs": obs,
        "candidate_theta": theta,
        "candidate_index": index,
        "delta_w": np.where(available[:, None], dw, np.inf),  # no candidate beats keeping
        "theta_ls_available": available,
    }


def make_controller(
    name: str, dt: float, overrides: Mapping[str, Any] | None = None
) -> ControllerPolicy:
    """Algorithm 2 (``name`` in :data:`CONTROLLERS`, with ``overrides``) in external-decision
    mode: its regression runs, its own reset rule is off (``ValueError`` for a bad argument)."""
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {name!r}")
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ValueError(f"controller_overrides must be a mapping, got {overrides!r}")
    policy = make_policy(name, dt=dt, **dict(overrides or {}))
    if not isinstance(policy.supervisor, InstantaneousSupervisor):  # pragma: no cover
        raise ValueError(f"{name} has no instantaneous supervisor")
    policy.supervisor.automatic = False
    return policy


def validate_switching_action(action: Any, n: int, n_candidates: int) -> np.ndarray:
    """The actions as ``(n,)`` int64 in [0, K]; ``ValueError`` if malformed or out of range."""
    a = np.asarray(action)
    if a.shape == (n, 1):
        a = a[:, 0]
    if a.shape != (n,) or a.dtype.kind not in "iuf":
        raise ValueError(f"switching action must be {n} integer(s) in [0, {n_candidates}]")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a) & (a == np.round(a))):
        raise ValueError(f"switching action must hold integers, got {a}")
    a = a.astype(np.int64)
    if np.any((a < 0) | (a > n_candidates)):
        raise ValueError(f"switching action must be in [0, {n_candidates}], got {a}")
    return a


class SwitchingTask(BatchedTask):
    """The switching task over N plants (spaces, reward: :class:`PhantomSwitchingEnv`).

    Args:
        num_envs: N.
        controller: ``"mm_instant"`` (state feedback, default) or ``"mm_instant_ofb"``.
        controller_overrides: keyword overrides of the controller (see ``make_policy``).
        decision_steps: k, control steps per decision, ≥ 1.
        n_candidates: K, candidates offered per decision, ≥ 1.
        randomize: plant randomization (default on); the tracking env's argument.
        **env_kwargs: the other ``PhantomTracking-v1`` arguments.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        controller: str = DEFAULT_CONTROLLER,
        controller_overrides: Mapping[str, Any] | None = None,
        decision_steps: int = DEFAULT_DECISION_STEPS,
        n_candidates: int = DEFAULT_N_CANDIDATES,
        randomize: Any = True,
        **env_kwargs: Any,
    ) -> None:
        super().__init__(num_envs)
        self.decision_steps = integer("decision_steps", decision_steps)
        self.n_candidates = integer("n_candidates", n_candidates)
        self.tracking = TrackingTask(self.num_envs, randomize=randomize, **env_kwargs)
        self.dt = self.tracking.dt
        self.controller_name = controller
        self.controller_overrides = dict(controller_overrides or {})
        self.controller = make_controller(controller, self.dt, controller_overrides)
        n_set = self.controller.supervisor.candidates.n_candidates
        if self.n_candidates > n_set:
            raise ValueError(f"n_candidates must be at most the {n_set} candidates of the set")
        self.obs_dim = OBS_BASE_DIM + self.n_candidates
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (self.obs_dim,), np.float32)
        self.action_space = gym.spaces.Discrete(self.n_candidates + 1)
        self._decision: dict[str, np.ndarray] | None = None

    @property
    def episode_steps(self) -> int | None:
        """Decisions in one episode: the tracking steps over ``decision_steps``, rounded up."""
        steps = self.tracking_core.max_steps
        return None if steps is None else -(-steps // self.decision_steps)

    def seed(self, seeds: Sequence[int | None]) -> None:
        """Set the root seed of every env whose entry is an int; None leaves that env's."""
        self.tracking.seed(seeds)

    def reset(self, options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode in every env (``options``: the tracking env's reset options):
        ``(obs (N, 27 + K) float32, info)`` of the first decision, with the candidates on
        offer in ``info``."""
        obs, info = self.tracking.reset(options)
        self.controller.prepare(obs, episode_start=np.ones(self.num_envs, dtype=bool))
        self._decision = decision_state(self.controller, self.n_candidates)
        info.update({key: self._decision[key] for key in _DECISION_KEYS})
        return self._decision["obs"], info

    def step(self, actions: Any, autoreset: bool = False) -> TaskStep:
        """One decision of every env: ``actions (N,)`` in [0, K] (0 keeps θ̂, k resets it to
        the k-th candidate where θ_LS is available), then ``decision_steps`` control periods of
        Algorithm 2; the reward is the tracking env's, summed over them."""
        if self._decision is None:
            raise RuntimeError("SwitchingTask.step() before reset()")
        a = validate_switching_action(actions, self.num_envs, self.n_candidates)
        sup = self.controller.supervisor
        requested = (a > 0) & self._decision["theta_ls_available"]
        rows = np.flatnonzero(requested)
        if rows.size:
            sup.request_reset(rows, self._decision["candidate_index"][rows, a[rows] - 1])
        n = self.num_envs
        reward = np.zeros(n)
        running = np.ones(n, dtype=bool)  # still in the episode this decision started in
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        info: dict[str, np.ndarray] = {}
        last = _Last(n)  # the decision state at the last observation of envs that ended
        for m in range(self.decision_steps):
            step = self.tracking.step(self.controller.act(), autoreset=False)
            reward[running] += step.reward[running]
            _merge_rows(info, step.info, running)
            ended = running & (step.terminated | step.truncated)
            terminated |= ended & step.terminated
            truncated |= ended & step.truncated
            running &= ~ended
            if m == self.decision_steps - 1 or not running.any():
                break
            # The next control step of the envs still running. An env whose episode has just
            # ended is stepped on with the rest (its numbers are not used any more), after its
            # last observation has been taken in.
            self.controller.prepare(step.obs)
            if ended.any():
                last.merge(decision_state(self.controller, self.n_candidates), ended)
        info["switch_count"] = sup.diagnostics()["switch_count"]
        info["requested_reset"] = requested
        obs = step.obs
        done = terminated | truncated
        ended_last = done & ~last.rows  # ended at the decision's last control step
        if autoreset and done.any():
            if ended_last.any():  # their last observation needs the controller's running state
                ahead = copy.deepcopy(self.controller)
                ahead.prepare(obs)
                last.merge(decision_state(ahead, self.n_candidates), ended_last)
            index = np.flatnonzero(done)
            obs[index], _ = self.tracking.start(index)
            self.controller.prepare(obs, episode_start=done)
        else:
            self.controller.prepare(obs)
        self._decision = decision_state(self.controller, self.n_candidates)
        if autoreset:
            shown, reported = self._decision, last.over(self._decision)
        else:  # the caller resets the envs that ended: they show their last observation
            shown = reported = last.over(self._decision)
        info.update({key: reported[key] for key in _DECISION_KEYS})
        result = TaskStep(shown["obs"], reward, terminated, truncated, info)
        if autoreset and done.any():
            result.final_obs = reported["obs"]
        return result

    def metadata(self) -> dict[str, Any]:
        """What a saved agent of this task records (JSON-able)."""
        return {
            "task": "switching",
            "obs_layout": OBS_LAYOUT,
            "obs_dim": self.obs_dim,
            "controller": self.controller_name,
            "controller_overrides": self.controller_overrides,
            "decision_steps": self.decision_steps,
            "n_candidates": self.n_candidates,
            "dt": self.dt,
        }


class _Last:
    """The decision state (:func:`decision_state`) at the last observation of the envs of a
    batch whose episodes ended, gathered over the control steps of a decision."""

    def __init__(self, n: int) -> None:
        self.rows = np.zeros(n, dtype=bool)
        self.state: dict[str, np.ndarray] | None = None

    def merge(self, state: dict[str, np.ndarray], rows: np.ndarray) -> None:
        """Take ``state`` in envs ``rows``."""
        if self.state is None:
            self.state = {key: value.copy() for key, value in state.items()}
        else:
            for key, value in state.items():
                self.state[key][rows] = value[rows]
        self.rows |= rows

    def over(self, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``state`` with the gathered rows replaced (a new dict of new arrays)."""
        if self.state is None:
            return state
        out = {}
        for key, value in state.items():
            rows = self.rows.reshape(self.rows.shape + (1,) * (value.ndim - 1))
            out[key] = np.where(rows, self.state[key], value)
        return out


def _merge_rows(into: dict[str, np.ndarray], new: Mapping[str, np.ndarray], rows: np.ndarray):
    """``into[key][rows] = new[key][rows]`` for every key of ``new`` (a key new to ``into``
    starts neutral: "" for ``termination_reason``, zeros otherwise)."""
    for key, value in new.items():
        if key not in into:
            into[key] = (
                np.full(value.shape, "", dtype=object)
                if value.dtype == object
                else (np.zeros_like(value))
            )
        into[key][rows] = value[rows]


class PhantomSwitchingEnv(TaskEnv):
    r"""``PhantomSwitching-v1``: learn Algorithm 2's switching choices.

    ## Description
    The controller is the paper's instantaneous multiple-model scheme (``mm_instant``,
    Algorithm 2; ``mm_instant_ofb`` selectable) with its own reset rule switched off: CAC runs
    throughout and the supervisor's regression (θ_LS, the excitation gate, the candidate
    search, ΔW) runs every control step as usual (``InstantaneousSupervisor`` in
    external-decision mode). Every ``decision_steps`` control steps (default k = 10, 50 ms) the
    agent decides whether to reset the adaptive controller's θ̂, and to which candidate. The
    candidates offered are the ``n_candidates`` (default K = 8) with the lowest ΔW at that
    instant, from the same candidate set Algorithm 2 searches (the paper's 11⁸ grid by
    default): the K Γ⁻¹-nearest to θ_LS, ``CandidateGrid.k_nearest``, the first being exactly
    Algorithm 2's choice. A reset happens at the decision step itself, before its torque, as
    Algorithm 2's would. The default plant is the randomized one (``randomize=True``);
    ``randomize=False`` gives the nominal plant. The batched form is :class:`SwitchingTask`
    (:func:`switching_vec_env`: as SB3 VecEnv).

    Both baselines are in the action space: "keep" at every decision is CAC
    (``make_policy("cac")``, same torques); with k = 1, "reset to candidate 1 whenever its
    ΔW < 0, else keep" is Algorithm 2 (``mm_instant``), same torques and switches.

    ## Action Space
    The action space is ``Discrete(K + 1)``. ``0``: keep θ̂ (CAC adapts on). ``j ≥ 1``: reset
    θ̂ to the j-th of the offered candidates (by increasing ΔW). While θ_LS is not available
    (excitation gate closed) every action acts as keep; the supervisor's dwell time also
    applies (3 ms with ``mm_instant``, below one step; 5 ms, one step, with
    ``mm_instant_ofb``). An action outside [0, K] raises ``ValueError``.

    ## Observation Space
    The observation space is a ``Box(-100, 100, (27 + K,), float32)``: what the controller has
    (no plant truth), each entry scaled to order one and clipped to ±100:

    | Num | Observation | Scale |
    |---|---|---|
    | 0–2 | tracking error of the controller's estimate q̂ − q_des | / 0.02 rad |
    | 3–5 | velocity error of its estimate dq̂ − dq_des | / 0.1 rad/s |
    | 6–8 | velocity estimate dq̂ | / 1 rad/s |
    | 9–16 | θ̂ of the CAC law | / ``presets.THETA_BOUND`` |
    | 17–24 | θ_LS (0 while unavailable) | / ``presets.THETA_BOUND`` |
    | 25 | θ_LS available (gate open) | 1 or 0 |
    | 26 | W_0 = ½‖θ̂ − θ_LS‖²_{Γ⁻¹} [J], the parameter term of keeping (its ΔW is 0) | symlog |
    | 27 … 26 + K | ΔW_j [J] of the offered candidates, increasing (0 while unavailable) | symlog |

    symlog(x) = sign(x)·log10(1 + |x| / 1e-5 J): monotone, 0 at 0; 1e-5 J → 0.30,
    1e-3 J → 2.0, 1 J → 5.0 (the grid's half cell is 2.3e-3 J). The layout is versioned
    (:data:`OBS_LAYOUT`, ``"switching-v1"``).

    ## Rewards
    The tracking env's reward (``PhantomTrackingEnv``'s Rewards: the capped error term, the
    torque term and the terminal cost of a divergence) summed over the control steps of the
    decision. ``info`` holds the tracking env's keys of the decision's last step, and
    ``requested_reset`` (the action asked for a reset and θ_LS was available),
    ``switch_count``, ``theta_ls_available``, ``candidate_index`` (K,) and ``delta_w`` (K,)
    [J] — the last three of the returned observation (−1 and +inf while θ_LS is unavailable).

    ## Starting State
    The tracking env's (at rest on the reference, the plant drawn per episode by default), with
    the controller restarted as at the start of any episode (``episode_start``): the first
    observation is the decision state at the first measurement. ``reset(options=...)`` takes
    the tracking env's options.

    ## Episode End
    As ``PhantomTracking-v1``: terminated on divergence, truncated after ``duration`` (default
    24 s: 480 decisions of 50 ms) or ``max_episode_steps`` control steps.
    ``env.spec.max_episode_steps`` counts decisions. An episode that ends inside a decision
    ends there (its last decision is shorter); with SB3's autoreset the next one starts at the
    next decision.

    ## Arguments
    ```python
    import gymnasium as gym
    import phantom_mmac.train
    env = gym.make("PhantomSwitching-v1", decision_steps=1, n_candidates=4)
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `render_mode` | **str or None** | `None` | `"rgb_array"`: the arm, as the tracking env |
    | `controller` | **str** | `"mm_instant"` | or `"mm_instant_ofb"` (Theorem 3) |
    | `controller_overrides` | **Mapping or None** | `None` | its `make_policy` overrides |
    | `decision_steps` | **int** | `10` | k, control steps per decision, ≥ 1 |
    | `n_candidates` | **int** | `8` | K, candidates offered, 1 … the set's size |
    | `randomize` | **bool, PlantRandomization or dict** | `True` | as the tracking env's |
    | `**kwargs` | | | every other argument of `PhantomTracking-v1`, with its default |

    ## Version History
    * v1: the plant's portable math (``PhantomTracking-v1``'s Version History): every
      trajectory changes at the rounding level, the task does not.
    * v0: the task as described above (observation layout ``"switching-v1"``); within v0, without
      changing a number: ``info["dq"]`` (was ``qd``), ``render_mode="rgb_array"``,
      ``env.spec.max_episode_steps`` counts decisions (480 per 24 s episode),
      ``RuntimeError`` for stepping before ``reset()``, ``TypeError`` for an unknown keyword;
      and one change of the reward: the tracking error term is capped and a divergence pays
      the cap for every step left.
    """

    task_class = SwitchingTask


def switching_vec_env(num_envs: int, seed: int | None = None, **env_kwargs: Any) -> Any:
    """``PhantomSwitching-v1`` over ``num_envs`` plants as an SB3 VecEnv (seeded if ``seed``);
    the train package's :class:`~phantom_mmac.train.vec_env.TaskVecEnv` (imports SB3)."""
    from phantom_mmac.train.vec_env import TaskVecEnv

    venv = TaskVecEnv(SwitchingTask(num_envs, **env_kwargs))
    if seed is not None:
        venv.seed(seed)
    return venv
