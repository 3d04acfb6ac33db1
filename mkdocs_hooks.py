"""mkdocs hooks of the docs site (mkdocs.yml ``hooks``).

A docs page may link a repository file outside ``docs/`` (``[text](../examples/studies/)``):
the link works where the Markdown is read in the repository, but the site holds only
``docs/``. Such a link becomes the file's repository path as inline code, and a link to a
file that does not exist is a warning, so ``mkdocs build --strict`` fails on it as it does on
a broken link between pages.
"""

from __future__ import annotations

import logging
import posixpath
import re
from pathlib import Path
from typing import Any

log = logging.getLogger("mkdocs.hooks.repo_links")

# [text](target) and ![alt](target), target without a scheme, an anchor or a title.
_LINK = re.compile(r"(!?)\[([^\]\n]*)\]\(([^)\s#]+)(#[^)\s]*)?\)")
_FENCE = re.compile(r"^(```|~~~)", re.MULTILINE)


def _outside_docs(target: str, page_dir: str) -> str | None:
    """The repository-relative path a relative link of a page in ``page_dir`` (a path
    relative to ``docs/``) points to, if it leaves ``docs/``; None otherwise."""
    if "://" in target or target.startswith(("/", "mailto:")):
        return None
    path = posixpath.normpath(posixpath.join("docs", page_dir, target))
    if path == "docs" or path.startswith("docs/"):
        return None
    return path


def _rewrite(text: str, page_dir: str, repo: Path, src: str) -> str:
    def repl(m: re.Match[str]) -> str:
        bang, label, target, _anchor = m.groups()
        path = _outside_docs(target, page_dir)
        if path is None:
            return m.group(0)
        if path.startswith("../") or not (repo / path).exists():
            log.warning("Doc file '%s' links '%s', which is not a file of the repository", src,
                        target)
            return m.group(0)
        code = f"`{path.rstrip('/')}{'/' if target.endswith('/') else ''}`"
        if bang or not label or label.strip("`") in (path, path.rstrip("/") + "/", target):
            return code
        return f"{label} ({code})"

    return _LINK.sub(repl, text)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any, **_: Any) -> str:
    """Rewrite the page's links to repository files outside ``docs/`` (not inside code
    fences, where a link is text)."""
    repo = Path(config["docs_dir"]).resolve().parent
    src = page.file.src_uri
    page_dir = posixpath.dirname(src)
    parts = _FENCE.split(markdown)
    # split keeps each fence marker as its own item: text, marker, code, marker, text, ...
    out, inside = [], False
    for i, part in enumerate(parts):
        if i % 2 == 1:
            out.append(part)
            inside = not inside
            continue
        out.append(part if inside else _rewrite(part, page_dir, repo, src))
    return "".join(out)


# Sphinx roles in the docstrings (:func:`~phantom_mmac.x.f`, :class:`Name`), which Markdown
# would show as text: each becomes an optional cross-reference, a link where the object has a
# page of the site and its name as inline code where it has none (a private helper, NumPy).
_ROLE = re.compile(r":(?:func|class|mod|meth|attr|data|obj|exc|const):`(~?)([\w.]+)(\(\))?`")


def sphinx_roles_to_autorefs(text: str, module: str) -> str:
    """``text`` with its Sphinx roles as mkdocs-autorefs' optional references; a name
    without the package prefix is looked up in ``module`` (a dotted module path)."""

    def repl(m: re.Match[str]) -> str:
        short, name, call = m.groups()
        identifier = name if name.split(".")[0] == "phantom_mmac" else f"{module}.{name}"
        shown = (name.rsplit(".", 1)[-1] if short else name) + (call or "")
        return f'<autoref identifier="{identifier}" optional><code>{shown}</code></autoref>'

    return _ROLE.sub(repl, text)


try:
    import griffe
except ImportError:  # mkdocs without mkdocstrings: the hooks above still load
    griffe = None

if griffe is not None:

    class SphinxRoles(griffe.Extension):
        """Griffe extension (mkdocs.yml ``extensions``) that rewrites each docstring's
        Sphinx roles with :func:`sphinx_roles_to_autorefs`."""

        def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
            """Rewrite ``obj``'s docstring in place, once it is loaded."""
            if obj.docstring is not None:
                obj.docstring.value = sphinx_roles_to_autorefs(obj.docstring.value,
                                                               obj.module.path)
