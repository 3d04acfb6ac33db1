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

A checkpoint folder holds ``model.zip`` (+ ``model.json``), ``env.pkl`` (the whole training
VecEnv, mid-episode: plants, base-controller state, seed sequences, noise generators),
``vecnormalize.pkl`` if used, ``replay_buffer.pkl`` for off-policy algorithms, and
``state.pkl`` (random generator states, evaluation bookkeeping). It is written into a
temporary folder and renamed; then ``latest.json`` (with a SHA-256 per file) is replaced
atomically. An interruption at any moment leaves the previous checkpoint valid; a temporary
folder or file a killed process left behind is removed when the folder is next opened.

A process owns its run folder while it works in it (:class:`~phantom_mmac.cli.FolderLock` on
``RUN/.lock``): a second ``train`` into the same folder is refused before it writes anything.
A run interrupted before its first checkpoint is resumed from step 0 with its saved config.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from phantom_mmac._io import (
    TMP_FILE_PATTERN,
    atomic_write,
    fsync,
    provenance,
    to_json,
    write_json,
)
from phantom_mmac.cli import FolderError, FolderLock, check_folder, in_use, make_folder
from phantom_mmac.train import config as cfg
from phantom_mmac.train.metadata import (
    METADATA_FORMAT,
    METADATA_VERSION,
    PolicyPredictor,
    check_metadata,
    metadata_path,
    normalize_observation,
)
from phantom_mmac.train.tasks import TaskSpec, TrainError, get_task

if TYPE_CHECKING:  # torch and SB3 load only when training starts
    from stable_baselines3.common.base_class import BaseAlgorithm

CHECKPOINT_FILES = ("model.zip", "model.json", "env.pkl", "state.pkl")
TMP_CHECKPOINT_PREFIX = ".tmp-step_"
_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu", "gelu")


