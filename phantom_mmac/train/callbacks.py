"""Training callbacks: checkpoints at rollout boundaries, evaluation on held-out seeds keeping
the best model, a tqdm progress bar."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv


class CheckpointEvery(BaseCallback):
    """Calls ``save(model)`` at the first rollout start at or after each multiple of ``freq``
    timesteps.

    A rollout start is the one moment where the algorithm's state is complete and consistent:
    the previous update is done, every collected transition is stored, ``_last_obs`` matches
    the env. (SB3's own ``CheckpointCallback`` saves inside ``on_step``, before the step's
    transition is stored, so a run resumed from it would not continue the same way.)
    """

    def __init__(self, freq: int, save: Callable[[BaseAlgorithm], None]) -> None:
        super().__init__()
        self.freq = freq
        self.save = save
        self._next: int | None = None

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.freq + 1) * self.freq

    def _on_rollout_start(self) -> None:
        steps = self.model.num_timesteps
        if steps >= self._next:
            self.save(self.model)
            self._next = (steps // self.freq + 1) * self.freq

    def _on_step(self) -> bool:
        return True


class HeldOutEval(EvalCallback):
    """SB3's ``EvalCallback`` on fixed held-out seeds: before every evaluation the eval env is
    re-seeded with ``seed`` (env j gets ``seed + j``), so every evaluation plays the same
    episodes and the best model is chosen on equal terms. ``eval_freq`` is in callback calls
    (vector steps). :meth:`state` / :meth:`restore` carry its bookkeeping across a resume."""

    def __init__(self, eval_env: VecEnv, seed: int, **kwargs: Any) -> None:
        super().__init__(eval_env, **kwargs)
        self.seed = seed
        self.evaluations_tracking_rms: list[list[float]] = []  # per evaluation, per joint [rad]
        self._squared = np.zeros(3)
        self._samples = 0

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self.eval_env.seed(self.seed)
            self._squared[:] = 0.0
            self._samples = 0
        keep_going = super()._on_step()
        if evaluating and self._samples:
            rms = np.sqrt(self._squared / self._samples)
            self.evaluations_tracking_rms.append(rms.tolist())
            if self.log_path is not None:
                np.savez(
                    self.log_path.removesuffix(".npz") + "_tracking_rms.npz",
                    timesteps=np.asarray(self.evaluations_timesteps),
                    tracking_rms=np.asarray(self.evaluations_tracking_rms),
                )
        return keep_going

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        # evaluate_policy calls this once per env and step while that env's episodes count:
        # the true tracking error of those steps gives the learning curve's RMS error
        super()._log_success_callback(locals_, globals_)
        error = locals_["info"].get("tracking_error")
        if error is not None:
            self._squared += np.square(error)
            self._samples += 1

    def state(self) -> dict[str, Any]:
        return {
            "best_mean_reward": self.best_mean_reward,
            "last_mean_reward": self.last_mean_reward,
            "evaluations_results": self.evaluations_results,
            "evaluations_timesteps": self.evaluations_timesteps,
            "evaluations_length": self.evaluations_length,
            "evaluations_tracking_rms": self.evaluations_tracking_rms,
        }

    def restore(self, state: dict[str, Any], num_timesteps: int, n_envs: int) -> None:
        # on_step runs once per vector step, so the call count follows from the timesteps;
        # restoring it keeps the evaluations at the same timesteps as an uninterrupted run.
        self.n_calls = num_timesteps // n_envs
        for key, value in state.items():
            setattr(self, key, value)


class OnNewBest(BaseCallback):
    """Run by :class:`HeldOutEval` on a new best mean reward: ``save(model, mean_reward)``."""

    def __init__(self, save: Callable[[BaseAlgorithm, float], None]) -> None:
        super().__init__()
        self.save = save

    def _on_step(self) -> bool:
        self.save(self.model, float(self.parent.best_mean_reward))
        return True


class ProgressBar(BaseCallback):
    """A tqdm bar over the run's total timesteps (SB3's own needs ``rich``, not a dependency)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self._bar = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self._bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", smoothing=0.1)

    def _on_step(self) -> bool:
        step = self.training_env.num_envs
        if self._bar.n + step > self._bar.total:  # algorithms finish their last rollout
            self._bar.total = self._bar.n + step
        self._bar.update(step)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


def rng_state(model: BaseAlgorithm) -> dict[str, Any]:
    """Every random state training draws from: Python, NumPy and torch global generators and
    the model's action space (random warm-up actions)."""
    import random

    import torch

    # SB3 draws from NumPy's legacy global generator (replay sampling, action noise).
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002
        "torch": torch.get_rng_state(),
        "action_space": model.action_space.np_random.bit_generator.state,
    }


def set_rng_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` recorded."""
    import random

    import torch

    random.setstate(state["python"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    torch.set_rng_state(state["torch"])
    model.action_space.np_random.bit_generator.state = state["action_space"]
