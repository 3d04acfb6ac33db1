"""The lane-major block layout of Algorithm 2's regression (see :mod:`.regression`).

A block of :data:`LANES` envs is one float64 array: entry k of lane b of a field at
``first_index[field] + k * LANES + b``. Shared by the regression code and its generator
(:mod:`._generate_lanes`), so the generated module needs nothing from the package.
"""

from __future__ import annotations

LANES = 16  # envs per block: four 4-wide vectors per lane loop, scratch well inside L1
_P = 8  # parameters θ1 … θ8; the generated code is written for this size
_TRI = _P * (_P + 1) // 2  # entries of a packed lower triangle
_ROWS = 3  # Y_data has one row per joint


def _layout(fields: tuple[tuple[str, int], ...]) -> dict[str, int]:
    """First index of each lane array (name, entries per lane) laid out one after another."""
    return {name: LANES * sum(size for _, size in fields[:k]) for k, (name, _) in enumerate(fields)}


_STATE_FIELDS = (("xi", _TRI), ("beta", _P))
_FIELDS = (*_STATE_FIELDS, ("y", _ROWS * _P), ("tau", _ROWS), ("valid", 1), ("theta", _P),
           ("ok", 1))  # fmt: skip
_AT = _layout(_FIELDS)
XI_AT, BETA_AT = _AT["xi"], _AT["beta"]
Y_AT, TAU_AT, VALID_AT, THETA_AT, OK_AT = (_AT[k] for k in ("y", "tau", "valid", "theta", "ok"))
STATE_SIZE = LANES * sum(size for _, size in _STATE_FIELDS)
BLOCK_SIZE = LANES * sum(size for _, size in _FIELDS)


def n_blocks(n: int) -> int:
    """Blocks of :data:`LANES` envs that hold n envs."""
    return -(-n // LANES)


def tri(i: int, j: int) -> int:
    """Position of entry (i, j), j ≤ i, in a packed lower triangle."""
    return i * (i + 1) // 2 + j
