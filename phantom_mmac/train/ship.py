"""Package a finished training run as a shipped agent in ``phantom_mmac/pretrained``.

    python -m phantom_mmac.train.ship RUN_DIR NAME --command "phantom-mmac train ..." \\
        --wall-time SECONDS

writes ``NAME.zip`` (the run's best model), ``NAME.json`` (its metadata) and
``NAME.training.json``: the command, seed, wall time and machine, the package versions, the
resolved config, the learning curve (held-out return and RMS tracking error against
timesteps, with the base controller's return) and the final evaluation. Files are written
atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from phantom_mmac._io import atomic_write, to_json
from phantom_mmac.pretrained import PRETRAINED_DIR

PACKAGE_DATA_MODE = 0o644  # package data: readable by everyone who installs it


def training_record(run_dir: Path, command: str, wall_time: float) -> dict[str, Any]:
    """What a shipped agent's ``.training.json`` holds, read from its run folder."""
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    final = json.loads((run_dir / "final_eval.json").read_text())
    evals = np.load(run_dir / "eval" / "evaluations.npz")
    curve: dict[str, Any] = {
        "timesteps": evals["timesteps"].tolist(),
        "mean_return": evals["results"].mean(axis=1).tolist(),
    }
    rms_file = run_dir / "eval" / "evaluations_tracking_rms.npz"
    if rms_file.is_file():
        curve["tracking_rms"] = np.load(rms_file)["tracking_rms"].tolist()
    if "baseline" in final.get("agents", {}):
        curve["baseline_return"] = final["agents"]["baseline"]["mean_reward"]
    return {
        "command": command,
        "seed": config.get("seed"),
        "wall_time_s": wall_time,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.machine(),
            "cpu_count": os.cpu_count(),
        },
        "versions": json.loads((run_dir / "versions.json").read_text()),
        "config": config,
        "learning_curve": curve,
        "final_eval": final,
    }


def ship(
    run_dir: Path, name: str, command: str, wall_time: float, dest: Path = PRETRAINED_DIR
) -> Path:
    """Copy the best model of ``run_dir`` to ``dest/NAME.*``; returns the model path."""
    best = run_dir / "best" / "model.zip"
    model = best if best.is_file() else run_dir / "model.zip"
    atomic_write(dest / f"{name}.zip", model.read_bytes(), PACKAGE_DATA_MODE)
    atomic_write(dest / f"{name}.json", model.with_suffix(".json").read_bytes(), PACKAGE_DATA_MODE)
    record = to_json(training_record(run_dir, command, wall_time), indent=1)
    atomic_write(dest / f"{name}.training.json", record, PACKAGE_DATA_MODE)
    return dest / f"{name}.zip"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m phantom_mmac.train.ship", description=__doc__)
    p.add_argument("run_dir", type=Path)
    p.add_argument("name")
    p.add_argument("--command", required=True, help="the train command that made the run")
    p.add_argument("--wall-time", type=float, required=True, help="its wall time [s]")
    args = p.parse_args(argv)
    if not (args.run_dir / "final_eval.json").is_file():
        print(f"ship: error: {args.run_dir} is not a finished training run", file=sys.stderr)
        return 2
    print(ship(args.run_dir, args.name, args.command, args.wall_time))
    return 0


if __name__ == "__main__":
    sys.exit(main())
