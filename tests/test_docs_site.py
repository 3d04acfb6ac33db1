"""The docs site (mkdocs.yml) builds with ``mkdocs build --strict``, its API reference documents
every public name of the modules it renders, and the pages name files and code that exist.

The strict build fails on a broken link between pages, a link to a repository file that does
not exist (mkdocs_hooks.py), a page missing from the nav and a docstring section that does not
match its signature. mkdocstrings itself skips an object without a docstring, so
:func:`test_every_public_name_of_the_reference_has_a_docstring` walks those modules.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
ARCHITECTURE = DOCS / "architecture.md"
BUILD_TIMEOUT = 240  # [s]; the build takes ~5 s alone, more on a loaded machine


def reference_modules() -> list[str]:
    """The modules the reference pages render (``::: phantom_mmac.x.y`` lines), in order."""
    names = []
    for page in sorted((DOCS / "reference").glob("*.md")):
        names += re.findall(r"^:::\s*([\w.]+)\s*$", page.read_text(), flags=re.MULTILINE)
    return names


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site built once with ``--strict`` into a temporary folder."""
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec(
        "mkdocstrings_handlers"
    ) is None:
        pytest.skip("mkdocs or mkdocstrings[python] is not installed (the docs extra)")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT,
    )
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-4000:]}"
    return out


def _text(html: str) -> str:
    """The visible text of an HTML page, whitespace collapsed (tags and entities out)."""
    import html as html_module

    return " ".join(html_module.unescape(re.sub(r"<[^>]+>", " ", html)).split())


def test_the_strict_build_writes_every_page(site: Path) -> None:
    pages = [p.relative_to(DOCS) for p in DOCS.rglob("*.md")]
    assert pages
    for page in pages:
        # use_directory_urls: a/b.md -> a/b/index.html, a/index.md -> a/index.html
        folder = page.parent if page.stem == "index" else page.with_suffix("")
        assert (site / folder / "index.html").is_file(), f"{page} has no page in the site"


def test_each_decision_record_is_short_and_has_its_three_parts(site: Path) -> None:
    records = sorted(p for p in (DOCS / "decisions").glob("*.md") if p.stem != "index")
    index = (DOCS / "decisions" / "index.md").read_text()
    assert len(records) >= 7
    for page in records:
        text = page.read_text()
        heads = ("Context.", "Decision.", "Measured consequence.")
        parts = [text.find(f"**{word}**") for word in heads]
        assert -1 not in parts and parts == sorted(parts), f"{page.name}: {heads} in this order"
        assert len(text.splitlines()) <= 60, f"{page.name} is a record, not an essay"
        # a record says what holds, not when it was found (no dates, no session history)
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), f"{page.name} carries a date"
        assert f"]({page.name})" in index, f"decisions/index.md does not list {page.name}"
        assert (site / "decisions" / page.stem / "index.html").is_file()


def test_the_reference_renders_signatures_and_docstrings(site: Path) -> None:
    evaluate = _text((site / "reference/evaluate/index.html").read_text())
    # the signature of compare, rendered from the code (highlighting splits it into tokens)
    assert "compare(policies:Mapping[str,Any],scenario:str|Scenario" in "".join(evaluate.split())
    assert "Play policies on identical episodes" in evaluate
    assert "compare_paired" in evaluate and "PolicySpecError" in evaluate
    policies = _text((site / "reference/policies/index.html").read_text())
    assert "make_policy(name:str,dt:float" in "".join(policies.split())
    assert "check_policy" in policies
    envs = _text((site / "reference/envs/index.html").read_text())
    assert "PhantomTrackingEnv" in envs and "PhantomTrackingVectorEnv" in envs
    train = _text((site / "reference/train/index.html").read_text())
    assert "TrainingRun" in train and "load_learned_policy" in train


def test_sphinx_roles_become_links_or_code(site: Path) -> None:
    html = (site / "reference/evaluate/index.html").read_text()
    assert ":class:" not in html and ":func:" not in html and ":mod:" not in html
    # compare's docstring names PolicySpecError with a role: now a link to its entry
    target = r"#phantom_mmac\.evaluate\.policy_sources\.PolicySpecError"
    assert re.search(rf'<a [^>]*href="{target}"', html)


