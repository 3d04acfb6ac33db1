"""A new user's first minutes: `make test` and `make evaluate` on a fresh clone, install included.

Clones the repository's committed ``HEAD`` into a temporary folder (no ``.venv``, no numba
cache: everything a new user's machine lacks), then times, as whole commands,

- ``make test`` (venv, install, ruff, the suite; target ≤ 6 min);
- ``make evaluate`` in a second fresh clone (venv, install, a cold-cache evaluate; target
  ≤ 4 min), and then again in that clone (warm cache: the default run, target ≤ 60 s).

pip resolves against the same index as the user's (``-c constraints.txt`` pins the CPU torch).
The machine's load average before and after each command goes into the record, since a busy
machine makes every figure larger.

    python benchmarks/bench_fresh_clone.py [--only test|evaluate]

Writes a record to benchmarks/results/ (records.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

from records import write_record

REPO = Path(__file__).resolve().parent.parent
TARGETS_S = {"make test": 360.0, "make evaluate": 240.0, "make evaluate, warm": 60.0}


def _clone(into: Path) -> Path:
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(REPO), str(into)], check=True)
    return into


def _timed(command: list[str], cwd: Path) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "NUMBA_"))}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=cwd, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)  # fmt: skip
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stdout[-4000:]}")
    return {"wall_s": wall, "load_before": load_before, "load_after": os.getloadavg()[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("test", "evaluate"), help="one of the two commands")
    args = parser.parse_args()
    figures: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        if args.only in (None, "test"):
            clone = _clone(Path(tmp) / "for-test")
            figures["make test"] = _timed(["make", "test"], clone)
        if args.only in (None, "evaluate"):
            clone = _clone(Path(tmp) / "for-evaluate")
            figures["make evaluate"] = _timed(["make", "evaluate"], clone)
            figures["make evaluate, warm"] = _timed(["make", "evaluate"], clone)
    for name, row in figures.items():
        row["target_s"] = TARGETS_S[name]
        verdict = "met" if row["wall_s"] <= row["target_s"] else "missed"
        print(f"{name:22s} {row['wall_s']:7.1f} s  (target <= {row['target_s']:.0f} s: "
              f"{verdict}; load {row['load_before']:.1f} -> {row['load_after']:.1f})")
    print(f"record: {write_record('fresh_clone', figures)}")


if __name__ == "__main__":
    main()
