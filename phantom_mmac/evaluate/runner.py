"""Play one run of a scenario on all its seeds at once: native vector env + batched policy.

Each episode is played once to its end; an env that diverges is not reset (its later samples
are marked invalid), and a policy that outputs a non-finite torque for an env is treated as a
divergence of that env ("controller_non_finite"), so one bad episode never stops the others.
A plug-in policy (a run with a ``factory``) that raises, or returns no ``(n, 3)`` torques,
ends that run's episodes at that step with the reason ``policy_error: <exception>``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac.evaluate.metrics import episode_metrics
from phantom_mmac.evaluate.scenarios import PolicyRun, Scenario
from phantom_mmac.policies.registry import make_policy

# episodes per batch: bounds the trace memory (≈1.3 MB per 24 s episode, 665 MB a batch). Larger
# batches share each step's Python and NumPy cost among more envs: one worker on one core played
# 512 plants × 3 policies 1.37× faster at 512 than at 128; no result depends on it
# (tests/test_evaluate_runner.py). Workers run their kernels on one thread each
# (orchestrate.run_task_on_one_thread): batches of 256 envs and more take the parallel kernels
MAX_BATCH = 512


@dataclasses.dataclass
class RunResult:
    scenario: str
    label: str
    seeds: list[int]
    metrics: dict[str, np.ndarray]  # per episode, see metrics.METRICS
    traces: dict[str, np.ndarray]  # the first ``keep_traces`` episodes (float32)
    termination_reasons: list[str]
    wall_time: float


POLICY_ERROR = "policy_error"  # the termination reason of a plug-in that failed, its prefix


def build_policy(run: PolicyRun, dt: float) -> Any:
    """The policy of a run: its factory's, a fixed controller by name, or a learned agent
    from its path."""
    if run.factory is not None:
        policy = run.factory()
    elif run.model_path is not None:
        from phantom_mmac.train.agents import load_learned_policy

        policy = load_learned_policy(run.policy, run.model_path)
    else:
        policy = make_policy(run.policy, dt=dt, **dict(run.overrides))
    if run.factory is None or hasattr(policy, "check_finite"):  # a plug-in's own object else
        policy.check_finite = False  # play() marks a non-finite torque as that env's divergence
    return policy


def policy_error(err: BaseException) -> str:
    """The termination reason of a plug-in policy that raised ``err``: one line."""
    lines = str(err).strip().splitlines()
    return f"{POLICY_ERROR}: {type(err).__name__}" + (f": {lines[0][:200]}" if lines else "")


def _guarded(plugin: bool, fn: Callable[..., Any], *args: Any) -> tuple[Any, str | None]:
    """``(fn(*args), None)``; for a plug-in's run an exception is ``(None, reason)`` instead,
    so that it ends that run's episodes and not the evaluation."""
    if not plugin:
        return fn(*args), None
    try:
        return fn(*args), None
    except Exception as err:
        return None, policy_error(err)


