"""Layout of the encoder-only observation of ``PhantomTracking-v1``.

``obs = [q_enc (3), q_des (3), dq_des (3), ddq_des (3)]``, float64, shape ``(..., 12)``:
measured (quantized) joint angles [rad], and the reference angle [rad], velocity [rad/s]
and acceleration [rad/s²]. No measured velocity: a policy must estimate it.
"""

from __future__ import annotations

import numpy as np

OBS_DIM = 12
Q_ENC = slice(0, 3)
Q_DES = slice(3, 6)
DQ_DES = slice(6, 9)
DDQ_DES = slice(9, 12)


def split_observation(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split ``obs (..., 12)`` into ``(q_enc, q_des, dq_des, ddq_des)``, each ``(..., 3)``
    (views)."""
    return obs[..., Q_ENC], obs[..., Q_DES], obs[..., DQ_DES], obs[..., DDQ_DES]


def make_observation(
    q_enc: np.ndarray, q_des: np.ndarray, dq_des: np.ndarray, ddq_des: np.ndarray
) -> np.ndarray:
    """Stack the four ``(..., 3)`` parts into one ``(..., 12)`` float64 observation."""
    return np.concatenate([q_enc, q_des, dq_des, ddq_des], axis=-1).astype(np.float64, copy=False)
