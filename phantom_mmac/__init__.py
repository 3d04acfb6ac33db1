"""phantom_mmac: an open testbed for adaptive and learning control of the PHANToM Premium 1.5A.

Importing the package registers the Gymnasium ids ``PhantomTracking-v1`` and
``PhantomTrackingRandomized-v1``.
"""

from gymnasium.envs.registration import register, registry

from phantom_mmac.envs import (
    NOMINAL_THETA,
    THETA_NAMES,
    PhantomParameters,
    PhantomTrackingEnv,
    PhantomTrackingVectorEnv,
    PlantRandomization,
)

__version__ = "0.1.0"

_ENV_IDS = {
    "PhantomTracking-v1": {},
    "PhantomTrackingRandomized-v1": {"randomize": True},
}
for _env_id, _kwargs in _ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="phantom_mmac.envs.tracking:PhantomTrackingEnv",
            vector_entry_point="phantom_mmac.envs.vector:PhantomTrackingVectorEnv",
            # No TimeLimit: the env truncates at its `duration` (default 24 s = 4800 steps) and
            # reports that length as env.spec.max_episode_steps, for every duration.
            kwargs=_kwargs,
        )

# The RL tasks' ids (PhantomResidual-v1, ...): registration imports neither torch nor SB3.
from phantom_mmac.train import register_envs  # noqa: E402

register_envs()

__all__ = [
    "NOMINAL_THETA",
    "THETA_NAMES",
    "PhantomParameters",
    "PhantomTrackingEnv",
    "PhantomTrackingVectorEnv",
    "PlantRandomization",
    "__version__",
]
