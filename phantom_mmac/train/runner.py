"""Training runs: the run folder, checkpoints, resume, evaluation (layout in docs/training.md).

```
RUN/
  config.yaml           the resolved configuration (task, algo and every key)
  versions.json         python, platform, package versions, git revision (phantom_mmac._io)
  tensorboard/run_1/    TensorBoard logs (a resumed run continues the same folder)
  checkpoints/          step_<timesteps>/ folders and latest.json, the pointer to the last one
  eval/evaluations.npz  EvalCallback history (held-out seeds)
  best/model.zip        the best model of those evaluations (+ model.json metadata)
  model.zip             the final model (+ model.json)
  final_eval.json       final, best and baseline agents on further held-out seeds
```

What a checkpoint folder holds and how it is written so that an interruption at any moment
leaves the previous one valid: :mod:`phantom_mmac.train.checkpoints`. A temporary folder or
file a killed process left behind is removed when the run folder is next opened. The SB3
arguments come from :mod:`~phantom_mmac.train.sb3_setup`, the saved agents' files from
:mod:`~phantom_mmac.train.agent_files`, ``final_eval.json`` from
:mod:`~phantom_mmac.train.final_eval`.

A process owns its run folder while it works in it (:class:`~phantom_mmac._runtime.FolderLock` on
``RUN/.lock``): a second ``train`` into the same folder is refused before it writes anything.
A run interrupted before its first checkpoint is resumed from step 0 with its saved config.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from phantom_mmac._io import TMP_FILE_PATTERN, atomic_write, provenance, write_json
from phantom_mmac._runtime import FolderError, FolderLock, check_folder, in_use, make_folder
from phantom_mmac.train import config as cfg
from phantom_mmac.train.agent_files import agent_metadata, save_agent
from phantom_mmac.train.checkpoints import Checkpoints
from phantom_mmac.train.final_eval import final_evaluation
from phantom_mmac.train.sb3_setup import (
    algo_kwargs,
    check_algorithm,
    make_vec_env,
    normalized,
    torch_threads,
)
from phantom_mmac.train.tasks import TrainError, get_task

if TYPE_CHECKING:  # torch and SB3 load only when training starts
    from stable_baselines3.common.base_class import BaseAlgorithm


class TrainingRun:
    """One run folder: its task, algorithm and resolved config, and the training loop."""

    def __init__(self, folder: Path, task: str, algo: str, config: Mapping[str, Any]) -> None:
        self.folder = Path(folder)
        self.spec = get_task(task)
        self.algo = algo
        self.config = dict(config)
        self.algo_class = cfg.algorithm_class(algo)
        self.checkpoints = Checkpoints(self.folder / "checkpoints", config["checkpoint"]["keep"])
        self._model: BaseAlgorithm | None = None
        self._lock: FolderLock | None = None

    # ---- ownership -----------------------------------------------------------------------
    def claim(self, flag: str) -> None:
        """Own the run folder (TrainError naming ``flag`` if another process does), then
        remove what killed processes left: temporary files and checkpoint folders."""
        try:
            self._lock = FolderLock(self.folder, flag)
        except FolderError as err:
            raise TrainError(str(err)) from None
        self.checkpoints.remove_leftovers()
        for tmp in self.folder.rglob(TMP_FILE_PATTERN):
            tmp.unlink(missing_ok=True)

    def release(self) -> None:
        """Give the run folder up (:meth:`train` does when it ends, however it ends)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    # ---- creation ------------------------------------------------------------------------
    @classmethod
    def create(
        cls,
        task: str,
        algo: str,
        user_config: str | Path | None,
        overrides: Mapping[str, Any],
        out: str | Path | None,
    ) -> TrainingRun:
        """A new run: checks task/algo compatibility and the config, makes the folder."""
        spec = get_task(task)
        check_algorithm(spec, algo)
        config = cfg.resolve(task, algo, user_config, overrides)
        if out is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            out = Path("runs") / f"{task}-{algo}-seed{config['seed']}-{stamp}"
        folder = Path(out)
        try:
            check_folder(folder, "--out")
        except FolderError as err:
            raise TrainError(str(err)) from None
        _check_unused(folder)
        run = cls(folder, task, algo, config)
        # Built before anything is written (a dry build: SB3 and torch check every argument),
        # so a config the algorithm or the env rejects leaves no half-made run folder behind.
        run._model = run._new_model()
        try:
            created = make_folder(folder, "--out")
        except FolderError as err:
            raise TrainError(str(err)) from None
        try:
            run.claim("--out")
            _check_unused(folder)  # again, owning it: another run may have been faster
            run.write_config()
            write_json(folder / "versions.json", provenance())
        except BaseException:
            run.release()
            if created:  # ours, with at most a config: nothing to resume
                shutil.rmtree(folder, ignore_errors=True)
            raise
        return run

    @classmethod
    def open(cls, folder: str | Path) -> TrainingRun:
        """An existing run folder (for ``--resume``)."""
        folder = Path(folder)
        if not (folder / "config.yaml").is_file():
            raise TrainError(f"{folder} is not a run folder (no config.yaml)")
        data = cfg.read_yaml(folder / "config.yaml")
        identity = data.pop("run", None)
        if not isinstance(identity, dict) or not all(
            isinstance(identity.get(k), str) for k in ("task", "algo")
        ):
            raise TrainError(f"{folder}/config.yaml does not name its run.task and run.algo")
        task, algo = identity["task"], identity["algo"]
        spec = get_task(task)
        check_algorithm(spec, algo)
        saved = folder / "config.yaml"
        config = cfg.validate(data, algo, [cfg.Source(str(saved), data)])
        run = cls(folder, task, algo, config)
        run.claim("--resume")
        return run

    def write_config(self) -> None:
        """Write the run's resolved configuration to ``RUN/config.yaml`` (atomically)."""
        text = cfg.dump({"run": {"task": self.spec.name, "algo": self.algo}, **self.config})
        atomic_write(self.folder / "config.yaml", text)

    # ---- training ------------------------------------------------------------------------
    def train(
        self, resume: bool = False, quiet: bool = False, callbacks: Sequence[Any] = ()
    ) -> dict[str, Any]:
        """Train to ``total_timesteps`` (from the latest checkpoint if ``resume``), save the
        final model, evaluate; returns the final evaluation. ``callbacks``: extra SB3 callbacks.
        A ``KeyboardInterrupt`` (or :class:`~phantom_mmac._runtime.Interrupted`) propagates and
        leaves the last checkpoint as it was; the run folder is released either way."""
        try:
            return self._train(resume, quiet, callbacks)
        finally:
            self.release()

    def _train(self, resume: bool, quiet: bool, callbacks: Sequence[Any]) -> dict[str, Any]:
        from stable_baselines3.common.callbacks import CallbackList

        from phantom_mmac.train.callbacks import (
            CheckpointEvery,
            HeldOutEval,
            OnNewBest,
            ProgressBar,
            set_rng_state,
        )

        c = self.config
        if resume and self.checkpoints.never_saved() and not (self.folder / "model.zip").exists():
            # interrupted before its first checkpoint: start again from step 0 (same config,
            # same seed, so the same run), without what the first attempt's evaluations left
            resume = False
            for name in ("best", "eval"):
                shutil.rmtree(self.folder / name, ignore_errors=True)
        if resume:
            model, state = self._restore()
        else:
            model, state = self._model or self._new_model(), None
        self._model = None
        total = c["total_timesteps"]
        if model.num_timesteps >= total and self._evaluated_at() == model.num_timesteps:
            raise TrainError(
                f"run {self.folder} already has {model.num_timesteps} of {total} timesteps; "
                "pass --timesteps with a larger total to continue it"
            )
        eval_env = normalized(
            make_vec_env(self.spec, c["eval"]["n_envs"], c["env"]), c, training=False
        )
        evaluator = HeldOutEval(
            eval_env,
            seed=c["eval"]["seed"],
            callback_on_new_best=OnNewBest(self._save_best),
            n_eval_episodes=c["eval"]["n_episodes"],
            eval_freq=max(1, c["eval"]["freq"] // model.n_envs) if c["eval"]["freq"] else 0,
            log_path=str(self.folder / "eval"),
            deterministic=c["eval"]["deterministic"],
            verbose=0,
        )

        def save(m: Any) -> None:
            self._save_checkpoint(m, evaluator)

        chain = [CheckpointEvery(c["checkpoint"]["freq"], save), evaluator, *callbacks]
        if not quiet:
            chain.append(ProgressBar(total))
        if state is not None:
            evaluator.restore(state["eval"], model.num_timesteps, model.n_envs)
            # last, so nothing between here and the first rollout draws from the generators
            set_rng_state(model, state["rng"])
        if model.num_timesteps < total:  # else: stopped after its last checkpoint, finish it
            model.learn(
                total - model.num_timesteps,
                callback=CallbackList(chain),
                reset_num_timesteps=not resume,
                tb_log_name="run",
            )
        if self.checkpoints.latest_steps() != model.num_timesteps:
            save(model)
        meta = agent_metadata(self.spec, self.algo, model, c["env"])
        save_agent(self.folder / "model.zip", model, meta)
        result = final_evaluation(
            self.spec,
            self.algo,
            self.algo_class,
            c,
            model,
            meta,
            self.folder / "best" / "model.zip",
        )
        write_json(self.folder / "final_eval.json", result)
        return result

    def _evaluated_at(self) -> int | None:
        """Timesteps of the model ``final_eval.json`` evaluated (None without one)."""
        try:
            return int(json.loads((self.folder / "final_eval.json").read_text())["num_timesteps"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def _new_model(self) -> Any:
        c = self.config
        torch_threads(c["torch_threads"])
        venv = normalized(make_vec_env(self.spec, c["n_envs"], c["env"]), c, training=True)
        policy, kwargs = algo_kwargs(c, int(np.prod(venv.action_space.shape or (1,))))
        try:
            return self.algo_class(
                policy,
                venv,
                seed=c["seed"],
                device=c["device"],
                tensorboard_log=str(self.folder / "tensorboard"),
                verbose=0,
                **kwargs,
            )
        except (TypeError, ValueError, AssertionError, KeyError, RuntimeError) as err:
            # RuntimeError: torch refusing a layer, e.g. a net_arch width < 1
            raise TrainError(f"config algo: {type(err).__name__}: {err}") from None
        except MemoryError:  # e.g. a replay buffer_size SB3 allocates at once
            message = "config algo: not enough memory for the model and its buffers"
            raise TrainError(message) from None

    def _save_checkpoint(self, model: BaseAlgorithm, evaluator: Any) -> None:
        from phantom_mmac.train.callbacks import rng_state

        state = {
            "num_timesteps": int(model.num_timesteps),
            "rng": rng_state(model),
            "eval": evaluator.state(),
        }
        meta = agent_metadata(self.spec, self.algo, model, self.config["env"])
        self.checkpoints.save(model, meta, state)

    def _save_best(self, model: BaseAlgorithm, mean_reward: float) -> None:
        meta = agent_metadata(self.spec, self.algo, model, self.config["env"])
        meta["eval_mean_reward"] = mean_reward
        (self.folder / "best").mkdir(exist_ok=True)
        save_agent(self.folder / "best" / "model.zip", model, meta)

    def _restore(self) -> tuple[BaseAlgorithm, dict[str, Any]]:
        torch_threads(self.config["torch_threads"])
        model, state = self.checkpoints.load(self.algo_class, self.config["device"], self.spec)
        model.tensorboard_log = str(self.folder / "tensorboard")
        return model, state


def _check_unused(folder: Path) -> None:
    """TrainError if ``folder`` holds anything but its lock file: another run's files, or a
    run another process is working in."""
    if folder.is_dir() and any(p.name != FolderLock.NAME for p in folder.iterdir()):
        owner = FolderLock.owner(folder)
        if owner is not None:
            raise TrainError(in_use(folder, "--out", owner))
        raise TrainError(f"run folder {folder} exists and is not empty (use --resume {folder})")
