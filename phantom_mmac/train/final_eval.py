"""The final evaluation of a run (``final_eval.json``): the final, best and baseline agents,
one episode each on further held-out seeds, with the RMS of the true tracking error."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from phantom_mmac.train.metadata import PolicyPredictor, normalize_observation
from phantom_mmac.train.sb3_setup import make_vec_env
from phantom_mmac.train.tasks import TaskSpec

if TYPE_CHECKING:  # torch and SB3 load only when training starts
    from stable_baselines3.common.base_class import BaseAlgorithm


def evaluate(predict: Callable[[np.ndarray], np.ndarray], venv: Any, seed: int) -> dict[str, Any]:
    """One episode per env of ``venv`` (seeded ``seed + j``) under ``predict(obs) -> actions``:
    returns, lengths and the RMS of the true tracking error per joint [rad]."""
    n = venv.num_envs
    venv.seed(seed)
    obs = venv.reset()
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=np.int64)
    squared = np.zeros((n, 3))
    running = np.ones(n, dtype=bool)
    while running.any():
        obs, rewards, dones, infos = venv.step(predict(obs))
        for i in np.flatnonzero(running):
            returns[i] += rewards[i]
            lengths[i] += 1
            error = infos[i].get("tracking_error")
            if error is not None:
                squared[i] += np.square(error)
        running &= ~dones
    rms = np.sqrt(squared / lengths[:, None])
    return {
        "mean_reward": float(returns.mean()),
        "std_reward": float(returns.std()),
        "episode_rewards": returns.tolist(),
        "episode_lengths": lengths.tolist(),
        "tracking_rms_rad": rms.mean(axis=0).tolist(),
    }


def final_evaluation(
    spec: TaskSpec,
    algo: str,
    algo_class: type[BaseAlgorithm],
    config: Mapping[str, Any],
    model: BaseAlgorithm,
    meta: Mapping[str, Any],
    best: Path,
) -> dict[str, Any]:
    """``final_eval.json``'s content: ``model`` (metadata ``meta``), the best model at ``best``
    if the run saved one, and the task's baseline, on ``config["final_eval"]["n_episodes"]``
    plants seeded from ``config["final_eval"]["seed"]``."""
    fe = config["final_eval"]
    result: dict[str, Any] = {
        "task": spec.name,
        "algo": algo,
        "num_timesteps": int(model.num_timesteps),
        "seeds": [fe["seed"] + j for j in range(fe["n_episodes"])],
        "agents": {},
    }
    if fe["n_episodes"] == 0:
        return result
    venv = make_vec_env(spec, fe["n_episodes"], config["env"])
    agents: dict[str, Callable] = {"final": _model_predict(model, meta)}
    if best.is_file():
        best_meta = json.loads(best.with_suffix(".json").read_text())
        best_model = algo_class.load(best, device=config["device"])
        agents["best"] = _model_predict(best_model, best_meta)
    if spec.baseline_action is not None:
        n = fe["n_episodes"]
        agents["baseline"] = lambda obs: spec.baseline_action(n)
        result["baseline"] = spec.baseline_name
    for name, predict in agents.items():
        result["agents"][name] = evaluate(predict, venv, fe["seed"])
    return result


def _model_predict(
    model: PolicyPredictor, metadata: Mapping[str, Any]
) -> Callable[[np.ndarray], np.ndarray]:
    normalization = metadata.get("obs_normalization")

    def predict(obs: np.ndarray) -> np.ndarray:
        return model.predict(normalize_observation(obs, normalization), deterministic=True)[0]

    return predict
