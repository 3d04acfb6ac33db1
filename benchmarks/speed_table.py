"""The README's speed table, made from the newest record of each benchmark's figures (records.py).

    python benchmarks/speed_table.py           # print the table
    python benchmarks/speed_table.py --write   # replace the table between README's markers

A row appears only when its benchmark has a record; each row names the command that made it.
tests/test_speed_table.py checks that the README holds exactly what this prints.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from records import newest_figures

README = Path(__file__).parent.parent / "README.md"
BEGIN = "<!-- speed table: made by benchmarks/speed_table.py from benchmarks/results -->"
END = "<!-- end of speed table -->"
HEADER = ("| measure | measured | against, in the same run | target | command |\n"
          "|---|---|---|---|---|")  # fmt: skip
Row = tuple[str, str, str, str]  # measure, measured, reference, target


def _verdict(met: bool) -> str:
    return "met" if met else "**missed**"


def _env_rows(figures: dict) -> Iterator[Row]:
    reset = figures.get("reset()")
    if reset:
        yield ("`env.reset()`", f"{reset['phantom']:.0f} µs",
               f"{reset['ratio']:.2f}× Reacher-v5's {reset['Reacher-v5']:.0f} µs",
               f"≤ {reset['target_ratio']:g}×: "
               f"{_verdict(reset['ratio'] <= reset['target_ratio'])}")  # fmt: skip
    for name, what in (("random ±0.02 N·m, with resets", "random torques, resetting"),
                       ("recorded PD torques", "recorded PD torques")):  # fmt: skip
        row = figures.get(name)
        if row:
            target = row["target_ratio"]
            yield (f"one env, {what}", f"{row['phantom']:,.0f} steps/s",
                   f"{row['ratio']:.2f}× Reacher-v5's {row['Reacher-v5']:,.0f}",
                   f"≥ {target:g}×: {_verdict(row['ratio'] >= target)}")  # fmt: skip
    for what in ("PD", "zero"):
        row = figures.get(f"vector env N=4096, {what} torques")
        if row:
            rate, target = row["instance_steps_per_s"], row["target_instance_steps_per_s"]
            label = "recorded PD torques" if what == "PD" else "zero torques (falling, autoreset)"
            yield (f"vector env, N = 4096, {label}", f"{rate / 1e6:.2f} M instance-steps/s",
                   f"{rate / row['Reacher-v5_steps_per_s']:.0f}× Reacher-v5's steps/s",
                   f"≥ {target / 1e6:.0f} M: {_verdict(rate >= target)}")  # fmt: skip


def _evaluate_rows(figures: dict) -> Iterator[Row]:
    mc = figures.get("Monte Carlo")
    if mc:
        yield ("Monte-Carlo evaluate (`randomized`)", f"{mc['env_steps_per_s']:,.0f} env-steps/s",
               f"{mc['ratio']:.1f}× Reacher-v5's {mc['Reacher-v5_steps_per_s']:,.0f} steps/s",
               f"≥ {mc['target_ratio']:g}×: "
               f"{_verdict(mc['ratio'] >= mc['target_ratio'])}")  # fmt: skip
    default = figures.get("default evaluate without randomized")
    if default:
        yield ("default evaluate's scenarios without `randomized`", f"{default['wall_s']:.1f} s",
               f"{default['wall_s'] / default['env_only_reference_s']:.1f}× stepping its "
               f"env-steps alone", f"< {default['target_s']:.0f} s: "
               f"{_verdict(default['wall_s'] < default['target_s'])}")  # fmt: skip


def _command_rows(figures: dict) -> Iterator[Row]:
    row = figures.get("warm default evaluate, this checkout")
    if row:
        ref = figures.get("warm default evaluate, reference")
        against = f"{row['cpu_s']:.0f} s CPU" + (
            f"; the reference {ref['wall_s']:.0f} s, {ref['cpu_s']:.0f} s CPU" if ref else ""
        )
        met = _verdict(row["wall_s"] <= row["target_s"])
        yield (f"`make evaluate`, warm cache, {figures['workers']} workers",
               f"{row['wall_s']:.0f} s", against, f"≤ {row['target_s']:.0f} s: {met}")  # fmt: skip


def _cold_rows(figures: dict) -> Iterator[Row]:
    for name, row in figures.items():
        if name == "default evaluate":  # its warm wall time: bench_evaluate.py --command
            yield ("`make evaluate`: what it compiles, cold cache",
                   f"{row['compiling_cpu_s']:.0f} s CPU",
                   f"cold {row['cold_cpu_s']:.0f} − warm {row['warm_cpu_s']:.0f} s CPU "
                   f"({row['cold_wall_s']:.0f} s / {row['warm_wall_s']:.0f} s wall)",
                   f"≤ {row['target_cpu_s']:.0f} s CPU: "
                   f"{_verdict(row['compiling_cpu_s'] <= row['target_cpu_s'])}")  # fmt: skip
        else:
            yield (f"cold cache: {name}", f"{row['cold_wall_s']:.1f} s",
                   f"warm: {row['warm_wall_s'] * 1e3:.0f} ms",
                   f"≤ {row['target_s']:.0f} s: "
                   f"{_verdict(row['cold_wall_s'] <= row['target_s'])}")  # fmt: skip


def _policy_rows(figures: dict) -> Iterator[Row]:
    """One row per policy, its ratios at every batch size measured ("mm_instant / cac, n = 1")."""
    by_policy: dict[str, list[tuple[str, dict]]] = {}
    for name, row in figures.items():
        if "/ cac" in name:
            policy, batch = name.split(", ", 1)
            by_policy.setdefault(policy, []).append((batch, row))
    for policy, rows in by_policy.items():
        target = rows[0][1]["target_ratio"]
        met = all(row["ratio"] <= row["target_ratio"] for _, row in rows)
        measured = ", ".join(f"{row['ratio']:.2f}× ({batch})" for batch, row in rows)
        yield (f"{policy}, cost per step", measured, "cac in the same run",
               f"≤ {target:g}×: {_verdict(met)}")  # fmt: skip


def _train_rows(figures: dict) -> Iterator[Row]:
    for algo, row in figures.items():
        yield (f"training {algo.upper()} on `PhantomResidual-v1`, 8 envs",
               f"{row['batched_over_dummy']:.2f}× DummyVecEnv's steps/s",
               f"env share {row['env_share']:.0%}; a zero-cost env: "
               f"{row['zero_cost_env_bound']:.2f}×",
               f"≥ {row['target_ratio']:g}×: "
               f"{_verdict(row['batched_over_dummy'] >= row['target_ratio'])}")  # fmt: skip


def _fresh_clone_rows(figures: dict) -> Iterator[Row]:
    for name, row in figures.items():
        what = "warm cache" if "warm" in name else "fresh clone, install included"
        yield (f"`{name.split(',')[0]}`, {what}", f"{row['wall_s']:.0f} s",
               f"load average {row['load_before']:.1f} at its start",
               f"≤ {row['target_s']:.0f} s: "
               f"{_verdict(row['wall_s'] <= row['target_s'])}")  # fmt: skip


SOURCES: dict[str, tuple[str, Callable[[dict], Iterator[Row]]]] = {
    "fresh_clone": ("python benchmarks/bench_fresh_clone.py", _fresh_clone_rows),
    "env": ("python benchmarks/bench_env.py", _env_rows),
    "evaluate": ("python benchmarks/bench_evaluate.py", _evaluate_rows),
    "evaluate_command": ("python benchmarks/bench_evaluate.py --command", _command_rows),
    "cold_start": ("python benchmarks/bench_cold_start.py --evaluate", _cold_rows),
    "policies": ("python benchmarks/bench_policies.py", _policy_rows),
    "train": ("python benchmarks/bench_train.py", _train_rows),
}


def table() -> str:
    """The speed table in Markdown, one row per figure of the newest records."""
    lines = [HEADER]
    for benchmark, (command, rows) in SOURCES.items():
        figures = newest_figures(benchmark)
        if figures is None:
            continue
        for measure, measured, reference, target in rows(figures):
            lines.append(f"| {measure} | {measured} | {reference} | {target} | `{command}` |")
    return "\n".join(lines)


def readme_table(text: str) -> str:
    """What the README holds between the markers (ValueError if they are missing)."""
    try:
        begin = text.index(BEGIN) + len(BEGIN)
        end = text.index(END, begin)
    except ValueError:
        raise ValueError(f"README.md lacks the markers {BEGIN!r} … {END!r}") from None
    return text[begin:end].strip("\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="replace README.md's table")
    args = parser.parse_args()
    made = table()
    if not args.write:
        print(made)
        return
    text = README.read_text()
    readme_table(text)  # the markers are there
    begin, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    new = f"{text[:begin]}\n{made}\n{text[end:]}"
    with tempfile.NamedTemporaryFile("w", dir=README.parent, delete=False) as handle:
        handle.write(new)
    os.replace(handle.name, README)
    print(f"README.md: speed table of {made.count(chr(10)) - 1} rows")


if __name__ == "__main__":
    main()
