"""Argument checks shared by the controllers and the RL tasks: one rule for what a number is.

A real number is a Python or NumPy integer or float, or a 0-d array of one, finite; an
integer is a Python or NumPy integer. Booleans are neither (``True`` is an ``int`` to Python,
but a flag passed where a gain or a count is expected is a mistake), and neither are strings.
Every check raises ``ValueError`` naming the argument and the accepted range.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def real_array(
    name: str,
    value: Any,
    shapes: Sequence[tuple[int, ...]] | None = None,
    *,
    positive: bool = False,
) -> np.ndarray:
    """``value`` as a float64 array of finite real numbers, of one of ``shapes`` if given,
    all > 0 if ``positive``."""
    arr = np.asarray(value)
    what = "finite real numbers" + (" > 0" if positive else "")
    if shapes is not None:
        what += " of shape " + " or ".join(str(s) for s in shapes)
    if arr.dtype.kind not in "iuf" or (shapes is not None and arr.shape not in shapes):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)) or (positive and not np.all(arr > 0)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return arr


def real_scalar(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float, > 0 if ``positive``, ≥ 0 if ``nonneg``."""
    arr = np.asarray(value)
    bound = " > 0" if positive else " >= 0" if nonneg else ""
    if arr.dtype.kind not in "iuf" or arr.shape != ():
        raise ValueError(f"{name} must be a real number{bound}, got {value!r}")
    x = float(arr)
    if not np.isfinite(x) or (positive and not x > 0) or (nonneg and not x >= 0):
        raise ValueError(f"{name} must be a finite real number{bound}, got {value!r}")
    return x


def integer(name: str, value: Any, minimum: int = 1, maximum: int | None = None) -> int:
    """``value`` as an int in [``minimum``, ``maximum``] (no upper bound if None)."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if not ok or value < minimum or (maximum is not None and value > maximum):
        accepted = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ValueError(f"{name} must be an integer {accepted}, got {value!r}")
    return int(value)
