"""The package's layers import one way: envs ← policies ← train ← evaluate, with the commands
on top; and no module imports itself through others (the import graph is acyclic).

Every module's source is parsed with ``ast`` and all its imports are collected, including the
ones inside functions (a lazy import is still a dependency) and ``importlib.import_module`` /
``__import__`` calls on a literal name. Nothing is imported to check this.
"""

from __future__ import annotations

import ast
from collections.abc import Collection, Iterator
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


def _imports(source: str) -> Iterator[tuple[str, tuple[str, ...]]]:
    """Every absolute import in ``source``, anywhere in it, as (module, names): ``import a.b``
    and ``importlib.import_module("a.b")`` give ``("a.b", ())``, ``from a.b import c, d``
    gives ``("a.b", ("c", "d"))``; relative imports name no absolute module and are skipped."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module, tuple(alias.name for alias in node.names)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None))
            in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            yield node.args[0].value, ()


def imported_modules(source: str) -> set[str]:
    """Every absolute module name ``source`` imports, anywhere in it (``from a.b import c``
    gives ``a.b`` and ``a.b.c``: ``c`` may be a submodule)."""
    names: set[str] = set()
    for module, imported in _imports(source):
        names.add(module)
        names.update(f"{module}.{name}" for name in imported)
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


@pytest.mark.parametrize("module", ["_io.py", "_validate.py", "_runtime.py"])
def test_the_shared_helpers_sit_below_every_layer(module):
    """``_io``, ``_validate`` and ``_runtime`` are used from envs or the commands' lower
    modules up, so they import no module of the package."""
    names = imported_modules((PACKAGE / module).read_text(encoding="utf-8"))
    assert names and not any(_within(n, "phantom_mmac") for n in names)


@pytest.mark.parametrize(
    "module, forbidden",
    [
        ("_base.py", ("phantom_mmac",)),
        ("errors.py", ("phantom_mmac",)),
        ("train.py", ("phantom_mmac.train", "phantom_mmac.evaluate")),
        ("sweep.py", ("phantom_mmac.evaluate",)),
    ],
)
def test_the_schemas_train_reads_sit_below_evaluate(module, forbidden):
    """train imports ``schemas.train`` and ``schemas.sweep`` (and their helpers): through them
    it would import evaluate (only ``schemas.study``, which evaluate reads, may)."""
    names = imported_modules((PACKAGE / "schemas" / module).read_text(encoding="utf-8"))
    own = {n for n in names if _within(n, "phantom_mmac.schemas")}
    assert names and not any(_within(n, f) for n in names - own for f in forbidden)


def test_every_task_has_an_agent_policy():
    """A task added to ``tasks.TASKS`` needs its saved agents' policy class in
    ``agents.AGENT_POLICIES`` (and nothing else is there)."""
    from phantom_mmac.train.agents import AGENT_POLICIES
    from phantom_mmac.train.tasks import TASKS

    assert set(AGENT_POLICIES) == set(TASKS)


# --------------------------------------------------------------------------------------------
# The import graph of the package's modules
# --------------------------------------------------------------------------------------------
#: the command layer: the ``phantom-mmac`` dispatcher and the modules of its sub-commands
DISPATCHER = "phantom_mmac.cli"
COMMANDS = (
    "phantom_mmac.evaluate.cli",
    "phantom_mmac.evaluate.leaderboard",
    "phantom_mmac.train.cli",
    "phantom_mmac.train.sweep",
)


def module_name(path: Path) -> str:
    """``phantom_mmac/evaluate/cli.py`` → ``phantom_mmac.evaluate.cli`` (a package: its
    ``__init__.py``)."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module → the package's modules it imports, anywhere in it (module level and inside
    functions). ``from a.b import c`` is an edge to ``a.b.c`` if that is a module, else to
    ``a.b``. Only written imports count: that importing ``a.b`` first runs ``a/__init__.py``
    is Python's doing, and a package's ``__init__`` importing its own modules is no cycle."""
    modules = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
    return {
        name: imported_targets(path.read_text(encoding="utf-8"), modules)
        for name, path in modules.items()
    }


def imported_targets(source: str, modules: Collection[str]) -> set[str]:
    """The ``modules`` that ``source`` imports, anywhere in it; ``from a.b import c`` names
    ``a.b.c`` when that is a module and ``a.b`` only otherwise (``from phantom_mmac.envs import
    glibc_math`` does not import ``envs/__init__``'s names)."""
    targets = set()
    for module, names in _imports(source):
        if not names:
            targets.add(module)
        for name in names:
            sub = f"{module}.{name}"
            targets.add(sub if sub in modules else module)
    return targets & set(modules)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as its modules in order (the first repeated at the end), or
    None if it has none (a depth-first search that keeps its own stack)."""
    done: set[str] = set()
    for root in sorted(graph):
        if root in done:
            continue
        path, on_path = [root], {root}
        pending = [iter(sorted(graph[root]))]
        while pending:
            node = next(pending[-1], None)
            if node is None:  # every import of path[-1] explored: no cycle through it
                finished = path.pop()
                on_path.remove(finished)
                done.add(finished)
                pending.pop()
                continue
            if node in on_path:
                return path[path.index(node):] + [node]
            if node not in done:
                path.append(node)
                on_path.add(node)
                pending.append(iter(sorted(graph.get(node, ()))))
    return None


def test_the_cycle_finder_finds_cycles():
    """The check is only as good as the search: a chain has no cycle, a self-loop through a
    function-level import and a longer loop are found, in order."""
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None  # a diamond
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"x": {"a"}, "a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    source = "def f():\n    from phantom_mmac.cli import main\n"
    assert "phantom_mmac.cli" in imported_modules(source)  # a lazy import is an edge too


def test_the_graph_covers_the_package():
    graph = import_graph()
    assert {DISPATCHER, *COMMANDS, "phantom_mmac", "phantom_mmac._runtime"} <= set(graph)
    assert "phantom_mmac.evaluate.cli" in graph[DISPATCHER]  # the dispatcher's lazy import
    assert "phantom_mmac._runtime" in graph["phantom_mmac.train.runner"]


def test_the_package_has_no_import_cycle():
    assert find_cycle(import_graph()) is None


def test_only_the_entry_points_import_the_command_layer():
    """The commands sit on top: the dispatcher is imported by the ``python -m`` entry points
    only, and a command module by the dispatcher and those entry points; what the commands
    share lives below them (``_runtime``, ``cluster``, ``evaluate.scenarios``)."""
    allowed = {
        DISPATCHER: lambda importer: importer.endswith(".__main__"),
        **{c: lambda importer: importer == DISPATCHER or importer.endswith(".__main__")
           for c in COMMANDS},
    }  # fmt: skip
    wrong = sorted(
        (importer, target)
        for importer, targets in import_graph().items()
        for target in targets
        if target in allowed and not allowed[target](importer)
    )
    assert wrong == []


def test_evaluate_uses_train_only_through_its_agent_module():
    """Of train, evaluate imports only ``train.agents``: loading, labelling and checking a
    saved agent (its documented entry point)."""
    graph = import_graph()
    used = {
        (name, target)
        for name, targets in graph.items()
        if _within(name, "phantom_mmac.evaluate")
        for target in targets
        if _within(target, "phantom_mmac.train")
    }
    assert used and {target for _, target in used} == {"phantom_mmac.train.agents"}
