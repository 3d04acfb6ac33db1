"""``phantom-mmac evaluate``: play policies on identical episodes, write tables, figures and the
verdict on each of the paper's claims.

    phantom-mmac evaluate [--scenario NAME ...] [--study FILE.yaml] [--policy [LABEL=]SPEC ...]
                          [--seeds N] [--workers K] [--out DIR] [--duration S]
                          [--quiet | --verbose]
                          [--scheduler ADDRESS [--tls-ca-file F --tls-cert F --tls-key F]]
    phantom-mmac evaluate --list-policies

``--policy`` takes every spec of :mod:`~phantom_mmac.evaluate.policy_sources` (built-in
names, learned agents, ``sb3:ALGO:PATH``, installed plug-ins, ``module:attr``), optionally
labelled (:mod:`~phantom_mmac.evaluate.cli_policies`); a plug-in is built and checked
against each scenario's env before any episode, and one that fails mid-run ends only its own
episodes (a note on stderr, the reason in summary.json).

It prints a line per claim with its verdict, the results table of the paper's experiment and
the run folder; the run folder's report.md has every table (the claims' numbers in every
setting, a table per scenario, the conditions map), which ``--verbose`` prints too.

``--study FILE.yaml`` plays the scenarios of a study file (docs/studies.md) instead of the
built-in ones; ``--scenario`` then picks among the study's scenarios by name, and
``--policy``, ``--seeds`` and ``--duration`` apply to them as to built-in scenarios.

Every bad input (names, numbers, the output folder, a learned agent's files) is found before
any episode runs and reported as one line with exit status 2. The run folder is created
exclusively, so two evaluations never share one. SIGINT/SIGTERM stop with 130/143: the runs
that finished are written, with the summary marked incomplete (``config.complete`` false).

``--scheduler ADDRESS`` plays the episodes on a Dask distributed cluster (the ``cluster``
extra): ``local`` starts a LocalCluster of ``--workers`` processes on 127.0.0.1,
``tcp://HOST:PORT`` / ``tls://HOST:PORT`` uses an existing scheduler (its workers need this
package and, for learned agents, the model files at the same paths). The rows are the same as
without it, bit for bit; only the wall times differ. An address that does not answer is exit
2 before anything runs; a scheduler that goes away mid-run is exit 1 with the finished runs
written and the summary marked incomplete, as after SIGINT.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as _dt
import math
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from phantom_mmac._runtime import CliError, FolderError, Interrupted, make_folder, stop_on_signals
from phantom_mmac.cluster import (
    ClusterError,
    SchedulerLost,
    add_scheduler_arguments,
    open_client,
)
from phantom_mmac.evaluate.claims import evaluate_claims
from phantom_mmac.evaluate.cli_common import (
    MIN_DURATION,
    add_policy_arguments,
    checked_workers,
    episode_duration,
    positive_int,
    print_failures,
    print_policy_listing,
    usable_cores,
)
from phantom_mmac.evaluate.cli_policies import check_plugins, policy_runs
from phantom_mmac.evaluate.orchestrate import n_cluster_workers, run_all
from phantom_mmac.evaluate.runner import MAX_BATCH, RunResult
from phantom_mmac.evaluate.scenarios import (
    DEFAULT_SCENARIOS,
    LEARNED_SCENARIOS,
    MAX_SEEDS,
    SCENARIO_GROUPS,
    SCENARIOS,
    PolicyRun,
    Scenario,
)
from phantom_mmac.policies.registry import POLICY_NAMES
from phantom_mmac.pretrained import rl_available, shipped_agents

PROG = "phantom-mmac evaluate"
# Bytes per episode and control step of the traces runner.play holds for a batch: 28 float64
# (error, q, q_des, tau: 3 each; theta, theta_hat: 8 each), 2 int64 (active_candidate,
# switch_count) and 1 bool (valid).
TRACE_BYTES_PER_STEP = 28 * 8 + 2 * 8 + 1


def seed_count(text: str) -> int:
    value = positive_int(text)
    if value > MAX_SEEDS:
        raise argparse.ArgumentTypeError(
            f"expected at most {MAX_SEEDS} seeds (one scenario's seed block), got {value}"
        )
    return value


def add_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``evaluate`` sub-parser, added to the ``phantom-mmac`` command's ``commands``."""
    description = "Compare policies on identical PHANToM episodes and check the paper's claims."
    p = commands.add_parser("evaluate", help=description, description=description)
    p.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        help="scenario to run (repeatable, a name given twice runs once; default: "
        f"{', '.join(DEFAULT_SCENARIOS)}); also "
        f"{', '.join(n for n in SCENARIOS if n not in DEFAULT_SCENARIOS)}, and "
        + ", ".join(f"{g} (= {' + '.join(m)})" for g, m in SCENARIO_GROUPS.items())
        + "; with --study, the study's scenario of that name",
    )
    p.add_argument(
        "--study",
        type=Path,
        metavar="FILE.yaml",
        help="play the scenarios of this study file instead of the built-in ones (schema: "
        "docs/studies.md; the built-in ones as files: examples/studies/); checked whole before "
        "any episode",
    )
    add_policy_arguments(p)
    p.add_argument(
        "--seeds",
        type=seed_count,
        metavar="N",
        help=f"episodes (seeds 0..N-1) per run, at most {MAX_SEEDS} (default: each scenario's "
        "own)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=min(2, usable_cores()),
        metavar="K",
        help="worker processes (with --scheduler local: the LocalCluster's), capped at the "
        "usable cores (default: %(default)s)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        metavar="DIR",
        help="parent folder of the timestamped run folder (default: results/)",
    )
    p.add_argument(
        "--duration",
        type=episode_duration,
        metavar="S",
        help="episode length in seconds (default: each scenario's, 24 s)",
    )
    output = p.add_mutually_exclusive_group()
    output.add_argument(
        "--quiet", action="store_true", help="no progress bar and no summary, only the run folder"
    )
    output.add_argument(
        "--verbose",
        action="store_true",
        help="also print every table of the run folder's report.md (the claims' numbers in "
        "every setting, a table per scenario)",
    )
    add_scheduler_arguments(p)
    p.set_defaults(handler=run)
    return p


