"""``phantom-mmac evaluate``: play policies on identical episodes, write tables, figures and the
verdict on each of the paper's claims.

    phantom-mmac evaluate [--scenario NAME ...] [--policy NAME[:PATH] ...] [--seeds N]
                          [--workers K] [--out DIR] [--duration S] [--quiet]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import math
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from phantom_mmac.evaluate.claims import evaluate_claims
from phantom_mmac.evaluate.runner import MAX_BATCH, RunResult, run_scenario_run
from phantom_mmac.evaluate.scenarios import (
    DEFAULT_SCENARIOS,
    SCENARIO_GROUPS,
    SCENARIOS,
    Run,
    Scenario,
    default_run,
)
from phantom_mmac.policies.registry import POLICY_NAMES
from phantom_mmac.pretrained import rl_available, shipped_agents

LEARNED_KINDS = ("residual", "switching")
MIN_DURATION = 0.005  # s: one control period
# where the shipped agents join a default run: the paper's experiment and the held-out plants
LEARNED_SCENARIOS = ("paper_state_feedback", "randomized")


class CliError(Exception):
    """A bad command line: reported as one line, exit status 2."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse prints usage + message; we want one line
        raise CliError(message)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def episode_duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= MIN_DURATION):
        raise argparse.ArgumentTypeError(
            f"expected a finite duration >= {MIN_DURATION} s (one control step), got {text}"
        )
    return value


def build_parser(prog: str = "phantom-mmac evaluate") -> OneLineParser:
    p = OneLineParser(
        prog=prog,
        description="Compare policies on identical PHANToM episodes and check the paper's claims.",
    )
    p.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        help=f"scenario to run (repeatable; default: {', '.join(DEFAULT_SCENARIOS)}); also "
        f"{', '.join(n for n in SCENARIOS if n not in DEFAULT_SCENARIOS)}, and "
        + ", ".join(f"{g} (= {' + '.join(m)})" for g, m in SCENARIO_GROUPS.items()),
    )
    p.add_argument(
        "--policy",
        action="append",
        metavar="NAME[:PATH]",
        help="policy to run (repeatable; default: each scenario's own): a fixed "
        f"controller ({', '.join(POLICY_NAMES)}) or a learned agent "
        "residual:PATH / switching:PATH",
    )
    p.add_argument(
        "--seeds",
        type=positive_int,
        metavar="N",
        help="episodes (seeds 0..N-1) per run (default: each scenario's own)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=min(2, os.cpu_count() or 1),
        metavar="K",
        help="worker processes (default: %(default)s)",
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
    p.add_argument("--quiet", action="store_true", help="no progress bar and no printed table")
    return p


def parse_policies(specs: Sequence[str]) -> list[Run]:
    runs = []
    for spec in specs:
        name, _, path = spec.partition(":")
        if path:
            if name not in LEARNED_KINDS:
                raise CliError(f"--policy {spec}: a model path goes with {LEARNED_KINDS}")
            model = Path(path)
            if not model.is_file() or not os.access(model, os.R_OK):
                raise CliError(f"--policy {spec}: cannot read model file {path}")
            runs.append(Run(f"{name}:{model.stem}", name, model_path=str(model)))
        elif name in POLICY_NAMES:
            runs.append(default_run(name))
        elif name in LEARNED_KINDS:
            raise CliError(f"--policy {name} needs a model path: {name}:PATH")
        else:
            raise CliError(
                f"--policy {spec}: unknown policy; accepted: {', '.join(POLICY_NAMES)}, "
                f"or {'/'.join(LEARNED_KINDS)}:PATH"
            )
    return runs


def with_shipped_agents(sc: Scenario) -> Scenario:
    """``sc`` plus the agents shipped in ``phantom_mmac/pretrained`` where they belong (the
    comparison scenarios), when the ``rl`` extra is installed."""
    if sc.name not in LEARNED_SCENARIOS or not rl_available():
        return sc
    shipped = tuple(Run(path.stem, kind, model_path=str(path)) for kind, path in shipped_agents())
    return sc.with_runs(sc.runs + shipped)


def select_scenarios(args: argparse.Namespace) -> list[Scenario]:
    names = [m for n in args.scenario or DEFAULT_SCENARIOS for m in SCENARIO_GROUPS.get(n, (n,))]
    names = list(dict.fromkeys(names))  # a scenario named twice (or in a group) runs once
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        accepted = ", ".join([*SCENARIOS, *SCENARIO_GROUPS])
        raise CliError(f"--scenario {unknown[0]}: unknown scenario; accepted: {accepted}")
    chosen = [SCENARIOS[n] for n in names]
    if not args.policy:
        chosen = [with_shipped_agents(sc) for sc in chosen]
    if args.duration is not None:
        chosen = [dataclasses.replace(s, duration=args.duration) for s in chosen]
    if args.policy:
        wanted = parse_policies(args.policy)
        out = []
        for sc in chosen:
            # a policy a scenario already has keeps that scenario's variants of it
            runs = [
                r
                for r in sc.runs
                if any(w.model_path is None and w.policy == r.policy for w in wanted)
            ]
            have = {r.policy for r in runs}
            for w in wanted:
                new = w.model_path is not None or w.policy not in have
                if new and w.label not in {r.label for r in runs}:  # --policy X twice: one run
                    runs.append(w)
            out.append(sc.with_runs(tuple(runs)))
        chosen = out
    return chosen


def _tasks(scenarios: Sequence[Scenario], n_seeds: int | None):
    for sc in scenarios:
        seeds = sc.seeds(n_seeds)
        for run in sc.runs:
            for b in range(0, len(seeds), MAX_BATCH):
                yield sc, run, seeds[b : b + MAX_BATCH], b == 0


def _run_task(sc: Scenario, run: Run, seeds: list[int], first: bool) -> RunResult:
    return run_scenario_run(sc, run, seeds, keep_traces=None if first else 0)


def _merge(parts: list[RunResult]) -> RunResult:
    import numpy as np

    first = parts[0]
    return dataclasses.replace(
        first,
        seeds=[s for p in parts for s in p.seeds],
        metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics},
        termination_reasons=[r for p in parts for r in p.termination_reasons],
        wall_time=sum(p.wall_time for p in parts),
        traces=next((p.traces for p in parts if p.traces), {}),
    )


