"""Controllers as policies with one SB3-style interface (see base.py and docs/controllers.md)."""

from phantom_mmac.policies.base import TAU_LIMITS, ControllerPolicy, Policy
from phantom_mmac.policies.registry import ACCEPTED_OVERRIDES, POLICY_NAMES, make_policy

__all__ = [
    "ACCEPTED_OVERRIDES",
    "POLICY_NAMES",
    "TAU_LIMITS",
    "ControllerPolicy",
    "Policy",
    "make_policy",
]
