"""Plug-in policies for the tests of evaluate.compare and evaluate.policy_sources: an
importable module (``byo_plugins:NAME``), as a user's package would be."""

from __future__ import annotations

import numpy as np

from phantom_mmac.envs.observation import Q_DES, Q_ENC


class Spring:
    """A stateless P controller on the encoder angle."""

    stateful = False

    def __init__(self, gain: float = 0.5) -> None:
        self.gain = gain

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        return -self.gain * (obs[..., Q_ENC] - obs[..., Q_DES]), state


def stiff_spring() -> Spring:
    """A factory: a stiffer spring."""
    return Spring(2.0)


class FailsAtStep(Spring):
    """Raises from its 6th call on (step 5 of the first batch)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        if self.calls > 5:
            raise RuntimeError("the plug-in broke\nsecond line")
        return super().predict(obs, state)


class NaNForEnv1(FailsAtStep):
    """A NaN torque for env 1 of the batch from step 5 on."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        tau, state = Spring.predict(self, obs, state)
        if self.calls > 5:
            tau = tau.copy()
            tau[1, 0] = np.nan
        return tau, state


def raising_factory():
    raise OSError("no such device")


def no_predict():
    return object()


SPRING = Spring()  # a policy object at module level: ``byo_plugins:SPRING``


def untrained_sb3_zips(folder) -> dict[str, str]:
    """Untrained PPO models saved in ``folder``: ``torque`` on the torque env's spaces,
    ``pendulum`` on Pendulum-v1's (other spaces); name -> path of the zip."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    paths = {}
    for name, env_id in (("torque", "PhantomTracking-v1"), ("pendulum", "Pendulum-v1")):
        model = PPO("MlpPolicy", gym.make(env_id), n_steps=64, batch_size=64, seed=0, device="cpu")
        model.save(folder / f"{name}.zip")
        paths[name] = str(folder / f"{name}.zip")
    return paths