# --------------------------------------------------------------------------------------------
# Files.
# --------------------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# Environments, models, metadata.
# --------------------------------------------------------------------------------------------
def make_vec_env(spec: TaskSpec, n_envs: int, env_kwargs: Mapping[str, Any]) -> Any:
    """The task over ``n_envs`` plants as SB3 VecEnv, with ``VecMonitor`` (episode stats)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from phantom_mmac.train.vec_env import TaskVecEnv

    try:
        task = spec.make_task(n_envs, **env_kwargs)
    except (TypeError, ValueError) as err:
        raise TrainError(f"config env: {err}") from None
    except MemoryError:
        raise TrainError(f"not enough memory for {n_envs} simulated plants (n_envs)") from None
    return VecMonitor(TaskVecEnv(task))


def normalized(venv: Any, config: Mapping[str, Any], training: bool) -> Any:
    """``venv`` wrapped in ``VecNormalize`` as the config's ``normalize`` says (as is if null);
    an evaluation env (``training=False``) neither updates statistics nor scales rewards."""
    norm = config["normalize"]
    if norm is None:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(
        venv,
        training=training,
        norm_obs=norm["norm_obs"],
        norm_reward=norm["norm_reward"] and training,
        clip_obs=norm["clip_obs"],
        clip_reward=norm["clip_reward"],
        gamma=config["algo"].get("gamma", 0.99),
    )


def algo_kwargs(config: Mapping[str, Any], action_dim: int) -> tuple[str, dict[str, Any]]:
    """``(policy, constructor kwargs)`` from the config's ``algo`` section: the YAML-only forms
    (``action_noise_sigma``, an ``activation_fn`` by name) turned into SB3 objects."""
    kwargs = dict(config["algo"])
    policy = kwargs.pop("policy", "MlpPolicy")
    sigma = kwargs.pop("action_noise_sigma", None)
    if sigma:
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(action_dim), np.full(action_dim, sigma))
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    if isinstance(policy_kwargs.get("activation_fn"), str):
        import torch

        name = policy_kwargs["activation_fn"]
        if name not in _ACTIVATIONS:
            raise TrainError(
                f"config algo.policy_kwargs.activation_fn must be one of {list(_ACTIVATIONS)}, "
                f"got {name!r}"
            )
        classes = {"leaky_relu": "LeakyReLU", "silu": "SiLU", "gelu": "GELU", "elu": "ELU"}
        policy_kwargs["activation_fn"] = getattr(torch.nn, classes.get(name, name.capitalize()))
        kwargs["policy_kwargs"] = policy_kwargs
    return policy, kwargs


def agent_metadata(
    spec: TaskSpec, algo: str, model: BaseAlgorithm, env_kwargs: Mapping[str, Any]
) -> dict[str, Any]:
    """The ``model.json`` of a saved agent (see :mod:`phantom_mmac.train.metadata`)."""
    venv = model.get_env()
    vecnorm = model.get_vec_normalize_env()
    normalization = None
    if vecnorm is not None and vecnorm.norm_obs:
        normalization = {
            "mean": vecnorm.obs_rms.mean,
            "var": vecnorm.obs_rms.var,
            "clip_obs": vecnorm.clip_obs,
            "epsilon": vecnorm.epsilon,
        }
    return {
        "format": METADATA_FORMAT,
        "format_version": METADATA_VERSION,
        "task": spec.name,
        "obs_layout": spec.obs_layout,
        **venv.unwrapped.task.metadata(),
        "algo": algo,
        "env": dict(env_kwargs),
        "obs_normalization": normalization,
        "num_timesteps": int(model.num_timesteps),
    }


def save_agent(path: Path, model: BaseAlgorithm, metadata: Mapping[str, Any]) -> None:
    """``path`` (a ``.zip``) and its ``.json`` metadata, each written atomically."""
    atomic_write(path, lambda p: model.save(p))
    write_json(metadata_path(path), dict(metadata))


# --------------------------------------------------------------------------------------------
# Checkpoints.
# --------------------------------------------------------------------------------------------
class Checkpoints:
    """The ``checkpoints/`` folder of a run: save one, find and verify the latest."""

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
        self, tmp: Path, steps: int, model: BaseAlgorithm, metadata: Mapping[str, Any], state: Any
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
        with open(tmp / "state.pkl", "wb") as f:
            pickle.dump(dict(state), f)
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


_MONITOR_COUNTERS = ("episode_returns", "episode_lengths", "episode_count")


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


# --------------------------------------------------------------------------------------------
# Evaluation.
# --------------------------------------------------------------------------------------------
def evaluate(predict: Callable[[np.ndarray], np.ndarray], venv: Any, seed: int) -> dict[str, Any]:
    """One episode per env of ``venv`` (seeded ``seed + j``) under ``predict(obs) -> actions``:
    returns, lengths and the RMS of the true tracking error per joint [rad]."""
    n = venv.num_envs
    venv.seed(seed)
    obs = venv.reset()
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=np.int64)
    squared = np.zeros((n, 3))
    running = np.ones(n, dtype=bool)
    while running.any():
        obs, rewards, dones, infos = venv.step(predict(obs))
        for i in np.flatnonzero(running):
            returns[i] += rewards[i]
            lengths[i] += 1
            error = infos[i].get("tracking_error")
            if error is not None:
                squared[i] += np.square(error)
        running &= ~dones
    rms = np.sqrt(squared / lengths[:, None])
    return {
        "mean_reward": float(returns.mean()),
        "std_reward": float(returns.std()),
        "episode_rewards": returns.tolist(),
        "episode_lengths": lengths.tolist(),
        "tracking_rms_rad": rms.mean(axis=0).tolist(),
    }


def _model_predict(
    model: PolicyPredictor, metadata: Mapping[str, Any]
) -> Callable[[np.ndarray], np.ndarray]:
    normalization = metadata.get("obs_normalization")

    def predict(obs: np.ndarray) -> np.ndarray:
        return model.predict(normalize_observation(obs, normalization), deterministic=True)[0]

    return predict


# --------------------------------------------------------------------------------------------
# Runs.
# --------------------------------------------------------------------------------------------
class Run:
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
    ) -> Run:
        """A new run: checks task/algo compatibility and the config, makes the folder."""
        spec = get_task(task)
        check_algorithm(spec, algo)
        config = cfg.resolve(
            task, algo, cfg.algorithm_class(algo), user_config, overrides, spec.env_defaults()
        )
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
    def open(cls, folder: str | Path) -> Run:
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
        config = cfg.validate(data, cfg.algorithm_class(algo), algo, spec.env_defaults())
        run = cls(folder, task, algo, config)
        run.claim("--resume")
        return run

    def write_config(self) -> None:
        text = cfg.dump({"run": {"task": self.spec.name, "algo": self.algo}, **self.config})
        atomic_write(self.folder / "config.yaml", text)

    # ---- training ------------------------------------------------------------------------
    def train(
        self, resume: bool = False, quiet: bool = False, callbacks: Sequence[Any] = ()
    ) -> dict[str, Any]:
        """Train to ``total_timesteps`` (from the latest checkpoint if ``resume``), save the
        final model, evaluate; returns the final evaluation. ``callbacks``: extra SB3 callbacks.
        A ``KeyboardInterrupt`` (or :class:`~phantom_mmac.cli.Interrupted`) propagates and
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
        result = self._final_evaluation(model, meta)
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

        vecnorm = model.get_vec_normalize_env()
        state = {
            "num_timesteps": int(model.num_timesteps),
            "rng": rng_state(model),
            "eval": evaluator.state(),
            # VecNormalize does not pickle its running discounted returns
            "vecnormalize_returns": None if vecnorm is None else vecnorm.returns.copy(),
        }
        meta = agent_metadata(self.spec, self.algo, model, self.config["env"])
        self.checkpoints.save(model, meta, state)

    def _save_best(self, model: BaseAlgorithm, mean_reward: float) -> None:
        meta = agent_metadata(self.spec, self.algo, model, self.config["env"])
        meta["eval_mean_reward"] = mean_reward
        (self.folder / "best").mkdir(exist_ok=True)
        save_agent(self.folder / "best" / "model.zip", model, meta)

    def _restore(self) -> tuple[Any, dict[str, Any]]:
        from stable_baselines3.common.vec_env import VecNormalize

        torch_threads(self.config["torch_threads"])
        folder = self.checkpoints.latest()
        try:
            meta = json.loads((folder / "model.json").read_text())
            check_metadata(meta, self.spec.name, self.spec.obs_layout, folder / "model.zip")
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
            model = self.algo_class.load(
                folder / "model.zip", env=venv, device=self.config["device"], force_reset=False
            )
        except Exception as err:  # zip, pickle or shape errors: the checkpoint is unusable
            raise TrainError(f"cannot load {folder / 'model.zip'}: {err}") from None
        if (folder / "replay_buffer.pkl").is_file():
            try:
                model.load_replay_buffer(folder / "replay_buffer.pkl")
            except Exception as err:
                raise TrainError(f"cannot load {folder / 'replay_buffer.pkl'}: {err}") from None
        model.tensorboard_log = str(self.folder / "tensorboard")
        # Loading re-seeds the env (SB3 set_random_seed); the restored env must keep its state.
        venv.unwrapped._reset_seeds()
        return model, state

    def _final_evaluation(self, model: BaseAlgorithm, meta: Mapping[str, Any]) -> dict[str, Any]:
        c = self.config
        fe = c["final_eval"]
        result: dict[str, Any] = {
            "task": self.spec.name,
            "algo": self.algo,
            "num_timesteps": int(model.num_timesteps),
            "seeds": [fe["seed"] + j for j in range(fe["n_episodes"])],
            "agents": {},
        }
        if fe["n_episodes"] == 0:
            return result
        venv = make_vec_env(self.spec, fe["n_episodes"], c["env"])
        agents: dict[str, Callable] = {"final": _model_predict(model, meta)}
        best = self.folder / "best" / "model.zip"
        if best.is_file():
            best_meta = json.loads(best.with_suffix(".json").read_text())
            best_model = self.algo_class.load(best, device=c["device"])
            agents["best"] = _model_predict(best_model, best_meta)
        if self.spec.baseline_action is not None:
            n = fe["n_episodes"]
            agents["baseline"] = lambda obs: self.spec.baseline_action(n)
            result["baseline"] = self.spec.baseline_name
        for name, predict in agents.items():
            result["agents"][name] = evaluate(predict, venv, fe["seed"])
        return result


