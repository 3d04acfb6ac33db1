"""The env classes' docstrings in the Gymnasium spec form (MuJoCo Reacher-v5's): their sections
in order, and an Arguments table that lists exactly the keywords the constructor accepts, with
the constructor's defaults, so that the table cannot go stale.

The constructors pass ``**kwargs`` on (env → task → ``build_core`` → ``PlantConfig``); what a
constructor accepts is the union of the parameters along that chain, the first link naming a
parameter setting its default (``ResidualTask``'s ``randomize=True`` over the tracking env's
``False``). A table may end with a ``**kwargs`` row, "every other argument of
``PhantomTracking-v1``": then the keywords it passes on must be exactly those of the tracking
env's table that it does not list itself, with that table's defaults.
"""

from __future__ import annotations

import ast
import inspect
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest

from phantom_mmac.envs.plant import PlantConfig
from phantom_mmac.envs.tracking import PhantomTrackingEnv, build_core
from phantom_mmac.envs.vector import PhantomTrackingVectorEnv
from phantom_mmac.train.residual import PhantomResidualEnv, ResidualTask
from phantom_mmac.train.switching import PhantomSwitchingEnv, SwitchingTask
from phantom_mmac.train.task import TaskEnv, TrackingTask

SECTIONS = (
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
)
FORWARDED = "**kwargs"

#: env class → the callables its keyword arguments go through, each with the parameters its
#: caller fills itself (``self``, the number of envs), in the order the code passes them on
_TAIL = ((build_core, ("n",)), (PlantConfig, ()))
CHAINS: dict[type, Sequence[tuple[Callable, tuple[str, ...]]]] = {
    PhantomTrackingEnv: ((PhantomTrackingEnv.__init__, ("self",)), *_TAIL),
    PhantomTrackingVectorEnv: ((PhantomTrackingVectorEnv.__init__, ("self",)), *_TAIL),
    PhantomResidualEnv: (
        (TaskEnv.__init__, ("self",)),
        (ResidualTask.__init__, ("self", "num_envs")),
        (TrackingTask.__init__, ("self", "num_envs")),
        *_TAIL,
    ),
    PhantomSwitchingEnv: (
        (TaskEnv.__init__, ("self",)),
        (SwitchingTask.__init__, ("self", "num_envs")),
        (TrackingTask.__init__, ("self", "num_envs")),
        *_TAIL,
    ),
}
ENVS = tuple(CHAINS)


def sections(doc: str) -> dict[str, str]:
    """The ``## Title`` sections of a docstring: title → text (in order)."""
    parts = re.split(r"^## +(.+?) *$", inspect.cleandoc(doc), flags=re.MULTILINE)
    return {title: text for title, text in zip(parts[1::2], parts[2::2], strict=True)}


def table(text: str) -> list[list[str]]:
    """The rows of the first Markdown table in ``text`` (header and separator left out)."""
    lines = [line.strip() for line in text.splitlines() if line.strip().startswith("|")]
    rows = [[cell.strip() for cell in re.split(r"(?<!\\)\|", line[1:-1])] for line in lines]
    assert len(rows) >= 3 and set(rows[1][0]) <= set("-: "), "no table"
    return rows[2:]


def code(cell: str) -> str:
    """The text between the backticks of a table cell."""
    found = re.fullmatch(r"≈? *`([^`]+)`", cell)
    assert found, f"cell {cell!r} is not `code` (or ≈ `code`)"
    return found.group(1)


def documented(cls: type) -> tuple[dict[str, tuple[str, str]], bool]:
    """``({parameter: (type cell, default cell)}, whether a **kwargs row forwards the rest)``."""
    rows = table(sections(cls.__doc__)["Arguments"])
    assert all(len(row) == 4 for row in rows), "columns: parameter | type | default | description"
    names = [code(row[0]) for row in rows]
    assert len(set(names)) == len(names), f"a parameter listed twice: {names}"
    forwarded = FORWARDED in names
    assert names.index(FORWARDED) == len(names) - 1 if forwarded else True, "**kwargs row last"
    return {code(r[0]): (r[1], r[2]) for r in rows if code(r[0]) != FORWARDED}, forwarded


