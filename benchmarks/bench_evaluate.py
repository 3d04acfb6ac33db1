"""Wall time of the evaluate command's work, against its targets and a reference run.

The warm default run (``--command``): the command ``make evaluate`` runs, ``python -m
phantom_mmac.evaluate`` with its default scenarios and workers, in a subprocess after one
untimed run that fills numba's cache; its wall time against the 60 s target, and its CPU
seconds (the command and its workers, from the children's resource usage: the figure that a
loaded machine changes least). ``--reference DIR`` also times the same command of another
checkout (e.g. main's) in alternation with this one, medians over ``--repeats``, and checks
with compare_runs.py that both wrote the same report. ``--workers 1`` gives the CPU a change
saves; the wall time of 2 workers on a quiet machine is about the serial parts (start,
report) plus half the rest.

Targets: the default evaluate without ``randomized`` in under 60 s, ``randomized`` with 1,000
plants per policy in under 5 minutes, on this 2-core machine; and the Monte-Carlo throughput
(closed-loop env-steps/s of ``randomized``, all its policies) at least 60× the steps/s of one
MuJoCo ``Reacher-v5`` under random actions, measured in the same process before and after the
evaluation (the median of both, so that a change of the machine's load shows as their spread).
The reference run, in the same process, steps the same number of env-steps with zero torque
through the same vector env, so the printed overhead ratio says how much the controllers,
recording and metrics cost on top of the plant.

    python benchmarks/bench_evaluate.py [--quick] [--workers K]
    python benchmarks/bench_evaluate.py --command [--workers K] [--repeats R] [--reference DIR]

Writes a record to benchmarks/results/ (records.py).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from compare_runs import compare
from records import write_record

import phantom_mmac  # noqa: F401
from phantom_mmac.evaluate.orchestrate import run_all
from phantom_mmac.evaluate.scenarios import DEFAULT_SCENARIOS, SCENARIOS


def env_only_seconds(n_envs: int, n_steps: int, repeats: int) -> float:
    """Seconds to step ``repeats`` batches of ``n_envs`` plants for ``n_steps`` with τ = 0."""
    env = gym.make_vec(
        "PhantomTracking-v1",
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        duration=None,
    )
    zeros = np.zeros((n_envs, 3))
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(repeats):
        env.reset(seed=0)
        for _ in range(n_steps):
            env.step(zeros)
    return time.perf_counter() - start


MC_TARGET = 60.0  # randomized closed-loop env-steps/s / Reacher-v5's single-env steps/s


def reacher_rates(repeats: int, steps: int = 5000) -> list[float]:
    """Steps/s of one ``Reacher-v5`` (MuJoCo) under random actions, resetting ended episodes;
    empty if MuJoCo is not installed."""
    try:
        env = gym.make("Reacher-v5")
    except (gym.error.Error, ImportError):
        return []
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=(steps, 2)).astype(np.float32)
    env.reset(seed=0)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    return rates


WARM_TARGET = 60.0  # s: the warm default `make evaluate` on the 2-core machine
ROOT = Path(__file__).resolve().parent.parent


def evaluate_command(code: Path, workers: int | None, out: Path) -> tuple[float, float, Path]:
    """Run the default ``python -m phantom_mmac.evaluate`` of the checkout ``code`` (its
    default workers when ``workers`` is None) into a new run folder under ``out``: ``(wall
    [s], CPU [s] of the command and its workers, the run folder)``."""
    command = [sys.executable, "-m", "phantom_mmac.evaluate", "--quiet", "--out", str(out)]
    if workers is not None:
        command += ["--workers", str(workers)]
    env = {**os.environ, "PYTHONPATH": str(code)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, cwd=code, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    # --quiet prints "wrote FOLDER"; FOLDER may hold spaces (the checkouts' "this checkout")
    folder = Path(done.stdout.strip().splitlines()[-1].removeprefix("wrote "))
    return wall, cpu, folder


def warm_command(args: argparse.Namespace) -> None:
    """The ``--command`` measurement (module docstring); prints it and writes its record."""
    codes = {"this checkout": ROOT}
    if args.reference is not None:
        codes["reference"] = args.reference.resolve()
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in codes}
    folders: dict[str, Path] = {}
    with tempfile.TemporaryDirectory() as out:
        for name, code in codes.items():  # fills each checkout's numba cache
            evaluate_command(code, args.workers, Path(out) / name)
        for _ in range(args.repeats):
            for name, code in codes.items():
                wall, cpu, folders[name] = evaluate_command(code, args.workers, Path(out) / name)
                times[name].append((wall, cpu))
        differences = compare(*folders.values()) if len(folders) == 2 else []
    workers = "default" if args.workers is None else args.workers
    figures: dict[str, object] = {"workers": workers, "repeats": args.repeats}
    for name, pairs in times.items():
        wall = statistics.median(w for w, _ in pairs)
        cpu = statistics.median(c for _, c in pairs)
        print(f"warm default evaluate, {name} ({workers} workers): {wall:6.1f} s wall, "
              f"{cpu:6.1f} s CPU (medians of {args.repeats}); target {WARM_TARGET:.0f} s wall "
              f"-> ratio {wall / WARM_TARGET:.2f}")  # fmt: skip
        figures[f"warm default evaluate, {name}"] = {
            "wall_s": wall, "cpu_s": cpu, "target_s": WARM_TARGET,
            "runs": [{"wall_s": w, "cpu_s": c} for w, c in pairs]}  # fmt: skip
    if args.reference is not None:
        mine, ref = (figures[f"warm default evaluate, {n}"] for n in codes)
        print(
            f"  this checkout / reference: {mine['wall_s'] / ref['wall_s']:.2f} wall, "
            f"{mine['cpu_s'] / ref['cpu_s']:.2f} CPU; the reports: "
            + ("the same" if not differences else f"{len(differences)} differences")
        )
        for line in differences:
            print(f"  {line}")
        figures["reference"] = {"path": str(args.reference), "same_report": not differences}
    print(f"record: {write_record('evaluate_command', figures)}")
    if differences:
        sys.exit(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100 randomized plants, not 1000")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes (default: 2; with --command the command's own)",
    )
    parser.add_argument(
        "--command",
        action="store_true",
        help="only the warm default evaluate command (module docstring)",
    )
    parser.add_argument("--repeats", type=int, default=1, help="with --command: timed runs")
    parser.add_argument(
        "--reference",
        type=Path,
        metavar="DIR",
        help="with --command: another checkout to time and compare with",
    )
    args = parser.parse_args()
    if args.command:
        warm_command(args)
        return
    args.workers = 2 if args.workers is None else args.workers
    randomized = SCENARIOS["randomized"]

    # what `phantom-mmac evaluate` runs by default (the opt-in conditions map is not in it)
    default = [SCENARIOS[name] for name in DEFAULT_SCENARIOS if name != "randomized"]
    start = time.perf_counter()
    results = run_all(default, None, args.workers, quiet=True)
    t_default = time.perf_counter() - start
    steps_default = sum(len(r.seeds) * 4800 for r in results)

    n_plants = 100 if args.quick else 1000
    reacher = reacher_rates(3)
    start = time.perf_counter()
    mc = run_all([randomized], n_plants, args.workers, quiet=True)
    t_random = time.perf_counter() - start
    reacher += reacher_rates(3)
    steps_random = sum(len(r.seeds) * 4800 for r in mc)
    target_random = 300.0 * n_plants / 1000

    ref = env_only_seconds(1, 4800, 3) / 3 * len(results)
    print(
        f"default evaluate (no randomized): {t_default:7.1f} s for {len(results)} runs, "
        f"{steps_default:,} env-steps; target 60 s -> ratio {t_default / 60:.2f}"
    )
    print(
        f"  reference: the same runs' env stepping alone (1 env, tau = 0): {ref:.1f} s "
        f"-> evaluate/env-only = {t_default / ref:.1f} (with {args.workers} workers)"
    )
    print(
        f"randomized, {n_plants} plants x {len(mc)} policies: "
        f"{t_random:7.1f} s, {steps_random:,} env-steps; target {target_random:.0f} s -> ratio "
        f"{t_random / target_random:.2f}"
    )
    figures: dict[str, object] = {
        "default evaluate without randomized": {
            "wall_s": t_default, "runs": len(results), "env_steps": steps_default,
            "target_s": 60.0, "env_only_reference_s": ref},
        f"randomized, {n_plants} plants": {
            "wall_s": t_random, "policies": len(mc), "env_steps": steps_random,
            "target_s": target_random},
        "workers": args.workers,
    }  # fmt: skip
    if reacher:
        ratio = steps_random / t_random / statistics.median(reacher)
        figures["Monte Carlo"] = {
            "env_steps_per_s": steps_random / t_random,
            "Reacher-v5_steps_per_s": statistics.median(reacher),
            "ratio": ratio, "target_ratio": MC_TARGET}  # fmt: skip
        print(
            f"  {steps_random / t_random:,.0f} closed-loop env-steps/s = {ratio:.1f}× one "
            f"Reacher-v5's {statistics.median(reacher):,.0f} steps/s (range "
            f"{min(reacher):,.0f}–{max(reacher):,.0f}); target >= {MC_TARGET:g}× "
            f"({args.workers} workers)"
        )
    print(f"record: {write_record('evaluate', figures)}")


if __name__ == "__main__":
    main()
