"""The ``checkpoints/`` folder of a run: write a checkpoint, find and verify the latest, and
load it back into a model whose env continues mid-episode.

A checkpoint folder ``step_<timesteps>/`` holds ``model.zip`` (+ ``model.json``), ``env.pkl``
(the whole training VecEnv, mid-episode: plants, base-controller state, seed sequences, noise
generators, and ``VecMonitor``'s episode counters), ``vecnormalize.pkl`` if used,
``replay_buffer.pkl`` for off-policy algorithms, and ``state.pkl`` (the caller's state: random
generator states, evaluation bookkeeping; plus ``VecNormalize``'s running discounted returns,
which its own pickle leaves out). It is written into a temporary folder and renamed; then
``latest.json`` (with a SHA-256 per file) is replaced atomically, so an interruption at any
moment leaves the previous checkpoint valid.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phantom_mmac._io import fsync, to_json, write_json
from phantom_mmac.train.metadata import check_metadata
from phantom_mmac.train.tasks import TaskSpec, TrainError

if TYPE_CHECKING:  # torch and SB3 load only when training starts
    from stable_baselines3.common.base_class import BaseAlgorithm

CHECKPOINT_FILES = ("model.zip", "model.json", "env.pkl", "state.pkl")
TMP_CHECKPOINT_PREFIX = ".tmp-step_"
_MONITOR_COUNTERS = ("episode_returns", "episode_lengths", "episode_count")


class Checkpoints:
    """The ``checkpoints/`` folder of a run (``root``), keeping the last ``keep`` checkpoints."""

    def __init__(self, root: Path, keep: int = 2) -> None:
        self.root = root
        self.keep = keep
        self.pointer = root / "latest.json"

    def save(
        self, model: BaseAlgorithm, metadata: Mapping[str, Any], state: Mapping[str, Any]
    ) -> Path:
        """Write a checkpoint of ``model`` (+ env, replay buffer, ``state``) and point to it."""
        steps = int(model.num_timesteps)
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = self.root / f"{TMP_CHECKPOINT_PREFIX}{steps}-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        try:
            final = self._write(tmp, steps, model, metadata, state)
        except BaseException:  # an interruption or a full disk: no half checkpoint stays
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self._prune(final)
        return final

    def _write(
        self,
        tmp: Path,
        steps: int,
        model: BaseAlgorithm,
        metadata: Mapping[str, Any],
        state: Mapping[str, Any],
    ) -> Path:
        model.save(tmp / "model.zip")
        (tmp / "model.json").write_text(to_json(metadata))
        vecnorm = model.get_vec_normalize_env()
        with open(tmp / "env.pkl", "wb") as f:
            pickle.dump(_monitored_env_state(vecnorm.venv if vecnorm else model.get_env()), f)
        if vecnorm is not None:
            vecnorm.save(tmp / "vecnormalize.pkl")
        if hasattr(model, "replay_buffer"):
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
        # VecNormalize does not pickle its running discounted returns
        returns = None if vecnorm is None else vecnorm.returns.copy()
        with open(tmp / "state.pkl", "wb") as f:
            pickle.dump({**state, "vecnormalize_returns": returns}, f)
        files = sorted(p.name for p in tmp.iterdir())
        for name in files:
            fsync(tmp / name)
        final = self.root / f"step_{steps:012d}"
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        write_json(
            self.pointer,
            {
                "checkpoint": final.name,
                "num_timesteps": steps,
                "sha256": {name: _sha256(final / name) for name in files},
            },
        )
        return final

    def remove_leftovers(self) -> None:
        """Delete the temporary checkpoint folders of killed processes (call it owning the
        run folder: a live writer's folder would go too)."""
        for tmp in self.root.glob(f"{TMP_CHECKPOINT_PREFIX}*"):
            shutil.rmtree(tmp, ignore_errors=True)

    def never_saved(self) -> bool:
        """True if no checkpoint was ever committed here (no pointer, no ``step_*`` folder)."""
        return not self.pointer.exists() and not any(self.root.glob("step_*"))

    def _prune(self, current: Path) -> None:
        folders = sorted(p for p in self.root.glob("step_*") if p.is_dir())
        for old in folders[: -self.keep]:
            if old != current:
                shutil.rmtree(old, ignore_errors=True)

    def latest_steps(self) -> int | None:
        """Timesteps of the latest checkpoint, None if there is none (no verification)."""
        try:
            return int(json.loads(self.pointer.read_text())["num_timesteps"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def latest(self) -> Path:
        """The latest checkpoint folder, verified; TrainError if missing or corrupt."""
        if not self.pointer.is_file():
            raise TrainError(f"no checkpoint in {self.root} (missing {self.pointer.name})")
        try:
            pointer = json.loads(self.pointer.read_text())
            folder = self.root / pointer["checkpoint"]
            digests = dict(pointer["sha256"])
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise TrainError(f"checkpoint pointer {self.pointer} is corrupt: {err}") from None
        for name in CHECKPOINT_FILES:
            if name not in digests:
                raise TrainError(f"checkpoint {folder} is incomplete: no {name}")
        for name, digest in digests.items():
            path = folder / name
            if not path.is_file():
                raise TrainError(f"checkpoint {folder} is missing {name}")
            if _sha256(path) != digest:
                raise TrainError(f"checkpoint {folder} is corrupt: {name} fails its checksum")
        return folder

    def load(
        self, algo_class: type[BaseAlgorithm], device: str, spec: TaskSpec
    ) -> tuple[BaseAlgorithm, dict[str, Any]]:
        """The latest checkpoint (verified) as ``(model, state)``: a model of ``algo_class`` on
        ``device`` whose env continues where it was saved, and the ``state`` given to
        :meth:`save`. TrainError if it is missing, corrupt, or of another task or layout."""
        from stable_baselines3.common.vec_env import VecNormalize

        folder = self.latest()
        try:
            meta = json.loads((folder / "model.json").read_text())
            check_metadata(meta, spec.name, spec.obs_layout, folder / "model.zip")
        except ValueError as err:
            raise TrainError(str(err)) from None
        venv = _monitored_env(_load_pickle(folder / "env.pkl"))
        state = _load_pickle(folder / "state.pkl")
        if (folder / "vecnormalize.pkl").is_file():
            try:
                venv = VecNormalize.load(str(folder / "vecnormalize.pkl"), venv)
            except Exception as err:  # a broken pickle surfaces as any exception type
                raise TrainError(f"cannot load {folder / 'vecnormalize.pkl'}: {err}") from None
            venv.returns = state["vecnormalize_returns"]
        try:
            model = algo_class.load(
                folder / "model.zip", env=venv, device=device, force_reset=False
            )
        except Exception as err:  # zip, pickle or shape errors: the checkpoint is unusable
            raise TrainError(f"cannot load {folder / 'model.zip'}: {err}") from None
        if (folder / "replay_buffer.pkl").is_file():
            try:
                model.load_replay_buffer(folder / "replay_buffer.pkl")
            except Exception as err:
                raise TrainError(f"cannot load {folder / 'replay_buffer.pkl'}: {err}") from None
        # Loading re-seeds the env (SB3 set_random_seed); the restored env must keep its state.
        venv.unwrapped._reset_seeds()
        return model, state


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _monitored_env_state(monitor: Any) -> dict[str, Any]:
    # SB3's VecEnvWrappers do not pickle (they hold a mappingproxy); the task env below does.
    return {
        "env": monitor.venv,
        "monitor": {key: getattr(monitor, key) for key in _MONITOR_COUNTERS},
    }


def _monitored_env(state: Mapping[str, Any]) -> Any:
    from stable_baselines3.common.vec_env import VecMonitor

    monitor = VecMonitor(state["env"])
    for key, value in state["monitor"].items():
        setattr(monitor, key, value)
    return monitor


def _load_pickle(path: Path) -> Any:
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except Exception as err:  # any unpickling failure means the file is not what we wrote
        raise TrainError(f"cannot load {path}: {type(err).__name__}: {err}") from None
