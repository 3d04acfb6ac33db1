"""A PlantBatch started from given states, for the tests of the plant step."""

from __future__ import annotations

import numpy as np

from phantom_mmac.envs.plant import PlantBatch, PlantConfig


def plant_at(q, dq, theta, viscous, coulomb, config: PlantConfig | None = None) -> PlantBatch:
    """n plants at ``q, dq (n, 3)`` [rad, rad/s] with ``theta (n, 8)`` and friction ``(n, 3)``:
    no disturbance, delay, encoder noise or schedule."""
    n = q.shape[0]
    plant = PlantBatch(n, config or PlantConfig())
    plant.load(
        np.arange(n), theta=theta, q0=q, dq0=dq, viscous=viscous, coulomb=coulomb,
        disturbance=np.zeros((n, 3)), delay=np.zeros(n, dtype=np.int64),
        noise_counts=np.zeros(n), noise_rngs=[None] * n, schedule_t=np.zeros((n, 0)),
        schedule_theta=np.zeros((n, 0, 8)), schedule_viscous=np.zeros((n, 0, 3)),
        schedule_coulomb=np.zeros((n, 0, 3)),
    )  # fmt: skip
    return plant