def policy_values(args: argparse.Namespace) -> dict[str, str]:
    """Label → the ``--policy`` value that named it (for the messages of the checks)."""
    return {run.label: value for value in args.policy or () for run in policy_runs([value])}


def check_agent(run: PolicyRun) -> None:
    """CliError unless the learned agent of ``run`` can be loaded (the rl extra is installed,
    :func:`~phantom_mmac.train.agents.check_saved_agent` passes). Nothing is unpickled here."""
    what = f"--policy {run.policy}:{run.model_path}"
    if not rl_available():
        raise CliError(f"{what}: learned agents need the 'rl' extra (torch, stable_baselines3)")
    from phantom_mmac.train.agents import check_saved_agent

    try:
        check_saved_agent(run.policy, str(run.model_path))
    except ValueError as err:
        raise CliError(f"{what}: {err}") from None


def with_shipped_agents(sc: Scenario) -> Scenario:
    """``sc`` plus the agents shipped in ``phantom_mmac/pretrained`` where they belong (the
    comparison scenarios), when the ``rl`` extra is installed."""
    if sc.name not in LEARNED_SCENARIOS or not rl_available():
        return sc
    shipped = tuple(
        PolicyRun(path.stem, kind, model_path=str(path)) for kind, path in shipped_agents()
    )
    return sc.with_runs(sc.runs + shipped)


def builtin_scenarios(args: argparse.Namespace) -> list[Scenario]:
    """The built-in scenarios of ``--scenario`` (default: DEFAULT_SCENARIOS), with the shipped
    agents where they belong unless ``--policy`` names the policies."""
    names = [m for n in args.scenario or DEFAULT_SCENARIOS for m in SCENARIO_GROUPS.get(n, (n,))]
    names = list(dict.fromkeys(names))  # a scenario named twice (or in a group) runs once
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        accepted = ", ".join([*SCENARIOS, *SCENARIO_GROUPS])
        raise CliError(f"--scenario {unknown[0]}: unknown scenario; accepted: {accepted}")
    chosen = [SCENARIOS[n] for n in names]
    if not args.policy:
        chosen = [with_shipped_agents(sc) for sc in chosen]
    return chosen


def select_scenarios(args: argparse.Namespace) -> list[Scenario]:
    """The scenarios to play, built-in or of ``--study`` (its runs as written: no shipped
    agents added), with ``--duration`` and ``--policy`` applied."""
    if args.study is None:
        chosen = builtin_scenarios(args)
    else:
        from phantom_mmac.evaluate.study import StudyError, load_study, select

        try:
            chosen = select(load_study(args.study), args.scenario, args.study)
        except StudyError as err:
            raise CliError(str(err)) from None
    if args.duration is not None:
        chosen = [dataclasses.replace(s, duration=args.duration) for s in chosen]
    if args.policy:
        wanted = policy_runs(args.policy)
        # a built-in named plainly keeps a scenario's variants of it; a labelled one, a learned
        # agent or a plug-in is a run of its own
        plain = {w.policy for w in wanted if _plain(w)}
        out = []
        for sc in chosen:
            runs = [r for r in sc.runs if r.model_path is None and r.policy in plain]
            have = {r.policy for r in runs}
            for w in wanted:
                new = not _plain(w) or w.policy not in have
                if new and w.label not in {r.label for r in runs}:  # --policy X twice: one run
                    runs.append(w)
            out.append(sc.with_runs(tuple(runs)))
        chosen = out
    return chosen


