"""The old home of :func:`load_learned_policy`, kept for code written against it (docs of
earlier releases showed ``from phantom_mmac.policies.learned import load_learned_policy``).

Learned agents live on the train side now: :mod:`phantom_mmac.train.agents` (loading, the
agent policies) and :mod:`phantom_mmac.train.metadata`. This module is the one place in
:mod:`phantom_mmac.policies` that imports :mod:`phantom_mmac.train`; nothing in the package
imports it except the evaluate runner, which loads agents through it.
"""

from phantom_mmac.train.agents import load_learned_policy

__all__ = ["load_learned_policy"]