def run_all(
    scenarios: Sequence[Scenario], n_seeds: int | None, workers: int, quiet: bool
) -> list[RunResult]:
    """Play every run of every scenario; results in scenario and run order."""
    from tqdm import tqdm

    tasks = list(_tasks(scenarios, n_seeds))
    bar = tqdm(total=len(tasks), desc="evaluate", unit="run", disable=quiet, file=sys.stderr)
    parts: dict[tuple[str, str], list[RunResult]] = {}
    order = {(sc.name, r.label): i for i, (sc, r, _, _) in enumerate(tasks)}
    if workers == 1:
        for task in tasks:
            res = _run_task(*task)
            parts.setdefault((res.scenario, res.label), []).append(res)
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_run_task, *task) for task in tasks]
            for fut in as_completed(futures):
                res = fut.result()
                parts.setdefault((res.scenario, res.label), []).append(res)
                bar.update()
    bar.close()
    merged = [_merge(sorted(p, key=lambda r: r.seeds[0])) for p in parts.values()]
    return sorted(merged, key=lambda r: order[(r.scenario, r.label)])


def new_run_folder(parent: Path, started: _dt.datetime) -> Path:
    """A fresh ``run-YYYYmmdd-HHMMSS[-k]`` folder: never one another evaluation is writing to."""
    parent.mkdir(parents=True, exist_ok=True)
    stamp = f"run-{started:%Y%m%d-%H%M%S}"
    for k in range(1000):
        folder = parent / (stamp if k == 0 else f"{stamp}-{k}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue
    raise CliError(f"--out {parent}: could not create a new run folder")


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        scenarios = select_scenarios(args)
        for sc in scenarios:
            for run in sc.runs:
                if run.model_path is None and run.policy not in POLICY_NAMES:
                    raise CliError(f"unknown policy {run.policy!r} in scenario {sc.name}")
    except CliError as exc:
        print(f"phantom-mmac evaluate: error: {exc}", file=sys.stderr)
        return 2

    from phantom_mmac.evaluate.report import claims_table, scenario_table, write_run_folder

    started = _dt.datetime.now(_dt.timezone.utc)
    results = run_all(scenarios, args.seeds, args.workers, args.quiet)
    metrics = {}
    for r in results:
        metrics.setdefault(r.scenario, {})[r.label] = r.metrics
    claims = evaluate_claims(metrics)
    out_dir = new_run_folder(args.out, started)
    command = "phantom-mmac evaluate " + " ".join(argv if argv is not None else sys.argv[1:])
    config = {
        "command": command.strip(),
        "started_utc": started.isoformat(timespec="seconds"),
        "scenarios": [sc.describe() for sc in scenarios],
        "seeds": {sc.name: sc.seeds(args.seeds) for sc in scenarios},
        "workers": args.workers,
    }
    header = (
        f"Made by `{config['command']}` on {started:%Y-%m-%d %H:%M} UTC. "
        "Numbers are means over the episodes of each run; every run of a scenario plays "
        "the same seeds."
    )
    write_run_folder(out_dir, scenarios, results, claims, config, header)
    if not args.quiet:
        for sc in scenarios:
            rs = [r for r in results if r.scenario == sc.name]
            print(f"\n## {sc.name}\n{scenario_table(rs)}")
        print("\n## The paper's claims\n" + claims_table(claims))
    print(f"\nwrote {out_dir}")
    return 0
