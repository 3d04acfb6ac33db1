"""Agents trained with this repository's own ``phantom-mmac train`` and its default configs,
shipped so that ``phantom-mmac evaluate`` compares learned and fixed policies out of the box.

Each agent ``NAME`` is three files here: ``NAME.zip`` (the Stable-Baselines3 model),
``NAME.json`` (the metadata :func:`phantom_mmac.train.agents.load_learned_policy` checks)
and ``NAME.training.json`` (how it was made: command, seed, wall time, machine, versions, and
its learning curve on held-out plants). Loading a model unpickles data; these files are part
of the package, which is what makes loading them acceptable.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

PRETRAINED_DIR = Path(__file__).parent
#: file stem of each shipped agent -> its learned-policy kind
SHIPPED: dict[str, str] = {
    "residual_sac": "residual",  # SAC residual on mm_instant (Theorem 2)
    "residual_sac_ofb": "residual",  # SAC residual on mm_instant_ofb (Theorem 3)
    "switching_dqn": "switching",  # DQN choosing Algorithm 2's resets on mm_instant_ofb
    "switching_dqn_sf": "switching",  # the same on mm_instant (state feedback)
}


def rl_available() -> bool:
    """True when the ``rl`` extra (torch and Stable-Baselines3) is installed."""
    return all(importlib.util.find_spec(m) is not None for m in ("torch", "stable_baselines3"))


def shipped_agents() -> list[tuple[str, Path]]:
    """``(kind, model path)`` of every shipped agent whose files are present."""
    out = []
    for stem, kind in SHIPPED.items():
        model = PRETRAINED_DIR / f"{stem}.zip"
        if model.is_file() and model.with_suffix(".json").is_file():
            out.append((kind, model))
    return out


def training_record(model_path: str | Path) -> dict[str, Any] | None:
    """The ``.training.json`` beside a model (None if there is none)."""
    model = Path(model_path)
    record = model.with_name(model.stem + ".training.json")
    return json.loads(record.read_text()) if record.is_file() else None
