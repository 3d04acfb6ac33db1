"""One JSON record per measurement in ``benchmarks/results/``: the command, the machine, the
versions and the figures, so that the README's speed table can be made from the newest records
and a past figure is found in git and these files, not in prose."""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
_PACKAGES = ("phantom-mmac", "numpy", "numba", "llvmlite", "gymnasium", "scipy", "torch",
             "stable-baselines3", "mujoco")  # fmt: skip


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return versions


def _machine() -> dict[str, object]:
    cpu = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "cpu": cpu or platform.processor(),
        "cores": os.cpu_count(),
        "system": platform.system(),
        "machine": platform.machine(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def write_record(benchmark: str, figures: dict[str, object]) -> Path:
    """Write ``results/<benchmark>-<UTC time>.json`` atomically and return its path.
    ``figures``: name → value (numbers, or dicts of them), each name saying its unit."""
    RESULTS.mkdir(exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    record = {
        "benchmark": benchmark,
        "command": " ".join(["python", *sys.argv]),
        "utc": stamp,
        "machine": _machine(),
        "versions": _versions(),
        "figures": figures,
    }
    path = RESULTS / f"{benchmark}-{stamp}.json"
    with tempfile.NamedTemporaryFile("w", dir=RESULTS, delete=False, suffix=".tmp") as handle:
        json.dump(record, handle, indent=1, sort_keys=True)
        handle.write("\n")
    os.replace(handle.name, path)
    return path


def newest_figures(benchmark: str) -> dict | None:
    """Each figure of ``benchmark`` from the newest record that has it (a run of part of a
    benchmark, e.g. ``bench_fresh_clone.py --only test``, renews only its own figures), or
    None without records."""
    paths = sorted(RESULTS.glob(f"{benchmark}-*.json"))
    if not paths:
        return None
    figures: dict = {}
    for path in paths:  # oldest first: a newer record's figure replaces an older one's
        figures.update(json.loads(path.read_text())["figures"])
    return figures
