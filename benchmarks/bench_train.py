"""Training throughput on PhantomResidual-v1: the batched VecEnv against DummyVecEnv, in one run.

For PPO and SAC with the shipped hyperparameters (configs/residual_<algo>.yaml) at 8 envs,
measures timesteps/s of ``model.learn`` over

* the batched ``TaskVecEnv`` (8 plants and the base controller stepped as one batch), and
* ``DummyVecEnv`` of 8 single ``gym.make("PhantomResidual-v1")`` envs (same wrappers),

and the time of env stepping alone for the same number of steps (zero residual), to estimate
the env's share of the training time. Targets: batched ≥ 2× faster than DummyVecEnv, and env
stepping < 20 % of the training time with the batched VecEnv. SAC starts learning at once
(``learning_starts`` 0) so the timing is the steady state. Only ratios measured in one run
mean anything (the machine is shared).

    python benchmarks/bench_train.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from records import write_record
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import phantom_mmac.train  # noqa: F401  (registers PhantomResidual-v1)
from phantom_mmac.train import config as cfg
from phantom_mmac.train.sb3_setup import algo_kwargs, make_vec_env, normalized
from phantom_mmac.train.tasks import RESIDUAL_TASK

N_ENVS = 8


def build_env(kind: str, config: dict) -> object:
    """The training env stack of a run (VecMonitor, VecNormalize if configured) over the
    batched task or over a DummyVecEnv of single envs."""
    if kind == "batched":
        venv = make_vec_env(RESIDUAL_TASK, N_ENVS, config["env"])
    else:
        env_kwargs = config["env"]
        venv = VecMonitor(
            DummyVecEnv([lambda: gym.make(RESIDUAL_TASK.env_id, **env_kwargs)] * N_ENVS)
        )
    return normalized(venv, config, training=True)


def env_seconds(kind: str, config: dict, timesteps: int) -> float:
    """Seconds to step the env stack ``timesteps`` (all envs) with a zero residual."""
    venv = build_env(kind, config)
    venv.seed(0)
    venv.reset()
    zeros = np.zeros((N_ENVS, 3), dtype=np.float32)
    for _ in range(20):  # warm-up (compiled kernels, caches)
        venv.step(zeros)
    start = time.perf_counter()
    for _ in range(timesteps // N_ENVS):
        venv.step(zeros)
    return time.perf_counter() - start


def train_seconds(algo: str, kind: str, config: dict, timesteps: int) -> float:
    """Seconds of ``model.learn(timesteps)`` with the shipped hyperparameters."""
    algo_class = cfg.algorithm_class(algo)
    venv = build_env(kind, config)
    policy, kwargs = algo_kwargs(config, 3)
    model = algo_class(policy, venv, seed=0, device="cpu", verbose=0, **kwargs)
    model.learn(2 * N_ENVS)  # warm-up outside the timing
    start = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    return time.perf_counter() - start


def shipped_config(algo: str) -> dict:
    config = cfg.resolve("residual", algo, overrides={"n_envs": N_ENVS})
    if algo in cfg.OFF_POLICY:
        config["algo"]["learning_starts"] = 0
    return config


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer timesteps (noisier)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    budget = {"ppo": 8192, "sac": 2048} if args.quick else {"ppo": 32768, "sac": 8192}

    print(f"PhantomResidual-v1, {N_ENVS} envs, shipped configs, torch threads 1")
    header = f"{'algo':<5}{'VecEnv':<10}{'train steps/s':>15}{'env steps/s':>14}{'env share':>11}"
    print(header)
    summary = []
    for algo, timesteps in budget.items():
        config = shipped_config(algo)
        train, env = {}, {}
        for kind in ("batched", "dummy"):
            train[kind] = train_seconds(algo, kind, config, timesteps)
            env[kind] = env_seconds(kind, config, timesteps)
            print(
                f"{algo:<5}{kind:<10}{timesteps / train[kind]:>15.0f}"
                f"{timesteps / env[kind]:>14.0f}{env[kind] / train[kind]:>10.0%}"
            )
        # What the algorithm itself costs bounds the gain any env can bring over DummyVecEnv.
        learning = max(train["batched"] - env["batched"], 1e-9)
        summary.append(
            (
                algo,
                train["dummy"] / train["batched"],
                env["batched"] / train["batched"],
                train["dummy"] / learning,
            )
        )
    print()
    figures: dict[str, object] = {}
    for algo, ratio, share, bound in summary:
        figures[algo] = {"batched_over_dummy": ratio, "env_share": share,
                         "zero_cost_env_bound": bound, "target_ratio": 2.0,
                         "target_env_share": 0.2}  # fmt: skip
        print(
            f"{algo}: batched / DummyVecEnv = {ratio:.2f}x (target >= 2x), env share with the "
            f"batched VecEnv {share:.0%} (target < 20%); a zero-cost env would give {bound:.2f}x"
        )
    print(f"record: {write_record('train', figures)}")


if __name__ == "__main__":
    main()
