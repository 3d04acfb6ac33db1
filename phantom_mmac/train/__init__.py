"""Reinforcement learning on the PHANToM: the residual-torque task, an SB3 VecEnv over the
batched tasks, the ``train`` command (see docs/training.md).

Importing this package registers the Gymnasium ids of :data:`ENV_IDS` and imports nothing
else: the env modules load on ``gym.make``, torch and Stable-Baselines3 only with
:mod:`phantom_mmac.train.vec_env`, the runner and the CLI (the ``rl`` extra).
"""

from gymnasium.envs.registration import register, registry

RESIDUAL_ENV_ID = "PhantomResidual-v1"
ENV_IDS = {
    RESIDUAL_ENV_ID: "phantom_mmac.train.residual:PhantomResidualEnv",
    "PhantomSwitching-v1": "phantom_mmac.train.switching:PhantomSwitchingEnv",
}


def register_envs() -> None:
    """Register the Gymnasium ids of the RL tasks (idempotent, cheap, torch-free)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)


register_envs()

__all__ = ["ENV_IDS", "RESIDUAL_ENV_ID", "register_envs"]
