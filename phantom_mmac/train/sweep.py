"""``phantom-mmac sweep``: an Optuna study over the ``train`` command's config keys.

    phantom-mmac sweep --config FILE.yaml --trials N [--storage URL] [--timesteps N]
                       [--out DIR] [--scheduler ADDRESS [--workers K]] [--quiet]

The sweep file (:mod:`phantom_mmac.train.sweep_config`) holds the base training config, the
search space and the objective. Each trial is a ``train`` run (:meth:`TrainingRun.create` and
:meth:`TrainingRun.train`, nothing reimplemented) into its own folder of the sweep folder::

    SWEEP/
      study.db             the Optuna storage (default; --storage: any Optuna RDB URL)
      sweep.json           the study's name and storage, and the checked sweep definition
      trials/0003.yaml     trial 3's train config overlay: phantom-mmac train --config it
      trials/0003/         trial 3's run folder (config.yaml, model.zip, final_eval.json, ...)
      trials.csv           one row per trial (floats exact), trials.md (the same, best in bold)
      objective.png        the objective over trials and the best so far

``--trials N`` is the number of finished trials the study should have: re-running the same
command continues a stopped study (``load_if_exists``) up to N, a larger N adds trials. The
sampler of trial k is seeded ``sampler.seed + k``, so a sweep run in one go and one stopped and
resumed draw the same parameters. Only the process running the sweep talks to the storage
(Optuna's ask/tell): with ``--scheduler`` the trials run on Dask workers, one trial per worker
(one torch thread), and only their results come back.

Exit status: 0 done (also when a trial failed: it is recorded as FAIL with its error); 2 bad
input, before anything runs, one line; 1 the cluster's scheduler went away; 130/143 on
SIGINT/SIGTERM. When stopped, the finished trials stay in the storage, the running ones are
marked FAIL (``failure: interrupted``; they do not count) and one line says how to continue.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import shlex
import shutil
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from phantom_mmac._io import atomic_write, write_json
from phantom_mmac._runtime import (
    FolderError,
    FolderLock,
    Interrupted,
    check_folder,
    make_folder,
    stop_on_signals,
)
from phantom_mmac._validate import integer
from phantom_mmac.cluster import ClusterError, SchedulerLost, add_scheduler_arguments
from phantom_mmac.train import config as cfg
from phantom_mmac.train.sweep_config import load_sweep
from phantom_mmac.train.sweep_report import best_row, write_report
from phantom_mmac.train.sweep_study import (
    COUNTED_FAILURE,
    counted,
    fail_stale,
    make_sampler,
    masked,
    next_slot,
    open_study,
    requeue,
    trial_rows,
)
from phantom_mmac.train.tasks import TrainError

PROG = "phantom-mmac sweep"
DESCRIPTION = "An Optuna study over the train command's config keys (see docs/sweeps.md)."
TRIALS = "trials"
#: how often Dask re-runs a trial whose worker died
RETRIES = 1
#: s between looks at the cluster's workers while trials run (a new worker gets a trial)
POLL = 5.0
#: s without any worker after which the sweep stops (exit 1) instead of waiting for one
NO_WORKER_TIMEOUT = 120.0


def add_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``sweep`` sub-parser, added to the ``phantom-mmac`` command's ``commands`` (with the
    cluster's ``--scheduler`` and TLS options)."""
    parser = commands.add_parser("sweep", help=DESCRIPTION, description=DESCRIPTION)
    parser.add_argument("--config", required=True, metavar="FILE.yaml", help="the sweep file")
    parser.add_argument(
        "--trials",
        required=True,
        type=int,
        metavar="N",
        help="finished trials the study should have",
    )
    parser.add_argument(
        "--storage", metavar="URL", help="Optuna RDB URL (default sqlite:///SWEEP/study.db)"
    )
    parser.add_argument("--timesteps", type=int, metavar="N", help="total_timesteps of every trial")
    parser.add_argument("--out", metavar="DIR", help="sweep folder (default sweeps/<study>)")
    parser.add_argument(
        "--workers", type=int, metavar="K", help="with --scheduler local: worker processes (2)"
    )
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_scheduler_arguments(parser)
    parser.set_defaults(handler=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the parsed command; the exit status (module docstring)."""
    sweeper: _Sweeper | None = None
    try:
        with stop_on_signals() as stopper:
            sweeper = _Sweeper(args, stopper)
            with sweeper.client() as client:  # an unreachable cluster: exit 2, nothing made
                sweeper.open()
                return sweeper.run(client)
    except (TrainError, ClusterError) as err:  # found before any trial runs
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except SchedulerLost as err:
        assert sweeper is not None
        print(f"{PROG}: {err}; {sweeper.continue_hint()}", file=sys.stderr)
        return err.status
    except (Interrupted, KeyboardInterrupt) as stop:
        name = str(stop) if isinstance(stop, Interrupted) else "SIGINT"
        status = stop.status if isinstance(stop, Interrupted) else 130
        if sweeper is None or not sweeper.started:
            print(f"{PROG}: interrupted by {name} before any trial ran", file=sys.stderr)
        else:
            print(f"{PROG}: interrupted by {name}; {sweeper.continue_hint()}", file=sys.stderr)
        return status
    finally:
        if sweeper is not None:
            sweeper.close()


# --------------------------------------------------------------------------------------------
# One trial: a train run (runs in this process or on a Dask worker).
# --------------------------------------------------------------------------------------------
def run_trial(task: str, algo: str, overlay: Mapping[str, Any], folder: str) -> dict[str, Any]:
    """Train one trial into ``folder`` with the train config overlay ``overlay`` (written
    next to it as ``<folder>.yaml``); returns ``{"final_eval": final_eval.json, "seconds":
    wall time}``. A folder an earlier attempt of the same trial left (a worker that died) is
    removed first, unless a live process still owns it."""
    from phantom_mmac.train.runner import TrainingRun

    path = Path(folder)
    if path.exists():
        owner = FolderLock.owner(path)
        if owner is not None:
            raise TrainError(f"trial folder {path} is in use by process {owner}")
        shutil.rmtree(path)
    overlay_file = path.with_suffix(".yaml")
    atomic_write(overlay_file, cfg.dump(overlay))
    start = time.perf_counter()
    result = TrainingRun.create(task, algo, overlay_file, {}, path).train(quiet=True)
    return {"final_eval": result, "seconds": time.perf_counter() - start}


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}"


class _Sweeper:
    """One invocation: checks everything, opens the study, runs the missing trials."""

    def __init__(self, args: argparse.Namespace, stopper: Any) -> None:
        self.args = args
        # signals wait while the storage is told something (a trial is never left RUNNING
        # half-registered); they land while a trial trains
        self.deferred = stopper.deferred
        self.started = False
        self.lock: FolderLock | None = None
        self.running: dict[int, Any] = {}  # trial number -> optuna Trial
        for module, extra in (("optuna", "sweep"), ("torch", "rl"), ("stable_baselines3", "rl")):
            if importlib.util.find_spec(module) is None:
                raise TrainError(
                    f"needs the '{extra}' extra (pip install 'phantom-mmac[{extra}]'): no {module}"
                )
        try:
            self.n_trials = integer("--trials", args.trials)
            if args.timesteps is not None:
                integer("--timesteps", args.timesteps)
            if args.workers is not None:
                integer("--workers", args.workers)
        except ValueError as err:
            raise TrainError(str(err)) from None
        if args.workers is not None and args.scheduler != "local":
            raise TrainError("--workers goes with --scheduler local")
        self.sweep = load_sweep(args.config, args.timesteps)
        if args.scheduler and self.sweep.torch_threads != 1:
            raise TrainError(
                f"config torch_threads is {self.sweep.torch_threads}: with --scheduler every "
                "trial runs on one worker with one torch thread (set it to 1)"
            )
        self.folder = Path(args.out or Path("sweeps") / self.sweep.study_name).absolute()
        self.url = args.storage or f"sqlite:///{self.folder / 'study.db'}"
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        # a bad URL is refused before the folder is made (the default one lies in it)
        self.storage = self._open_storage() if args.storage else None

    def open(self) -> None:
        """Claim the sweep folder, open the storage and the study (checked against this
        sweep file)."""
        self._claim_folder()
        if self.storage is None:
            self.storage = self._open_storage()
        self.study = self._open_study()

    # ---- set-up ------------------------------------------------------------------------
    def _open_storage(self) -> Any:
        import optuna

        try:
            shown = masked(self.url)
        except ValueError:
            raise TrainError(f"--storage {self.url!r}: not a database URL") from None
        try:
            return optuna.storages.RDBStorage(self.url)
        except Exception as err:  # no driver, unreachable server, unwritable file, ...
            raise TrainError(f"--storage {shown}: {_one_line(err)}") from None

    def _claim_folder(self) -> None:
        try:
            check_folder(self.folder, "--out")
            make_folder(self.folder, "--out")
            self.lock = FolderLock(self.folder, "--out")
        except FolderError as err:
            raise TrainError(str(err)) from None
        record = self.folder / "sweep.json"
        mine = {"study_name": self.sweep.study_name, "storage": masked(self.url)}
        if record.is_file():
            try:
                known = json.loads(record.read_text())
                owner = {k: known[k] for k in mine}
            except (OSError, ValueError, KeyError, TypeError):
                raise TrainError(f"--out {self.folder}: sweep.json is unreadable") from None
            if owner != mine:
                raise TrainError(
                    f"--out {self.folder} holds study {owner['study_name']!r} in "
                    f"{owner['storage']}; pass that --storage and study, or another --out"
                )
        elif (self.folder / TRIALS).is_dir() and any((self.folder / TRIALS).iterdir()):
            raise TrainError(f"--out {self.folder} holds trial folders but no sweep.json")

    def _open_study(self) -> Any:
        study = open_study(self.storage, self.sweep, masked(self.url))
        record = {
            "study_name": self.sweep.study_name,
            "storage": masked(self.url),
            "config": str(self.args.config),
            "sweep": study.user_attrs["sweep"],
        }
        write_json(self.folder / "sweep.json", record)
        return study

    def close(self) -> None:
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    # ---- bookkeeping ---------------------------------------------------------------------
    def done(self) -> int:
        return counted(self.study)

    def report(self) -> list[dict[str, Any]]:
        rows = trial_rows(self.study, self.sweep, self.folder)
        write_report(
            self.folder,
            rows,
            [p.path for p in self.sweep.params],
            self.sweep.metric,
            self.sweep.direction,
        )
        return rows

    def continue_hint(self) -> str:
        """Where the finished trials are and the command that continues the study."""
        a = self.args
        words = [
            *PROG.split(),
            "--config",
            str(a.config),
            "--trials",
            str(self.n_trials),
            "--storage",
            masked(self.url),
            "--out",
            str(self.folder),
        ]
        for flag, value in (
            ("--timesteps", a.timesteps),
            ("--scheduler", a.scheduler),
            ("--workers", a.workers),
        ):
            if value is not None:
                words += [flag, str(value)]
        for flag in ("tls_ca_file", "tls_cert", "tls_key"):
            if getattr(a, flag, None) is not None:
                words += ["--" + flag.replace("_", "-"), str(getattr(a, flag))]
        if a.quiet:
            words.append("--quiet")
        return (
            f"{self.done()} of {self.n_trials} trials done, kept in {masked(self.url)}; "
            f"continue with: {shlex.join(words)}"
        )

    def say(self, text: str) -> None:
        if not self.args.quiet:
            print(text, file=sys.stderr)

    # ---- trials --------------------------------------------------------------------------
    def ask(self) -> tuple[Any, dict[str, Any], Path]:
        """A new trial, its train config overlay and run folder."""
        with self.deferred():
            fresh = next_slot(self.study)
            self.study.sampler = make_sampler(self.sweep, fresh)
            trial = self.study.ask()  # an enqueued retry first, with its parameters and slot
            self.running[trial.number] = trial
            slot = trial.user_attrs.get("slot", fresh)
            values = {p.path: p.suggest(trial) for p in self.sweep.params}
            overlay = self.sweep.trial_config(values, slot)
            folder = self.folder / TRIALS / f"{trial.number:04d}"
            for key, value in (
                ("sweep_folder", str(self.folder)),
                ("run", str(folder)),
                ("slot", slot),
                ("train_seed", overlay["seed"]),
            ):
                trial.set_user_attr(key, value)
        return trial, overlay, folder

    def finish(self, trial: Any, result: Mapping[str, Any] | None, error: str | None) -> None:
        """Tell the storage how ``trial`` ended: its objective, or FAIL with ``error``."""
        with self.deferred():
            self._finish(trial, result, error)

    def _finish(self, trial: Any, result: Mapping[str, Any] | None, error: str | None) -> None:
        import math

        from optuna.trial import TrialState

        value = None
        if result is not None:
            trial.set_user_attr("seconds", float(result["seconds"]))
            try:
                value = self.sweep.objective(result["final_eval"])
            except KeyError as err:
                error = f"final_eval.json has no {err} for {self.sweep.metric}"
            else:
                if not math.isfinite(value):
                    error, value = f"{self.sweep.metric} is {value}", None
        if value is None:
            trial.set_user_attr("failure", COUNTED_FAILURE)
            trial.set_user_attr("error", error)
            self.study.tell(trial, state=TrialState.FAIL)
        else:
            self.study.tell(trial, value)
        del self.running[trial.number]
        rows = self.report()
        best = best_row(rows, self.sweep.direction)
        tail = "" if best is None else f"; best: trial {best['trial']} ({best['value']:.6g})"
        head = f"trial {trial.number} ({self.done()}/{self.n_trials})"
        if value is None:
            self.say(f"{head}: failed: {error}{tail}")
        else:
            self.say(
                f"{head}: {self.sweep.metric} = {value:.6g} in {result['seconds']:.1f} s{tail}"
            )

    def interrupt_running(self) -> None:
        """The trials still running: FAIL with ``failure: interrupted`` (they do not count)."""
        from optuna.trial import TrialState

        with self.deferred():
            for trial in list(self.running.values()):
                trial.set_user_attr("failure", "interrupted")
                self.study.tell(trial, state=TrialState.FAIL)
            self.running.clear()
            self.report()

    def run(self, client: Any) -> int:
        """The missing trials, here (``client`` None) or on the cluster of ``client``."""
        with self.deferred():
            fail_stale(self.study, self.folder)
            requeue(self.study, self.folder)
        missing = self.n_trials - self.done()
        where = f"on {self.args.scheduler}" if self.args.scheduler else "in this process"
        self.say(
            f"study {self.sweep.study_name!r} in {masked(self.url)}: {self.done()} of "
            f"{self.n_trials} trials done; running {max(missing, 0)} more {where}"
        )
        if missing > 0:
            with self._trials_interrupted():
                if client is None:
                    self._here(missing)
                else:
                    self._on_cluster(client, missing)
        rows = self.report()
        best = best_row(rows, self.sweep.direction)
        if best is not None:
            self.say(
                f"best: trial {best['trial']}, {self.sweep.metric} = {best['value']:.6g}; "
                f"table: {self.folder / 'trials.md'}"
            )
        return 0

    @contextlib.contextmanager
    def client(self) -> Iterator[Any]:
        """The Dask client of ``--scheduler`` (ClusterError, exit 2, if it cannot be reached:
        before any trial starts), None without it."""
        if not self.args.scheduler:
            yield None
            return
        from phantom_mmac.cluster import open_client

        workers = {} if self.args.workers is None else {"n_workers": self.args.workers}
        with open_client(self.args.scheduler, security_args=self.args, **workers) as client:
            yield client

    @contextlib.contextmanager
    def _trials_interrupted(self) -> Iterator[None]:
        self.started = True
        try:
            yield
        except BaseException:
            self.interrupt_running()
            raise

    def _here(self, missing: int) -> None:
        for _ in range(missing):
            trial, overlay, folder = self.ask()
            try:
                result = run_trial(self.sweep.task, self.sweep.algo, overlay, str(folder))
            except Exception as err:  # the trial fails, the sweep goes on
                self.finish(trial, None, _one_line(err))
            else:
                self.finish(trial, result, None)

    def _on_cluster(self, client: Any, missing: int) -> None:
        """The trials on the cluster's workers, one per worker at a time (each submitted to an
        idle worker; elsewhere only if that one dies), told to the storage as they finish.
        Every :data:`POLL` s a worker that joined gets a trial; SchedulerLost if the scheduler
        goes away, or no worker is left for :data:`NO_WORKER_TIMEOUT` s."""
        import distributed

        from phantom_mmac.cluster import scheduler_lost

        busy: dict[Any, tuple[Any, str]] = {}  # future -> (trial, worker address)
        to_start = missing
        seen_worker = time.monotonic()

        def fill() -> None:
            nonlocal to_start
            taken = {w for _, w in busy.values()}
            for address in sorted(client.nthreads()):
                if to_start == 0:
                    return
                if address in taken:
                    continue
                trial, overlay, folder = self.ask()
                future = client.submit(
                    run_trial,
                    self.sweep.task,
                    self.sweep.algo,
                    overlay,
                    str(folder),
                    key=f"sweep-{self.sweep.study_name}-trial-{trial.number}",
                    pure=False,
                    retries=RETRIES,
                    workers=[address],
                    allow_other_workers=True,
                )
                busy[future] = (trial, address)
                to_start -= 1

        lost = f"--scheduler {self.args.scheduler}"
        fill()
        while busy or to_start:
            finished: set[Any] = set()
            if not busy:  # no worker yet (or any more): look again later
                time.sleep(POLL)
            else:
                with contextlib.suppress(TimeoutError):  # none finished within POLL s
                    finished, _ = distributed.wait(
                        list(busy), timeout=POLL, return_when="FIRST_COMPLETED"
                    )
            if client.nthreads():
                seen_worker = time.monotonic()
            elif time.monotonic() - seen_worker > NO_WORKER_TIMEOUT:
                raise SchedulerLost(f"{lost}: no worker for {NO_WORKER_TIMEOUT:g} s")
            for future in finished:
                trial, _ = busy.pop(future)
                try:
                    result = future.result()
                except Exception as err:
                    if scheduler_lost(err):
                        raise SchedulerLost(f"{lost}: the scheduler went away") from None
                    self.finish(trial, None, _one_line(err))
                else:
                    self.finish(trial, result, None)
            fill()
