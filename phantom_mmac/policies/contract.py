"""A policy's contract (docs/policy_contract.md), checked: :func:`check_policy`.

In the spirit of Gymnasium's ``check_env``: a few short episodes of a torque env are played
with the policy, and each rule of the contract is tested on them. The episodes are played once
in closed loop by the policy under test; every other check *replays* the recorded observations
to fresh copies of the policy, so a difference is the policy's own, never the plant's
amplification of a rounding error.

The checks, in order (the ``check`` attribute of the :class:`PolicyContractError` raised):

- ``predict``: the policy has ``predict`` and it returns ``(action, state)`` without raising;
- ``shape``: ``obs (n, 12)`` gives an action ``(n, 3)``, ``obs (12,)`` one ``(3,)``;
- ``finite``: every torque is finite;
- ``state``: the returned ``state`` is None (the evaluation runner feeds none back: a policy
  keeps its state inside, as SB3's non-recurrent models do);
- ``deterministic``: two fresh copies given the same observations give the same torques;
- ``episode_start``: after an episode, a restart with ``episode_start`` true gives the torques
  of a fresh copy on the new episode (no state kept across episodes); the first episode's
  torques are a fresh copy's too;
- ``batch``: env i of a batch gets the torques a single-env run of its observations gets.

The policy is given as an object (fresh copies by ``copy.deepcopy`` of it as it was before the
check) or as a zero-argument factory (fresh copies by calling it).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from phantom_mmac.envs.observation import OBS_DIM
from phantom_mmac.policies.base import N_JOINTS
from phantom_mmac.policies.presets import CONTROL_PERIOD

# every env of the batch its own plant, so that the batch check compares different episodes
DEFAULT_ENV_ID = "PhantomTrackingRandomized-v1"
# Batch and single-env torques may differ by a float32 network's blocked sums: a few ulps of
# float32 (eps 1.2e-7) of the torque scale (τ_max ≈ 0.4 N·m) where an output is near 0, so
# atol ≈ 2 · 1.2e-7 · 0.4; far below the encoder's resolution in torque terms (K_P · one count
# ≈ 1e-4 N·m). A stateful float64 controller that breaks a rule differs by far more.
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-7  # N·m


class PolicyContractError(ValueError):
    """A policy broke its contract: ``check`` names the rule (module docstring), the message
    what happened."""

    def __init__(self, check: str, message: str) -> None:
        super().__init__(f"{check}: {message}")
        self.check = check


def is_policy(obj: Any) -> bool:
    """Whether ``obj`` is a policy object (a callable ``predict``), not a factory: a class has
    ``predict`` too, as a function, and is a factory of its instances."""
    return not isinstance(obj, type) and callable(getattr(obj, "predict", None))


def _copier(policy: Any) -> Callable[[], Any]:
    """Fresh copies of ``policy`` (an object or a zero-argument factory), checked to have
    ``predict``."""
    if is_policy(policy):
        try:
            pristine = copy.deepcopy(policy)
        except Exception as err:
            raise PolicyContractError(
                "predict",
                f"cannot copy the policy ({type(err).__name__}: {err}); pass a zero-argument "
                "factory that builds it instead",
            ) from err

        def make() -> Any:
            return copy.deepcopy(pristine)

    elif callable(policy):
        make = policy
    else:
        raise PolicyContractError(
            "predict", f"expected a policy with predict() or a factory, got {type(policy).__name__}"
        )

    def fresh() -> Any:
        built = make()
        if not is_policy(built):
            raise PolicyContractError(
                "predict", f"the factory returned a {type(built).__name__}, which has no predict()"
            )
        return built

    return fresh


def _act(policy: Any, obs: np.ndarray, start: bool, where: str) -> np.ndarray:
    """The torques of one ``predict`` call on ``obs (n, 12)`` or ``(12,)``, checked for the
    shape, finiteness and state rules; ``where`` says which call it was, for the message."""
    n = obs.shape[0] if obs.ndim == 2 else 1
    try:
        out = policy.predict(obs, state=None, episode_start=np.full(n, start), deterministic=True)
    except Exception as err:
        raise PolicyContractError(
            "predict", f"predict raised {type(err).__name__} at {where}: {err}"
        ) from err
    if not (isinstance(out, tuple) and len(out) == 2):
        raise PolicyContractError(
            "predict", f"predict must return (action, state), got {type(out).__name__} at {where}"
        )
    action, state = out
    want = (n, N_JOINTS) if obs.ndim == 2 else (N_JOINTS,)
    try:
        action = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise PolicyContractError("shape", f"the action is not a real array at {where}") from err
    if action.shape != want:
        raise PolicyContractError(
            "shape", f"obs {obs.shape} gave an action of shape {action.shape}, expected {want}"
        )
    bad = ~np.isfinite(action.reshape(-1, N_JOINTS)).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise PolicyContractError(
            "finite",
            f"the torque of env {i} at {where} is not finite: {action.reshape(-1, 3)[i].tolist()}",
        )
    if state is not None:
        raise PolicyContractError(
            "state",
            f"predict returned a state ({type(state).__name__}) at {where}; the runner feeds "
            "none back, so a policy keeps its state inside (wrap a recurrent model)",
        )
    return action


def _play(policy: Any, env: Any, seeds: list[int], steps: int, label: str) -> tuple[Any, Any]:
    """One closed-loop episode of ``steps`` steps per env: observations and torques,
    ``(steps, n, 12)`` and ``(steps, n, 3)``."""
    obs, _ = env.reset(seed=seeds)
    observations, actions = [], []
    for k in range(steps):
        action = _act(policy, obs, k == 0, f"step {k} of {label}")
        observations.append(obs)
        actions.append(action)
        obs, *_ = env.step(action)
    return np.array(observations), np.array(actions)


def _replay(policy: Any, observations: np.ndarray, label: str) -> np.ndarray:
    """Torques of ``policy`` fed recorded ``observations (steps, …, 12)`` from an episode
    start."""
    return np.array(
        [_act(policy, o, k == 0, f"step {k} of {label}") for k, o in enumerate(observations)]
    )


def _same(check: str, got: np.ndarray, want: np.ndarray, what: str, rtol: float, atol: float):
    """PolicyContractError ``check`` unless the torques ``got`` and ``want`` (steps, n, 3)
    agree, naming the first step and env where they do not."""
    close = np.isclose(got, want, rtol=rtol, atol=atol).all(axis=-1)
    if close.all():
        return
    k, i = (int(v) for v in np.argwhere(~close)[0])
    gap = float(np.abs(got[k, i] - want[k, i]).max())
    raise PolicyContractError(
        check,
        f"{what}: env {i}'s torque at step {k} differs by {gap:.3g} N·m (rtol {rtol:g}, "
        f"atol {atol:g} N·m)",
    )


def check_policy(
    policy: Any,
    env_id: str = DEFAULT_ENV_ID,
    *,
    n_envs: int = 3,
    steps: int = 60,
    seed: int = 0,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    env_kwargs: Mapping[str, Any] | None = None,
) -> None:
    """Check that ``policy`` keeps the contract of docs/policy_contract.md; raises
    :class:`PolicyContractError` (a ValueError) naming the first rule it breaks. A policy
    object given is played on (its state changes); its copies are made before.

    Args:
        policy: an object with SB3's ``predict(obs, state, episode_start, deterministic)``
            (copied with ``copy.deepcopy``), or a zero-argument factory returning one.
        env_id: a torque env (observation ``(12,)``, action ``(3,)`` [N·m]) whose vector env
            plays the episodes; its envs must play distinct episodes (``ValueError``
            otherwise: the batch check would compare equal observations), as the default's
            randomized plants do.
        n_envs: envs per batch (≥ 2, so that the batch check compares something).
        steps: control steps per episode (``steps · 5 ms`` of simulated time).
        seed: episode 1 plays seeds ``seed … seed + n_envs − 1``, episode 2 the next ones.
        rtol: relative tolerance [–] of the comparisons of torques.
        atol: absolute tolerance [N·m] of the comparisons of torques.
        env_kwargs: constructor arguments of the env (``gym.make_vec``'s keywords).
    """
    if n_envs < 2 or steps < 2:
        raise ValueError(f"n_envs and steps must be >= 2, got {n_envs} and {steps}")
    fresh = _copier(policy)
    under_test = policy if is_policy(policy) else fresh()
    env = gym.make_vec(
        env_id,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        duration=steps * CONTROL_PERIOD,
        **dict(env_kwargs or {}),
    )
    if env.single_observation_space.shape != (OBS_DIM,):
        raise ValueError(f"{env_id}: observation {env.single_observation_space.shape} is not (12,)")
    try:
        first = list(range(seed, seed + n_envs))
        second = [s + n_envs for s in first]
        obs1, act1 = _play(under_test, env, first, steps, "episode 1")
        obs2, act2 = _play(under_test, env, second, steps, "episode 2 (after episode_start)")
    finally:
        env.close()
    if (obs1 == obs1[:, :1]).all():
        raise ValueError(
            f"the {n_envs} envs of {env_id} played identical episodes: the batch check needs "
            "distinct ones (a randomized env, or env_kwargs={'initial_state_noise': ...})"
        )
    _act(fresh(), obs1[0, 0], True, "a single observation (12,)")  # the unbatched shape
    copy_a = _replay(fresh(), obs1, "episode 1, fresh copy")
    copy_b = _replay(fresh(), obs1, "episode 1, another fresh copy")
    _same("deterministic", copy_b, copy_a, "two fresh copies on the same observations", rtol, atol)
    _same("episode_start", act1, copy_a, "episode 1 against a fresh copy", rtol, atol)
    _same(
        "episode_start",
        act2,
        _replay(fresh(), obs2, "episode 2, fresh copy"),
        "episode 2 (restarted by episode_start) against a fresh copy",
        rtol,
        atol,
    )
    alone = [_replay(fresh(), obs1[:, i], f"env {i} alone") for i in range(n_envs)]
    _same(
        "batch",
        act1,
        np.stack(alone, axis=1),
        f"a batch of {n_envs} against each env alone",
        rtol,
        atol,
    )
