"""Files the package writes: atomic writes, JSON, and the provenance record of a result; and
the one reader of the YAML files it is given (train configs, sweep files, studies).

One implementation for the evaluate run folder, the train run folder and the shipped agents,
so every file is written the same way: to a temporary file next to it, flushed to disk, given
its mode, then renamed onto it (a reader, or a run killed at any instant, sees the old file or
the new one, never half of one).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import tempfile
from collections.abc import Callable, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

TMP_FILE_PATTERN = ".*.tmp-*"
"""Glob of :func:`atomic_write`'s temporary files (what a killed process can leave behind)."""

_UMASK = os.umask(0)
os.umask(_UMASK)

#: the packages whose versions shape the numbers (distribution name → provenance key)
PROVENANCE_PACKAGES = {
    "phantom-mmac": "phantom_mmac",
    "numpy": "numpy",
    "scipy": "scipy",
    "numba": "numba",
    "gymnasium": "gymnasium",
    "matplotlib": "matplotlib",
    "stable-baselines3": "stable_baselines3",
    "torch": "torch",
}


def fsync(path: str | Path) -> None:
    """Flush the file at ``path`` to disk."""
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def atomic_write(
    path: str | Path, data: bytes | str | Callable[[Path], None], mode: int | None = None
) -> None:
    """Write ``data`` to ``path`` atomically (module docstring), creating its folder.

    Args:
        path: the file.
        data: the content (``str`` as UTF-8), or ``write(tmp)``, a function that writes the
            file at the temporary path it is given (a model's ``save``).
        mode: permission bits of the file; default ``0o666`` less the umask, as for any file
            the process creates (the temporary file starts as ``0o600``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.tmp-")
    tmp = Path(name)
    try:
        if callable(data):
            os.close(fd)
            data(tmp)
        else:
            with os.fdopen(fd, "wb") as f:
                f.write(data.encode() if isinstance(data, str) else data)
        fsync(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK if mode is None else mode)
        os.replace(tmp, path)
    except BaseException:  # an interruption or a full disk: no temporary file stays
        tmp.unlink(missing_ok=True)
        raise


def json_default(x: Any) -> Any:
    """``json.dumps``'s ``default``: NumPy arrays and scalars as lists and numbers, other
    mappings (a read-only view) as objects, paths as strings; anything else is a
    ``TypeError`` (a value that cannot be read back is a bug, not something to write as its
    repr)."""
    if isinstance(x, Mapping):
        return dict(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__} {x!r}")


def to_json(data: Any, indent: int | None = 2) -> str:
    """``data`` as JSON text (:func:`json_default` for NumPy values), ending in a newline."""
    return json.dumps(data, indent=indent, default=json_default) + "\n"


def jsonable(data: Any) -> Any:
    """``data`` as what reading its JSON gives back (lists for tuples and arrays, str keys)."""
    return json.loads(to_json(data, indent=None))


def write_json(path: str | Path, data: Any, indent: int | None = 2) -> None:
    """:func:`to_json` of ``data`` written atomically to ``path``."""
    atomic_write(path, to_json(data, indent))


def provenance() -> dict[str, str | bool | None]:
    """What produced a result: Python, the platform, the version of every package of
    :data:`PROVENANCE_PACKAGES` (None if not installed; read from the installed metadata, so
    nothing is imported) and the git revision of the source, with ``git_dirty`` whether the
    tree had uncommitted changes (both None outside a git checkout)."""
    out: dict[str, str | bool | None] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    for dist, key in PROVENANCE_PACKAGES.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    source = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", *args], cwd=source, capture_output=True, text=True, timeout=10, check=True
        )
        return done.stdout.strip()

    try:
        out["git_revision"] = git("rev-parse", "HEAD") or None
        out["git_dirty"] = bool(git("status", "--porcelain"))
    except (OSError, subprocess.SubprocessError):
        out["git_revision"] = out["git_dirty"] = None
    return out


# A complete shipped config is ~2 kB and 3 levels deep (policy_kwargs.net_arch.pi); these
# limits are far above any real config and keep parsing, merging and checking cheap and flat
# (PyYAML composes recursively: a few thousand levels exhaust Python's stack).
MAX_CONFIG_BYTES = 1 << 20
MAX_CONFIG_DEPTH = 16


def _nesting_depth(text: str) -> int:
    """Deepest nesting of mappings and sequences in ``text``, from PyYAML's event stream (its
    parser keeps an explicit stack, so this never recurses)."""
    depth = deepest = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.MappingStartEvent | yaml.SequenceStartEvent):
            depth += 1
            deepest = max(deepest, depth)
        elif isinstance(event, yaml.MappingEndEvent | yaml.SequenceEndEvent):
            depth -= 1
    return deepest


def _yaml_problem(err: yaml.YAMLError) -> str:
    """PyYAML's error as one line: what is wrong and where (its own text spans four lines)."""
    problem = getattr(err, "problem", None)
    mark = getattr(err, "problem_mark", None)
    if problem is None or mark is None:
        return str(err).splitlines()[0]
    return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"


def read_yaml(path: str | Path, what: str = "config") -> dict[str, Any]:
    """A YAML mapping from ``path`` (safe_load); ValueError if missing, unparsable, not a map,
    larger than :data:`MAX_CONFIG_BYTES` or nested deeper than :data:`MAX_CONFIG_DEPTH`, its
    message calling the file ``what`` ("config", "study")."""
    try:
        size = Path(path).stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ValueError(f"{what} {path} is {size} bytes; at most {MAX_CONFIG_BYTES} are read")
        text = Path(path).read_text()
    except OSError as err:
        raise ValueError(f"cannot read {what} {path}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ValueError(f"{what} {path} is not UTF-8 text: {err.reason}") from None
    try:
        depth = _nesting_depth(text)
        if depth > MAX_CONFIG_DEPTH:
            raise ValueError(
                f"{what} {path} nests {depth} levels deep; at most {MAX_CONFIG_DEPTH} are allowed"
            )
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"{what} {path} is not valid YAML: {_yaml_problem(err)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{what} {path} must be a mapping of keys, got {type(data).__name__}")
    return data