def _check_unused(folder: Path) -> None:
    """TrainError if ``folder`` holds anything but its lock file: another run's files, or a
    run another process is working in."""
    if folder.is_dir() and any(p.name != FolderLock.NAME for p in folder.iterdir()):
        owner = FolderLock.owner(folder)
        if owner is not None:
            raise TrainError(in_use(folder, "--out", owner))
        raise TrainError(f"run folder {folder} exists and is not empty (use --resume {folder})")


def torch_threads(n: int) -> None:
    """Let torch use ``n`` threads (the config's ``torch_threads``)."""
    import torch

    torch.set_num_threads(n)


def check_algorithm(spec: TaskSpec, algo: str) -> None:
    """TrainError unless ``algo`` is known and suits the task's action space."""
    if algo not in cfg.ALGORITHMS:
        raise TrainError(f"unknown algorithm {algo!r}; known: {', '.join(cfg.ALGORITHMS)}")
    if algo in cfg.DISCRETE_ONLY and not spec.discrete:
        raise TrainError(
            f"algorithm {algo!r} needs a discrete action space; task {spec.name!r} is continuous"
        )
    if algo in cfg.CONTINUOUS_ONLY and spec.discrete:
        raise TrainError(
            f"algorithm {algo!r} needs a continuous action space; task {spec.name!r} is discrete"
        )
