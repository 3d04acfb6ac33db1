"""``phantom-mmac train``: train an RL agent on a task; ``python -m phantom_mmac.train`` too.

    phantom-mmac train --task residual --algo sac [--timesteps N] [--n-envs K] [--seed S]
                       [--config FILE.yaml] [--out DIR] [--quiet]
    phantom-mmac train --resume RUN_DIR [--timesteps N] [--quiet]

Bad input (unknown task, algorithm or config key, a wrong-typed value or one SB3 rejects, a
missing or corrupt checkpoint, a model of another task or layout, an output folder that is a
file, unwritable, or in use by another run) prints one line and exits with status 2 before
training starts. SIGINT/SIGTERM exit with 130/143, leave the last checkpoint intact and print
the command that continues the run. See docs/training.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import shlex
import sys
from pathlib import Path

from phantom_mmac._runtime import Interrupted, stop_on_signals
from phantom_mmac._validate import integer
from phantom_mmac.train.runner import TrainingRun
from phantom_mmac.train.tasks import TASKS, TrainError

PROG = "phantom-mmac train"
DESCRIPTION = "Train a Stable-Baselines3 agent on a PHANToM task (see docs/training.md)."


def config_overrides(args: argparse.Namespace) -> dict[str, int]:
    """The config keys the command line sets (``--timesteps``, ``--n-envs``, ``--seed``)."""
    given = (("total_timesteps", args.timesteps), ("n_envs", args.n_envs), ("seed", args.seed))
    return {key: value for key, value in given if value is not None}


def add_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``train`` sub-parser, added to the ``phantom-mmac`` command's ``commands``."""
    parser = commands.add_parser("train", help=DESCRIPTION, description=DESCRIPTION)
    add_train_arguments(parser)
    parser.set_defaults(handler=run)
    return parser


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``train`` options, on ``parser``."""
    parser.add_argument("--task", metavar="TASK", help=f"task to learn: {', '.join(TASKS)}")
    parser.add_argument(
        "--algo", metavar="ALGO", help="ppo, sac, td3 (continuous tasks) or dqn (discrete)"
    )
    parser.add_argument(
        "--timesteps", type=int, metavar="N", help="total environment steps (all envs)"
    )
    parser.add_argument("--n-envs", type=int, metavar="K", help="plants simulated together")
    parser.add_argument(
        "--seed", type=int, metavar="S", help="seed of the run (training env i: seed + i)"
    )
    parser.add_argument(
        "--config", metavar="FILE.yaml", help="YAML file overriding keys of the shipped config"
    )
    parser.add_argument(
        "--out", metavar="DIR", help="run folder (default runs/<task>-<algo>-seed<S>-<time>)"
    )
    parser.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its checkpoint")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _positive(name: str, value: int | None) -> None:
    if value is not None:
        try:
            integer(name, value)
        except ValueError as err:
            raise TrainError(str(err)) from None


def _stopped(run_folder: Path | None, signal_name: str) -> str:
    """The line printed when training is interrupted: how to continue, if there is a run."""
    if run_folder is None or not (run_folder / "config.yaml").is_file():
        return f"{PROG}: interrupted by {signal_name} before the run folder was made; nothing saved"
    resume = f"{PROG} --resume {shlex.quote(str(run_folder))}"
    return f"{PROG}: interrupted by {signal_name}; continue with: {resume}"


def run(args: argparse.Namespace) -> int:
    """Run the parsed ``train`` command; returns the exit status (0, 2 for bad input, 130 on
    SIGINT or KeyboardInterrupt, 143 on SIGTERM)."""
    try:
        with stop_on_signals():
            return _run(args)
    except TrainError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except (Interrupted, KeyboardInterrupt) as stop:
        given = args.resume or args.out
        folder = getattr(stop, "run_folder", None) or (Path(given) if given else None)
        if isinstance(stop, Interrupted):
            print(_stopped(folder, str(stop)), file=sys.stderr)
            return stop.status
        print(_stopped(folder, "SIGINT"), file=sys.stderr)
        return 130


def _run(args: argparse.Namespace) -> int:
    run_folder = None
    try:
        missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
        if missing:
            raise TrainError(
                f"needs the 'rl' extra (pip install 'phantom-mmac[rl]'): no {missing[0]}"
            )
        _positive("--timesteps", args.timesteps)
        _positive("--n-envs", args.n_envs)
        if args.seed is not None and args.seed < 0:
            raise TrainError(f"--seed must be >= 0, got {args.seed}")
        if args.resume:
            fixed = [f for f in ("config", "n_envs", "seed", "out") if getattr(args, f) is not None]
            if fixed:
                flag = "--" + fixed[0].replace("_", "-")
                raise TrainError(f"{flag} cannot be changed when resuming a run")
            training = TrainingRun.open(args.resume)
            for flag, value, actual in (
                ("--task", args.task, training.spec.name),
                ("--algo", args.algo, training.algo),
            ):
                if value is not None and value != actual:
                    raise TrainError(f"{flag} {value} does not match the run's {actual}")
            if args.timesteps is not None:
                training.config["total_timesteps"] = args.timesteps
                training.write_config()
        else:
            if args.task is None or args.algo is None:
                raise TrainError("--task and --algo are required (or --resume RUN_DIR)")
            training = TrainingRun.create(
                args.task, args.algo, args.config, config_overrides(args), args.out
            )
        run_folder = training.folder
        result = training.train(resume=bool(args.resume), quiet=args.quiet)
    except (Interrupted, KeyboardInterrupt) as stop:
        stop.run_folder = run_folder  # type: ignore[attr-defined]
        raise
    if not args.quiet:
        for name, stats in result["agents"].items():
            rms = ", ".join(f"{1e3 * x:.2f}" for x in stats["tracking_rms_rad"])
            print(
                f"{name:>8}: mean return {stats['mean_reward']:.1f} ± {stats['std_reward']:.1f}, "
                f"tracking RMS [{rms}] mrad",
                file=sys.stderr,
            )
        print(f"saved {run_folder / 'model.zip'}", file=sys.stderr)
    return 0

