"""The plant and everything the robot "is": dynamics, reference, the Gymnasium envs."""

from phantom_mmac.envs.dynamics import NOMINAL_THETA, THETA_NAMES, PhantomParameters
from phantom_mmac.envs.episode import PlantRandomization
from phantom_mmac.envs.tracking import PhantomTrackingEnv
from phantom_mmac.envs.vector import PhantomTrackingVectorEnv

__all__ = [
    "NOMINAL_THETA",
    "THETA_NAMES",
    "PhantomParameters",
    "PhantomTrackingEnv",
    "PhantomTrackingVectorEnv",
    "PlantRandomization",
]
