"""phantom_mmac._io: atomic writes (content, mode, fsync, failures), JSON, provenance."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from types import MappingProxyType

import jsonschema
import numpy as np
import pytest

from phantom_mmac import _io
from phantom_mmac.evaluate.report import SCHEMA_PATH


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob(_io.TMP_FILE_PATTERN))


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_atomic_write_creates_and_replaces(tmp_path):
    target = tmp_path / "sub" / "file.json"
    _io.atomic_write(target, "first")
    assert target.read_text() == "first"
    _io.atomic_write(target, b"\x00second\xff")
    assert target.read_bytes() == b"\x00second\xff"
    _io.atomic_write(target, "é")
    assert target.read_bytes() == "é".encode()
    _io.atomic_write(target, lambda p: p.write_bytes(b"by a writer"))  # a model's save
    assert target.read_bytes() == b"by a writer"
    assert sorted(p.name for p in target.parent.iterdir()) == ["file.json"]


def test_atomic_write_gives_the_mode_asked_or_the_umask_default(tmp_path):
    """The temporary file is 0600 (mkstemp); the result is 0666 less the umask, as a file
    opened for writing would be, or the mode asked for (package data: 0644)."""
    umask = os.umask(0o022)
    try:
        plain = tmp_path / "plain.txt"
        with open(tmp_path / "opened.txt", "w") as f:  # what the process makes by itself
            f.write("x")
        _io.atomic_write(plain, "x")
        assert _mode(plain) == _mode(tmp_path / "opened.txt") == 0o644
        shared = tmp_path / "shared.txt"
        _io.atomic_write(shared, "x", mode=0o640)
        assert _mode(shared) == 0o640
    finally:
        os.umask(umask)


def test_atomic_write_flushes_before_the_rename(tmp_path, monkeypatch):
    """fsync runs on the temporary file before it replaces the target."""
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def replace(src, dst):
        events.append(("replace", Path(src).name))
        real_replace(src, dst)

    monkeypatch.setattr(_io.os, "fsync", lambda fd: events.append("fsync") or real_fsync(fd))
    monkeypatch.setattr(_io.os, "replace", replace)
    _io.atomic_write(tmp_path / "a.json", "{}")
    assert events[0] == "fsync"
    assert events[1][0] == "replace" and events[1][1].startswith(".a.json.tmp-")


def test_atomic_write_failure_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    target.write_text("old content")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(_io.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        _io.atomic_write(target, "new content " * 1000)
    assert target.read_text() == "old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_atomic_write_interrupted_while_writing_keeps_the_old_file(tmp_path):
    target = tmp_path / "model.zip"
    target.write_text("old")

    def half_then_interrupt(p: Path) -> None:
        p.write_bytes(b"hal")
        raise KeyboardInterrupt  # interrupted half-way

    with pytest.raises(KeyboardInterrupt):
        _io.atomic_write(target, half_then_interrupt)
    assert target.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_json_converts_numpy_and_refuses_the_rest():
    data = {"a": np.arange(3), "b": np.float32(0.5), "c": np.bool_(True), "d": (1, 2)}
    assert json.loads(_io.to_json(data)) == {"a": [0, 1, 2], "b": 0.5, "c": True, "d": [1, 2]}
    assert json.loads(_io.to_json({"p": Path("a/b")})) == {"p": "a/b"}
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        _io.to_json({"x": object()})
    assert _io.to_json([1]).endswith("\n")
    view = MappingProxyType({"k": (np.int64(1), 2.5)})  # a frozen scenario's options
    assert _io.jsonable({"v": view, 3: np.array([0.25])}) == {"v": {"k": [1, 2.5]}, "3": [0.25]}


def test_provenance_has_one_key_set_that_summary_json_accepts():
    """Train's versions.json and evaluate's summary.json write the same record; it validates
    against the summary schema's ``versions``, and versions are those installed."""
    from importlib import metadata

    record = _io.provenance()
    assert set(record) == {
        "python",
        "platform",
        *_io.PROVENANCE_PACKAGES.values(),
        "git_revision",
        "git_dirty",
    }
    assert record["numpy"] == metadata.version("numpy") == np.__version__
    schema = json.loads(SCHEMA_PATH.read_text())["properties"]["versions"]
    jsonschema.validate(record, schema)
    assert record["git_revision"] is None or len(record["git_revision"]) == 40
