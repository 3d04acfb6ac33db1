"""Whether two evaluate run folders hold the same report: for checking that a change of speed
changed no result (a run of the reference code against a run of the changed code).

    python benchmarks/compare_runs.py RUN_A RUN_B

Compared: ``summary.json`` as data, to the bit, without what differs between any two runs (the
wall times, the start time, the command, the git revision and whether the tree was dirty; a
learned agent's model path by its file name);
``summary.csv`` byte for byte; every trace array of ``traces/*.npz`` to the bit (NaN equal to
NaN); ``report.md`` line for line with the wall-time cells and the header's time left out;
``config.json`` without the start time and the command; every figure of ``figures/`` pixel by
pixel (decoded PNG). Prints one line per difference and exits 1 if there is one, else 0.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

# summary.json keys that differ between two runs of the same code
RUN_VOLATILE = ("wall_time_s",)
CONFIG_VOLATILE = ("started_utc", "command")
VERSION_VOLATILE = ("git_revision", "git_dirty")


def _without(doc: Any, keys: tuple[str, ...]) -> Any:
    """``doc`` with the mapping entries named ``keys`` dropped at every depth, and every
    ``model_path`` as its file name (two checkouts ship their agents at different paths)."""
    if isinstance(doc, dict):
        return {
            k: Path(v).name if k == "model_path" and isinstance(v, str) else _without(v, keys)
            for k, v in doc.items()
            if k not in keys
        }
    if isinstance(doc, list):
        return [_without(v, keys) for v in doc]
    return doc


def _differences(a: Any, b: Any, where: str) -> list[str]:
    """Where the JSON data ``a`` and ``b`` differ (NaN equals NaN; floats to the bit)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{where}.{k}: only in one" for k in sorted(set(a) ^ set(b))]
        for k in a.keys() & b.keys():
            out += _differences(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: lengths {len(a)} and {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in _differences(x, y, f"{where}[{i}]")]  # fmt: skip
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    if type(a) is not type(b) or a != b:
        return [f"{where}: {a!r} != {b!r}"]
    return []


def _summary(folder: Path) -> Any:
    doc = json.loads((folder / "summary.json").read_text())
    doc = _without(doc, RUN_VOLATILE)
    doc["config"] = _without(doc["config"], CONFIG_VOLATILE)
    doc["versions"] = _without(doc["versions"], VERSION_VOLATILE)
    return doc


def _report_lines(folder: Path) -> list[str]:
    """report.md without its first line's time and each table row's last cell (wall [s])."""
    lines = (folder / "report.md").read_text().splitlines()
    out = []
    for line in lines:
        line = re.sub(r"on \d{4}-\d\d-\d\d \d\d:\d\d UTC", "on <time> UTC", line)
        line = re.sub(r"`phantom-mmac [^`]*`", "`<command>`", line)
        if line.startswith("| ") and line.rstrip().endswith("|"):
            line = re.sub(r"\| [0-9.]+ \|$", "| <wall> |", line.rstrip())
        out.append(line)
    return out


def _traces(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _pixels(path: Path) -> np.ndarray:
    import matplotlib.image

    return matplotlib.image.imread(io.BytesIO(path.read_bytes()), format="png")


def compare(a: Path, b: Path) -> list[str]:
    """Every difference between the run folders ``a`` and ``b``, one line each."""
    out = [f"summary.json{d}" for d in _differences(_summary(a), _summary(b), "")]
    if (a / "summary.csv").read_bytes() != (b / "summary.csv").read_bytes():
        out.append("summary.csv differs")
    config = [_without(json.loads((f / "config.json").read_text()), CONFIG_VOLATILE)
              for f in (a, b)]  # fmt: skip
    out += [f"config.json{d}" for d in _differences(*config, "")]
    ra, rb = _report_lines(a), _report_lines(b)
    out += [f"report.md line {i + 1}: {x!r} != {y!r}"
            for i, (x, y) in enumerate(zip(ra, rb, strict=False)) if x != y]  # fmt: skip
    if len(ra) != len(rb):
        out.append(f"report.md: {len(ra)} and {len(rb)} lines")
    for kind, suffix in (("traces", ".npz"), ("figures", ".png")):
        names_a = {p.name for p in (a / kind).glob("*" + suffix)}
        names_b = {p.name for p in (b / kind).glob("*" + suffix)}
        out += [f"{kind}/{n}: only in one" for n in sorted(names_a ^ names_b)]
        for name in sorted(names_a & names_b):
            if kind == "traces":
                ta, tb = _traces(a / kind / name), _traces(b / kind / name)
                if ta.keys() != tb.keys():
                    out.append(f"traces/{name}: keys {sorted(ta)} != {sorted(tb)}")
                out += [
                    f"traces/{name}[{k}] differs"
                    for k in sorted(ta.keys() & tb.keys())
                    if not np.array_equal(ta[k], tb[k], equal_nan=ta[k].dtype.kind == "f")
                ]
            else:
                pa, pb = _pixels(a / kind / name), _pixels(b / kind / name)
                if pa.shape != pb.shape:
                    out.append(f"figures/{name}: {pa.shape} != {pb.shape} pixels")
                elif not np.array_equal(pa, pb):
                    share = np.mean(np.any(pa != pb, axis=-1))
                    out.append(f"figures/{name}: {share:.3%} of the pixels differ")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="a run folder (run-YYYYmmdd-HHMMSS)")
    parser.add_argument("b", type=Path, help="the run folder to compare it with")
    args = parser.parse_args()
    found = compare(args.a, args.b)
    for line in found:
        print(line)
    print(f"{len(found)} difference(s) between {args.a} and {args.b}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
