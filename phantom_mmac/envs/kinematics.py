"""Joint limits and forward kinematics of the PHANToM 1.5 (docs/model.md §2 and §6.3).

World frame: y up, z from the base toward the user, x lateral; q = 0 has the upper arm
horizontal and the forearm vertical, with the tip at the origin.
"""

from __future__ import annotations

import numpy as np

# Software joint limits of the MAHI lab model (S1b) [rad]: q1 ±90°, q2 [−124°, 119°],
# q3 [−29°, 214°]; the parallelogram allows q2 − q3 ≤ 65° and q3 − q2 ≤ 55°.
JOINT_LOWER = np.deg2rad([-90.0, -124.0, -29.0])
JOINT_UPPER = np.deg2rad([90.0, 119.0, 214.0])
COUPLING_MAX_Q2_MINUS_Q3 = np.deg2rad(65.0)
COUPLING_MAX_Q3_MINUS_Q2 = np.deg2rad(55.0)


def joint_limit_excess(q: np.ndarray) -> np.ndarray:
    """How far [rad] ``q (..., 3)`` lies outside the joint and coupling limits, ``(...)``."""
    q = np.asarray(q, dtype=np.float64)
    single = np.maximum(JOINT_LOWER - q, 0.0) + np.maximum(q - JOINT_UPPER, 0.0)
    d = q[..., 1] - q[..., 2]
    coupling = np.maximum(d - COUPLING_MAX_Q2_MINUS_Q3, 0.0) + np.maximum(
        -d - COUPLING_MAX_Q3_MINUS_Q2, 0.0
    )
    return np.max(single, axis=-1) + coupling


def link_points(q: np.ndarray, l1: float = 0.215, l2: float = 0.170) -> np.ndarray:
    """Shoulder, elbow and tip positions [m] of the arm, shape ``(..., 3 points, 3 xyz)``.

    Tip: x = s1(l1 c2 + l2 s3), y = l2 − l2 c3 + l1 s2, z = −l1 + c1(l1 c2 + l2 s3)."""
    q = np.asarray(q, dtype=np.float64)
    s1, c1 = np.sin(q[..., 0]), np.cos(q[..., 0])
    s2, c2 = np.sin(q[..., 1]), np.cos(q[..., 1])
    s3, c3 = np.sin(q[..., 2]), np.cos(q[..., 2])
    shoulder = np.stack(np.broadcast_arrays(0.0, l2, -l1), axis=-1) * np.ones_like(s1)[..., None]
    elbow = np.stack([s1 * l1 * c2, l2 + l1 * s2, -l1 + c1 * l1 * c2], axis=-1)
    reach = l1 * c2 + l2 * s3
    tip = np.stack([s1 * reach, l2 - l2 * c3 + l1 * s2, -l1 + c1 * reach], axis=-1)
    return np.stack([shoulder, elbow, tip], axis=-2)


def tip_position(q: np.ndarray, l1: float = 0.215, l2: float = 0.170) -> np.ndarray:
    """Tip position [m], shape ``(..., 3)``."""
    return link_points(q, l1, l2)[..., 2, :]
