"""Algorithm 2's regression: integrals ξ, β, the excitation gate and θ_LS, for lanes of envs.

Per env and step (the rows Y_data, τ_data are described in :mod:`.switching`)::

    ξ ← e^{−f dt} ξ + dt Y_dataᵀ Y_data,   β ← e^{−f dt} β + dt Y_dataᵀ τ_data   (where valid)
    ξ_s = B ξ B,   μ = max(threshold · trace ξ_s, floor)
    gate: λ_min(ξ_s) > μ   ⟺   ξ_s − μI has a Cholesky factor
    θ_LS = B ξ_s⁻¹ B β by the Cholesky factor of ξ_s (NaN where the gate fails)

The two factorizations dominate Algorithm 2's step, and within one env each is a chain of
dependent square roots and divisions. So envs are processed in lanes of :data:`LANES`: a block
of envs is laid out lane-major (entry k of lane b at ``k * LANES + b``) and one loop over the
lanes does all of the above, which the compiler turns into SIMD code (one vector instruction
advances several envs; measured in ``benchmarks/bench_policies.py``). That needs a loop body
without inner loops or stores to scratch (which the compiler cannot prove independent across
lanes), so the body — the 8 × 8 factorizations written out entry by entry — is generated from
the textbook algorithm by :mod:`._generate_lanes` into the file :mod:`._regression_lanes` and
compiled like the rest (cached on disk, keyed to that file). Every lane does the arithmetic of
the env-by-env loops in the same order, so results do not depend on the lane count or on an
env's lane.

Each block of envs owns one lane-major float64 array of :data:`BLOCK_SIZE` entries, kept
between steps (flags are 1.0 / 0.0): first the regression's **state** (:data:`STATE_SIZE`
entries: the packed lower triangle of ``xi (p(p+1)/2)`` and ``beta (p)`` lanes each), then the
step's **scratch**: ``y (3p)``, ``tau (3)``, ``valid (1)`` in, ``theta (p)``, ``ok (1)`` out.
A batch of n envs holds ``(n_blocks(n), BLOCK_SIZE)``, env n in block ``n // LANES``, lane
``n % LANES``. One array per block, state and scratch together, is what lets the compiler
vectorize: with two it needs more runtime aliasing checks than it is willing to make. And
keeping ξ, β in this layout between steps saves copying them in and out of the lanes.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from phantom_mmac._numba import JIT
from phantom_mmac.policies._regression_lanes import _regression_lanes_py
from phantom_mmac.policies.lane_layout import (
    _P,
    _ROWS,
    BETA_AT,
    BLOCK_SIZE,
    LANES,
    OK_AT,
    TAU_AT,
    THETA_AT,
    VALID_AT,
    XI_AT,
    Y_AT,
)

# regression_lanes(m, block, decay, dt, scale, threshold, floor): lanes 0 … m−1 (m ≤ LANES) of
# one block ``(BLOCK_SIZE,)`` through one step (see _generate_lanes.lane_source).
regression_lanes = nb.njit(error_model="numpy", **JIT)(_regression_lanes_py)


@nb.njit(inline="always", **JIT)
def load_rows(block, b, valid, y, tau):
    """Lane b of ``block`` := an env's validity flag and rows ``y (3, 8)``,
    ``tau (3,)`` (the env's own arrays, not batch arrays)."""
    block[VALID_AT + b] = 1.0 if valid else 0.0
    for r in range(_ROWS):
        block[TAU_AT + r * LANES + b] = tau[r]
        for c in range(_P):
            block[Y_AT + (r * _P + c) * LANES + b] = y[r, c]


@nb.njit(inline="always", **JIT)
def store_theta(block, b, n, theta):
    """``theta[n]`` := θ_LS of lane b of ``block``; returns the gate's verdict."""
    for i in range(_P):
        theta[n, i] = block[THETA_AT + i * LANES + b]
    return block[OK_AT + b] > 0.0


@nb.njit(**JIT)
def _regression_kernel(xi, beta, y, tau, valid, decay, dt, scale, threshold, floor, theta, ok):
    block = np.empty(BLOCK_SIZE)
    y_n, tau_n = np.empty((_ROWS, _P)), np.empty(_ROWS)
    n_envs = beta.shape[0]
    for start in range(0, n_envs, LANES):
        m = min(LANES, n_envs - start)
        for b in range(m):  # (n, 8, 8) ξ and (n, 8) β into the block layout, and back below
            n = start + b
            k = 0
            for i in range(_P):
                block[BETA_AT + i * LANES + b] = beta[n, i]
                for j in range(i + 1):
                    block[XI_AT + k * LANES + b] = xi[n, i, j]
                    k += 1
            for r in range(_ROWS):
                tau_n[r] = tau[n, r]
                for c in range(_P):
                    y_n[r, c] = y[n, r, c]
            load_rows(block, b, valid[n], y_n, tau_n)
        regression_lanes(m, block, decay, dt, scale, threshold, floor)
        for b in range(m):
            n = start + b
            ok[n] = store_theta(block, b, n, theta)
            k = 0
            for i in range(_P):
                beta[n, i] = block[BETA_AT + i * LANES + b]
                for j in range(i + 1):
                    xi[n, i, j] = xi[n, j, i] = block[XI_AT + k * LANES + b]
                    k += 1


def regression_step(
    xi: np.ndarray,
    beta: np.ndarray,
    y: np.ndarray,
    tau: np.ndarray,
    valid: np.ndarray,
    dt: float,
    forgetting: float,
    scale: np.ndarray,
    threshold: float,
    floor: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance ξ, β by one step where ``valid`` and solve θ_LS where the gate passes.

    In place: ``xi (n, 8, 8)``, ``beta (n, 8)`` become e^{−f dt}·(old) + dt·(Yᵀ Y, Yᵀ τ) for the
    envs with ``valid (n,)``; ``y (n, 3, 8)``, ``tau (n, 3)`` [N·m]; ``forgetting`` f [1/s];
    ``scale (8,)`` the parameter scale B of the gate. Returns ``(theta_ls (n, 8), ok (n,))``
    with θ_LS = ξ⁻¹ β where ``ok`` and NaN elsewhere. The same compiled code as Algorithm 2's
    fused step (:class:`~phantom_mmac.policies.switching.InstantaneousSupervisor`, which
    keeps ξ, β in the block layout instead of these arrays).
    """
    n, p = beta.shape
    if p != _P or xi.shape != (n, p, p):
        raise ValueError(
            f"xi must be (n, {_P}, {_P}) and beta (n, {_P}), got {xi.shape} and {beta.shape}"
        )
    theta = np.empty((n, p))
    ok = np.empty(n, dtype=np.bool_)
    _regression_kernel(
        xi,
        beta,
        np.ascontiguousarray(y, dtype=np.float64),
        np.ascontiguousarray(tau, dtype=np.float64),
        np.ascontiguousarray(valid, dtype=np.bool_),
        math.exp(-forgetting * dt),
        dt,
        np.ascontiguousarray(scale, dtype=np.float64),
        threshold,
        floor,
        theta,
        ok,
    )
    return theta, ok