def _plain(run: PolicyRun) -> bool:
    """A built-in controller under its own name (not relabelled, not learned, no plug-in)."""
    return run.model_path is None and run.factory is None and run.label == run.policy


def new_run_folder(parent: Path, started: _dt.datetime) -> Path:
    """A fresh ``run-YYYYmmdd-HHMMSS[-k]`` folder, created exclusively: never one another
    evaluation is writing to. CliError naming ``--out`` if ``parent`` cannot hold it."""
    try:
        make_folder(parent, "--out")
    except FolderError as err:
        raise CliError(str(err)) from None
    stamp = f"run-{started:%Y%m%d-%H%M%S}"
    for k in range(1000):
        folder = parent / (stamp if k == 0 else f"{stamp}-{k}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue
        except OSError as err:
            raise CliError(f"--out {parent}: cannot create a run folder ({err.strerror})") from None
    raise CliError(f"--out {parent}: could not create a new run folder")


def run(args: argparse.Namespace) -> int:
    """Run the parsed ``evaluate`` command; returns the exit status: 0, 2 for bad input (one
    line on stderr), 130/143 on SIGINT/SIGTERM, 1 when the scheduler of ``--scheduler`` goes
    away."""
    try:
        with stop_on_signals() as stopper:
            return _evaluate(args, stopper)
    except CliError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:  # the scheduler went away before a run finished
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return SchedulerLost.status
    except Interrupted as stop:
        message = f"{PROG}: interrupted by {stop} before a run finished; nothing written"
        print(message, file=sys.stderr)
        return stop.status


def _write(
    out_dir: Path,
    scenarios: list[Scenario],
    results: list[RunResult],
    args: argparse.Namespace,  # with ``workers`` as used
    started: _dt.datetime,
    interrupted: Interrupted | SchedulerLost | None,
) -> tuple[list[Scenario], list]:
    """Judge the claims and write the run folder; after an interruption only the finished runs
    (and their scenarios), marked incomplete. Returns the scenarios written and the claims."""
    from phantom_mmac.evaluate.report import write_run_folder

    n_runs = sum(len(sc.runs) for sc in scenarios)
    done = {(r.scenario, r.label) for r in results}
    chosen, requested = scenarios, [sc.name for sc in scenarios]
    kept = [sc.with_runs(tuple(r for r in sc.runs if (sc.name, r.label) in done)) for sc in chosen]
    whole = {k.name for sc, k in zip(chosen, kept, strict=True) if k.runs == sc.runs}
    scenarios = [k for k in kept if k.runs]
    metrics: dict = {}
    for r in results:
        if r.scenario in whole:  # a claim is judged only on a scenario whose every run finished
            metrics.setdefault(r.scenario, {})[r.label] = r.metrics
    claims = evaluate_claims(metrics)
    config = {
        "command": " ".join(["phantom-mmac", *args.argv]),
        "started_utc": started.isoformat(timespec="seconds"),
        "scenarios": [sc.describe() for sc in scenarios],
        "seeds": {sc.name: sc.seeds(args.seeds) for sc in scenarios},
        "workers": args.workers,
        "complete": interrupted is None,
    }
    if args.scheduler is not None:
        config["scheduler"] = args.scheduler
    header = (
        f"Made by `{config['command']}` on {started:%Y-%m-%d %H:%M} UTC. "
        "Numbers are means over the episodes of each run; every run of a scenario plays "
        "the same seeds."
    )
    if interrupted is not None:
        config["interrupted_by"] = stopped_by(interrupted, args.scheduler)[1]
        config["requested_scenarios"] = requested
        header = (
            f"**Incomplete**: {stopped_by(interrupted, args.scheduler)[0]} after "
            f"{len(results)} of {n_runs} "
            "runs; only the finished runs are here, and a claim is judged only on scenarios "
            "whose every run finished. " + header
        )
    write_run_folder(out_dir, scenarios, results, claims, config, header, args.workers)
    return scenarios, claims


def stopped_by(stop: Interrupted | SchedulerLost, scheduler: str | None) -> tuple[str, str]:
    """What ended an evaluation early: as said on stderr and in report.md, and as
    ``config.interrupted_by`` (the signal's name, or the lost scheduler)."""
    if isinstance(stop, SchedulerLost):
        return f"--scheduler {scheduler}: lost the scheduler", f"lost scheduler {scheduler}"
    return f"interrupted by {stop}", str(stop)


@contextlib.contextmanager
def cluster_client(args: argparse.Namespace) -> Iterator[Any]:
    """The Dask client of ``--scheduler`` (None without it); CliError if it cannot be used.
    For a cluster that exists already, ``args.workers`` becomes its number of threads."""
    if args.scheduler is None:
        yield None
        return
    with contextlib.ExitStack() as stack:
        try:
            opened = open_client(args.scheduler, n_workers=args.workers, security_args=args)
            client = stack.enter_context(opened)
        except ClusterError as err:
            raise CliError(str(err)) from None
        if args.scheduler != "local":
            args.workers = n_cluster_workers(client)
        yield client


def check_memory(scenarios: Sequence[Scenario], n_seeds: int | None, workers: int) -> None:
    """CliError if the traces of the batches played at once (one per worker) would not fit in
    the machine's physical memory: refused before any episode instead of failing in one."""
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    for sc in scenarios:
        batch = min(len(sc.seeds(n_seeds)), MAX_BATCH)
        steps = math.ceil(sc.duration / MIN_DURATION)
        need = min(workers, len(sc.runs)) * batch * steps * TRACE_BYTES_PER_STEP
        if need > total:
            raise CliError(
                f"--duration {sc.duration:g} s: scenario {sc.name} would hold {need / 1e9:.3g} GB "
                f"of traces ({batch} episodes of {steps} steps per worker), more than this "
                f"machine's {total / 1e9:.3g} GB; use a shorter --duration or fewer --seeds"
            )


def _evaluate(args: argparse.Namespace, stopper: Any) -> int:
    if args.list_policies:
        return print_policy_listing()
    scenarios = select_scenarios(args)
    agents = {}
    for sc in scenarios:
        for run in sc.runs:
            if run.factory is not None:  # built by its factory, checked below
                continue
            if run.model_path is None and run.policy not in POLICY_NAMES:
                raise CliError(f"unknown policy {run.policy!r} in scenario {sc.name}")
            if run.model_path is not None:
                agents[(run.policy, run.model_path)] = run
    for run in agents.values():
        check_agent(run)
    check_plugins(scenarios, policy_values(args))
    args.workers = checked_workers(args.workers, PROG)
    check_memory(scenarios, args.seeds, args.workers)

    started = _dt.datetime.now(_dt.timezone.utc)
    status, interrupted = 0, None
    with cluster_client(args) as client:  # before the run folder: a bad address writes nothing
        out_dir = new_run_folder(args.out, started)
        try:
            results = run_all(scenarios, args.seeds, args.workers, args.quiet, client)
        except (Interrupted, SchedulerLost) as stop:
            results = getattr(stop, "finished", [])
            if not results:
                out_dir.rmdir()  # ours and still empty
                if isinstance(stop, SchedulerLost):
                    what = stopped_by(stop, args.scheduler)[0]
                    raise ClusterError(f"{what} before a run finished; nothing written") from None
                raise
            status, interrupted = stop.status, stop
    n_runs = sum(len(sc.runs) for sc in scenarios)
    print_failures(results, PROG)
    try:
        with stopper.deferred():  # the files are written whole, then a signal takes effect
            scenarios, claims = _write(
                out_dir, scenarios, results, args, started, interrupted
            )
    except Interrupted as stop:
        status, interrupted = stop.status, interrupted or stop
    if interrupted is not None:
        complete = len(results) == n_runs
        kept_runs = "all" if complete else f"the {len(results)} finished of"
        print(
            f"{PROG}: {stopped_by(interrupted, args.scheduler)[0]}; wrote {kept_runs} {n_runs} "
            f"runs to {out_dir}" + ("" if complete else " (summary marked incomplete)"),
            file=sys.stderr,
        )
        return status
    from phantom_mmac.evaluate.report import full_tables, terminal_summary

    if args.quiet:
        print(f"wrote {out_dir}")
        return 0
    if args.verbose:
        print(full_tables(out_dir))
    print(terminal_summary(claims, results, out_dir))
    return 0