def accepted(cls: type) -> dict[str, tuple[Any, Callable]]:
    """Every keyword the constructor of ``cls`` accepts → (its default, the callable naming it)."""
    out: dict[str, tuple[Any, Callable]] = {}
    chain = CHAINS[cls]
    for k, (function, filled) in enumerate(chain):
        params = inspect.signature(function).parameters
        var_kw = [p for p in params.values() if p.kind is inspect.Parameter.VAR_KEYWORD]
        # every link but the last passes **kwargs on; the last accepts a closed set
        assert len(var_kw) == (k < len(chain) - 1), f"{function.__qualname__}: **kwargs"
        for name, p in params.items():
            if name in filled or p.kind is inspect.Parameter.VAR_KEYWORD:
                continue
            assert p.default is not inspect.Parameter.empty, f"{name} has no default"
            out.setdefault(name, (p.default, function))
    return out


def parse_default(cell: str, function: Callable) -> Any:
    """A default cell as a value: a Python literal, or a name of the defining module."""
    text = code(cell)
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        value: Any = sys.modules[function.__module__]
        for part in text.split("."):
            value = getattr(value, part)
        return value


def same(cell: str, doc: Any, actual: Any) -> bool:
    """``doc == actual``, of the same type (``0`` is no float default); to the printed digits
    (relative 1e-3) if the cell says ≈."""
    if cell.startswith("≈"):
        return np.allclose(np.asarray(doc, float), np.asarray(actual, float), rtol=1e-3, atol=0)
    return type(doc) is type(actual) and doc == actual


@pytest.mark.parametrize("cls", ENVS, ids=lambda c: c.__name__)
def test_docstring_has_the_gymnasium_sections_in_order(cls):
    assert tuple(sections(cls.__doc__)) == SECTIONS
    assert all(text.strip() for text in sections(cls.__doc__).values())


@pytest.mark.parametrize("cls", ENVS, ids=lambda c: c.__name__)
def test_arguments_table_is_the_constructor(cls):
    rows, forwarded = documented(cls)
    params = accepted(cls)
    own = set(params) if not forwarded else set(params) - _tracking_rest(cls, rows)
    assert set(rows) == own, "the table lists other parameters than the constructor takes"
    for name, (_, default_cell) in rows.items():
        default, function = params[name]
        doc = parse_default(default_cell, function)
        assert same(default_cell, doc, default), f"{name}: table {doc!r}, constructor {default!r}"


def _tracking_rest(cls: type, rows: dict[str, tuple[str, str]]) -> set[str]:
    """What the ``**kwargs`` row of ``cls`` stands for: the tracking env's documented arguments
    it does not list; checked to be exactly what it passes on, with the same defaults."""
    tracking_rows, _ = documented(PhantomTrackingEnv)
    tracking = accepted(PhantomTrackingEnv)
    rest = set(tracking_rows) - set(rows)
    passed_on = set(accepted(cls)) - set(rows)
    assert passed_on == rest, f"**kwargs row: passes on {sorted(passed_on ^ rest)} differently"
    for name in rest:
        assert accepted(cls)[name][0] == tracking[name][0], f"{name}: another default"
    return rest


@pytest.mark.parametrize("cls", ENVS, ids=lambda c: c.__name__)
def test_constructor_takes_every_documented_default_and_nothing_else(cls):
    """The chain of :data:`CHAINS` is the code's: every keyword it yields is taken (at its
    documented default) and an unknown one is refused."""
    kwargs = {name: default for name, (default, _) in accepted(cls).items()}
    env = cls(**kwargs)
    env.close()
    with pytest.raises(TypeError, match="not_an_argument"):
        cls(**kwargs, not_an_argument=1)