def actions(policy: Any, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
    """The policy's torques for ``obs (n, 12)``, as a fresh float64 ``(n, 3)`` array."""
    action, _ = policy.predict(obs, episode_start=episode_start, deterministic=True)
    return np.array(action, dtype=np.float64, copy=True).reshape(len(obs), 3)


def diagnostics_reader(policy: Any) -> Callable[[], dict[str, np.ndarray]]:
    """What :func:`play` calls after each step for the policy's per-env internals: a
    Policy's ``recorded_diagnostics`` (its own arrays, copied into the traces at once), another
    object's ``diagnostics``, or ``dict`` for one without."""
    for name in ("recorded_diagnostics", "diagnostics"):
        method = getattr(policy, name, None)
        if method is not None:
            return method
    return dict


def adaptation_gain(policy: Any) -> np.ndarray:
    """Γ ``(8, 8)`` (SI) of the policy's adaptive law, or of the controller a learned agent
    acts through; NaN where there is none (PD, computed torque)."""
    law = getattr(policy, "law", None) or getattr(getattr(policy, "controller", None), "law", None)
    gain = getattr(law, "gamma", None)
    return np.array(gain.matrix) if gain is not None else np.full((8, 8), np.nan)


def play(
    scenario: Scenario, run: PolicyRun, seeds: list[int]
) -> tuple[dict[str, np.ndarray], list[str]]:
    """Play the episodes of ``seeds``; returns full traces (see metrics.py) and, per episode,
    the termination reason ("" when it ran to the end)."""
    n = len(seeds)
    env = gym.make_vec(
        scenario.env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        # one episode per env: an env that ends is not restarted, so its last info stays
        autoreset_mode="next_step",
        duration=scenario.duration,
        **dict(scenario.env_kwargs),
    )
    options = {**dict(scenario.reset_options), **dict(run.env_options)}
    obs, info = env.reset(seed=seeds, options=options or None)
    # a plug-in that raises (or returns no (n, 3) torques) ends its episodes where it does:
    # the reason is recorded and the samples before it are kept
    plugin = run.factory is not None
    policy, failure = _guarded(plugin, build_policy, run, env.dt)
    n_steps = int(env.core.max_steps)
    tr = {
        "t": np.arange(1, n_steps + 1) * env.dt,
        "error": np.zeros((n, n_steps, 3)),
        "q": np.zeros((n, n_steps, 3)),
        "q_start": np.array(info["q"], dtype=float),
        "q_des": np.zeros((n, n_steps, 3)),
        "tau": np.zeros((n, n_steps, 3)),
        "theta": np.zeros((n, n_steps, 8)),
        "theta_hat": np.full((n, n_steps, 8), np.nan),
        "active_candidate": np.full((n, n_steps), -1, dtype=np.int64),
        "switch_count": np.zeros((n, n_steps), dtype=np.int64),
        "theta_ls_since": np.full(n, np.nan),
        "valid": np.zeros((n, n_steps), dtype=bool),
        "diverged": np.zeros(n, dtype=bool),
        "tau_max": env.single_action_space.high.copy(),
        "gamma": adaptation_gain(policy),
    }
    alive = np.ones(n, dtype=bool)
    reasons = [""] * n
    read_diagnostics = diagnostics_reader(policy)
    valid, error, q, q_des, tau, theta = (
        tr[k] for k in ("valid", "error", "q", "q_des", "tau", "theta")
    )
    theta_hat, active, switches, since = (
        tr[k] for k in ("theta_hat", "active_candidate", "switch_count", "theta_ls_since")
    )
    episode_start, later = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    for k in range(0 if failure else n_steps):
        action, failure = _guarded(plugin, actions, policy, obs, episode_start)
        if failure:
            break
        episode_start = later
        ended = False  # whether an env ended at this step
        finite = np.isfinite(action)
        if not finite.all():  # rare: the common step pays one check
            bad = alive & ~finite.all(axis=1)
            for i in np.flatnonzero(bad):
                reasons[i] = "controller_non_finite"
                tr["diverged"][i] = True
            alive &= ~bad
            action[~finite] = 0.0
            ended = True
        obs, _, terminated, _, info = env.step(action)
        valid[:, k] = alive
        error[:, k] = info["tracking_error"]
        q[:, k] = info["q"]
        q_des[:, k] = obs[:, 3:6]
        tau[:, k] = info["tau"]
        theta[:, k] = info["theta"]
        diag, failure = _guarded(plugin, read_diagnostics)
        if failure:
            break
        if "theta_hat" in diag:
            theta_hat[:, k] = diag["theta_hat"]
        if "active_candidate" in diag:
            active[:, k] = diag["active_candidate"]
        if "switch_count" in diag:
            switches[:, k] = diag["switch_count"]
        if "theta_ls_since" in diag:
            np.copyto(since, diag["theta_ls_since"], where=alive)
        if terminated.any():
            for i in np.flatnonzero(alive & terminated):
                reasons[i] = str(info["termination_reason"][i])
                tr["diverged"][i] = True
            alive &= ~terminated
            ended = True
        if ended and not alive.any():
            break
    env.close()
    if failure is not None:
        for i in np.flatnonzero(alive):
            reasons[i] = failure
            tr["diverged"][i] = True
    return tr, reasons


def run_scenario_run(
    scenario: Scenario, run: PolicyRun, seeds: list[int], keep_traces: int | None = None
) -> RunResult:
    """Play ``run`` on ``seeds`` (in batches of at most MAX_BATCH) and compute its metrics."""
    keep = scenario.keep_traces if keep_traces is None else keep_traces
    start = time.perf_counter()
    metrics: dict[str, list[np.ndarray]] = {}
    kept: dict[str, np.ndarray] = {}
    reasons: list[str] = []
    for b in range(0, len(seeds), MAX_BATCH):
        batch = seeds[b : b + MAX_BATCH]
        tr, why = play(scenario, run, batch)
        for name, values in episode_metrics(tr, scenario.period, scenario.event_time).items():
            metrics.setdefault(name, []).append(values)
        reasons += why
        if b == 0 and keep > 0:
            kept = {
                k: (v[:keep].astype(np.float32) if v.ndim > 1 and v.dtype == float else v[:keep])
                if k not in ("t", "tau_max", "gamma")
                else v
                for k, v in tr.items()
            }
    return RunResult(
        scenario=scenario.name,
        label=run.label,
        seeds=list(seeds),
        metrics={k: np.concatenate(v, axis=0) for k, v in metrics.items()},
        traces=kept,
        termination_reasons=reasons,
        wall_time=time.perf_counter() - start,
    )
