"""Layout of the encoder-only observation of ``PhantomTracking-v0``.

``obs = [q_enc (3), q_d (3), qd_d (3), qdd_d (3)]``, float64, shape ``(..., 12)``:
measured (quantized) joint angles [rad], and the reference angle [rad], velocity [rad/s]
and acceleration [rad/s²]. No measured velocity: a policy must estimate it.
"""

from __future__ import annotations

import numpy as np

OBS_DIM = 12
Q_ENC = slice(0, 3)
Q_D = slice(3, 6)
QD_D = slice(6, 9)
QDD_D = slice(9, 12)


def split_observation(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split ``obs (..., 12)`` into ``(q_enc, q_d, qd_d, qdd_d)``, each ``(..., 3)`` (views)."""
    return obs[..., Q_ENC], obs[..., Q_D], obs[..., QD_D], obs[..., QDD_D]


def make_observation(
    q_enc: np.ndarray, q_d: np.ndarray, qd_d: np.ndarray, qdd_d: np.ndarray
) -> np.ndarray:
    """Stack the four ``(..., 3)`` parts into one ``(..., 12)`` float64 observation."""
    return np.concatenate([q_enc, q_d, qd_d, qdd_d], axis=-1).astype(np.float64, copy=False)