def test_repository_links_become_paths(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT))
    try:
        hooks = importlib.import_module("mkdocs_hooks")
    finally:
        sys.path.remove(str(ROOT))
    text = "[the studies](../examples/studies/) and [`tests/test_io.py`](../tests/test_io.py)"
    out = hooks._rewrite(text, "", ROOT, "page.md")
    assert out == "the studies (`examples/studies/`) and `tests/test_io.py`"
    assert hooks._rewrite("[x](model.md#units)", "", ROOT, "page.md") == "[x](model.md#units)"
    assert hooks._rewrite("[x](../model.md)", "reference", ROOT, "p.md") == "[x](../model.md)"
    assert hooks.sphinx_roles_to_autorefs(":func:`~phantom_mmac.a.b`", "m") == (
        '<autoref identifier="phantom_mmac.a.b" optional><code>b</code></autoref>'
    )
    assert 'identifier="m.Name"' in hooks.sphinx_roles_to_autorefs(":class:`Name`", "m")


def _public_objects(module_name: str) -> Iterator[tuple[str, object]]:
    """The module and every public class, function, method and property it defines (names
    without a leading underscore; imported names are another module's)."""
    module = importlib.import_module(module_name)
    yield module_name, module
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module_name:
            continue
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        yield f"{module_name}.{name}", obj
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, property):
                    member = member.fget
                elif isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield f"{module_name}.{name}.{attr}", member


def test_every_public_name_of_the_reference_has_a_docstring() -> None:
    modules = reference_modules()
    assert "phantom_mmac.evaluate.comparison" in modules and "phantom_mmac.envs.tracking" in modules
    # Its own docstring, not one inherited from gymnasium.Env: mkdocstrings shows the own one.
    missing = [
        name
        for module in modules
        for name, obj in _public_objects(module)
        if not (obj.__doc__ or "").strip()
    ]
    assert not missing, "public names without a docstring:\n" + "\n".join(missing)


def _module_map() -> list[str]:
    """The paths of architecture.md's module map (its first code block), as written."""
    block = ARCHITECTURE.read_text().split("```")[1]
    paths, stack = [], []
    for line in block.splitlines():
        m = re.match(r"^( *)([\w*]+(?:\.py|/)(?:, [\w*]+(?:\.py|/))*)(?:\s|$)", line)
        if not m:
            continue
        depth = len(m.group(1)) // 2
        stack = stack[:depth]
        names = m.group(2).split(", ")
        paths += ["/".join([*stack, n]) for n in names]
        if names[-1].endswith("/"):
            stack.append(names[-1].rstrip("/"))
    return paths


def test_the_module_map_names_existing_files() -> None:
    paths = _module_map()
    assert "phantom_mmac/envs/portable_math.py" in paths and len(paths) > 30
    missing = [p for p in paths if not list(ROOT.glob(p.rstrip("/")))]
    assert not missing, f"architecture.md maps files that do not exist: {missing}"


def _defined_names(path: Path) -> set[str]:
    """The top-level names a module's source defines (functions, classes, assignments)."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def test_architecture_names_existing_code() -> None:
    text = ARCHITECTURE.read_text()
    assert len(text.splitlines()) <= 150, "architecture.md is a map, at most 150 lines"
    modules: dict[str, list[Path]] = {}
    for path in (ROOT / "phantom_mmac").rglob("*.py"):
        modules.setdefault(path.stem, []).append(path)
    checked, wrong = 0, []
    for module, name in re.findall(r"`(\w+)\.(\w+)[`(]", text):
        if name == "py" or len(modules.get(module, [])) != 1:  # a file, an ambiguous module
            continue
        checked += 1
        # a compiled function's source is NAME_py, compiled under NAME (_numba.variant)
        if not {name, f"{name}_py"} & _defined_names(modules[module][0]):
            wrong.append(f"{module}.{name}")
    assert checked >= 5
    assert not wrong, f"architecture.md names code that does not exist: {wrong}"


def test_pages_name_existing_repository_files() -> None:
    pattern = re.compile(
        r"\b(?:phantom_mmac|tests|benchmarks|examples)/[\w/.*-]*\.(?:py|ya?ml|json)\b"
    )
    missing = []
    for page in DOCS.rglob("*.md"):
        for path in set(pattern.findall(page.read_text())):
            # FOLDER, X: a placeholder the reader fills in
            if any(part.isupper() for part in re.split(r"[/.]", path)):
                continue
            if not list(ROOT.glob(path)):
                missing.append(f"{page.relative_to(ROOT)}: {path}")
    assert not missing, "docs name files that do not exist:\n" + "\n".join(sorted(missing))


def test_the_readme_is_a_front_door_of_at_most_200_lines_without_dates() -> None:
    """The README holds the current state only (history lives in benchmarks/results and git):
    no dates, and short enough to read, the generated speed table included."""
    import re

    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    assert not re.findall(r"\b20\d\d-\d\d-\d\d\b", text)
