"""Scenarios, metrics, figures, reports and the ``evaluate`` command.

The Python API (docs/python_api.md): :func:`compare` plays policies on identical episodes,
:func:`check_policy` checks a policy's contract (docs/policy_contract.md),
:func:`compare_paired` compares two policies seed by seed, :func:`list_policies` lists what
can be named. They load on first use, so that importing a submodule stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "compare": "phantom_mmac.evaluate.comparison",
    "Comparison": "phantom_mmac.evaluate.comparison",
    "check_policy": "phantom_mmac.policies.contract",
    "PolicyContractError": "phantom_mmac.policies.contract",
    "compare_paired": "phantom_mmac.evaluate.statistics",
    "PairedComparison": "phantom_mmac.evaluate.statistics",
    "list_policies": "phantom_mmac.evaluate.policy_sources",
    "resolve": "phantom_mmac.evaluate.policy_sources",
    "PolicySpecError": "phantom_mmac.evaluate.policy_sources",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
