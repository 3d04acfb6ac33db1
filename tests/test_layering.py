"""The package's layers import one way: envs ← policies ← train ← evaluate.

Every module's source is parsed with ``ast`` and all its imports are collected, including the
ones inside functions (a lazy import is still a dependency) and ``importlib.import_module`` /
``__import__`` calls on a literal name. Nothing is imported to check this.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import phantom_mmac

PACKAGE = Path(phantom_mmac.__file__).parent

#: layer → the top-level names none of its modules may import
FORBIDDEN = {
    "envs": ("phantom_mmac.policies", "phantom_mmac.train", "phantom_mmac.evaluate"),
    "policies": ("phantom_mmac.train", "phantom_mmac.evaluate", "stable_baselines3", "torch"),
    "train": ("phantom_mmac.evaluate",),
}


def imported_modules(source: str) -> set[str]:
    """Every absolute module name ``source`` imports, anywhere in it (``from a.b import c``
    gives ``a.b`` and ``a.b.c``: ``c`` may be a submodule)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None))
            in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            names.add(node.args[0].value)
    return names


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _modules(layer: str) -> list[Path]:
    return sorted((PACKAGE / layer).rglob("*.py"))


def test_the_collector_finds_imports_at_every_depth():
    """The check is only as good as the collector: module level, inside a function, inside
    a method, ``import a.b`` and a literal ``importlib.import_module``."""
    source = (
        "import numpy as np\n"
        "from phantom_mmac.envs import dynamics\n"
        "def f():\n"
        "    from phantom_mmac.train.agents import load_learned_policy\n"
        "class C:\n"
        "    def m(self):\n"
        "        import torch.nn\n"
        "        return importlib.import_module('stable_baselines3.common')\n"
        "from . import sibling\n"  # relative: names no absolute module
    )
    assert imported_modules(source) == {
        "numpy",
        "phantom_mmac.envs",
        "phantom_mmac.envs.dynamics",
        "phantom_mmac.train.agents",
        "phantom_mmac.train.agents.load_learned_policy",
        "torch.nn",
        "stable_baselines3.common",
    }


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layers_import_one_way(layer):
    modules = _modules(layer)
    assert len(modules) > 5  # the layer's folder was found
    wrong = {}
    for path in modules:
        names = imported_modules(path.read_text(encoding="utf-8"))
        bad = sorted(n for n in names if any(_within(n, f) for f in FORBIDDEN[layer]))
        if bad:
            wrong[str(path.relative_to(PACKAGE))] = bad
    assert wrong == {}


@pytest.mark.parametrize("module", ["_io.py", "_validate.py"])
def test_the_shared_helpers_sit_below_every_layer(module):
    """``_io`` and ``_validate`` are used from envs up, so they import no module of the
    package."""
    names = imported_modules((PACKAGE / module).read_text(encoding="utf-8"))
    assert names and not any(_within(n, "phantom_mmac") for n in names)


def test_every_task_has_an_agent_policy():
    """A task added to ``tasks.TASKS`` needs its saved agents' policy class in
    ``agents.AGENT_POLICIES`` (and nothing else is there)."""
    from phantom_mmac.train.agents import AGENT_POLICIES
    from phantom_mmac.train.tasks import TASKS

    assert set(AGENT_POLICIES) == set(TASKS)
