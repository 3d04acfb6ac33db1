"""Plug-in policies for the tests of evaluate.compare and evaluate.policy_sources: an
importable module (``byo_plugins:NAME``), as a user's package would be."""

from __future__ import annotations

import numpy as np

from phantom_mmac.envs.observation import Q_DES, Q_ENC
from phantom_mmac.evaluate.policy_sources import CHECK_STEPS

# the control step of an episode from which the failing plug-ins fail: past the episodes of
# the contract check every plug-in passes first, so that they fail mid-run, as a plug-in that
# keeps the contract on short episodes can
FAIL_STEP = CHECK_STEPS + 5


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
    """Raises from step ``FAIL_STEP`` of an episode on (counted from its episode_start)."""

    stateful = True

    def __init__(self) -> None:
        super().__init__()
        self.steps = 0

    def _count(self, episode_start) -> int:
        if episode_start is not None and np.any(episode_start):
            self.steps = 0
        self.steps += 1
        return self.steps

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self._count(episode_start) > FAIL_STEP:
            raise RuntimeError("the plug-in broke\nsecond line")
        return super().predict(obs, state)


class NaNForEnv1(FailsAtStep):
    """A NaN torque for env 1 of the batch from step ``FAIL_STEP`` of an episode on."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        tau, state = Spring.predict(self, obs, state)
        if self._count(episode_start) > FAIL_STEP:
            tau = np.array(tau, dtype=float)
            tau[1, 0] = np.nan
        return tau, state


class KeepsState(Spring):
    """An integral term that an episode_start does not clear: breaks the contract's
    episode_start rule (its second episode starts with the first one's integral)."""

    stateful = True

    def __init__(self) -> None:
        super().__init__()
        self.integral = 0.0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        tau, state = super().predict(obs, state)
        self.integral = self.integral + 0.1 * tau
        return tau + self.integral, state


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
