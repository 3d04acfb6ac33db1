"""The sweep folder's table of trials (``trials.csv``, ``trials.md``) and its figure of the
objective over trials (``objective.png``), from rows that :mod:`phantom_mmac.train.sweep`
makes out of the study's trials. Optuna-free; every file written atomically.

A row is a mapping with ``trial`` (the Optuna trial number), ``state`` (COMPLETE, FAIL,
RUNNING, ...), ``value`` (the objective, None unless complete), ``train_seed``, ``seconds``
(wall time of the trial's training and final evaluation), ``run`` (its run folder, relative to
the sweep folder), ``error`` (why it failed, else empty) and ``params`` (train config key path
-> value).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from phantom_mmac._io import atomic_write

COLUMNS = ("trial", "state", "value", "train_seed", "seconds", "run", "error")


def _cell(value: Any, exact: bool) -> str:
    """A value as table text: floats exactly (``repr``, which reads back to the same float) in
    the CSV, to 6 significant digits in markdown; lists and mappings as JSON."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if exact else f"{value:.6g}"
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return str(value)


def _header(params: Sequence[str]) -> list[str]:
    return [*COLUMNS[:4], *params, *COLUMNS[4:]]


def _cells(row: Mapping[str, Any], params: Sequence[str], exact: bool) -> list[str]:
    values = [row.get(c) for c in COLUMNS[:4]]
    values += [row["params"].get(p) for p in params]
    values += [row.get(c) for c in COLUMNS[4:]]
    return [_cell(v, exact) for v in values]


def trials_csv(rows: Sequence[Mapping[str, Any]], params: Sequence[str]) -> str:
    """One row per trial, floats written exactly."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(_header(params))
    for row in rows:
        writer.writerow(_cells(row, params, exact=True))
    return buf.getvalue()


def best_row(rows: Sequence[Mapping[str, Any]], direction: str) -> Mapping[str, Any] | None:
    """The complete trial with the best value (the first of equals), None if none is."""
    done = [r for r in rows if r["state"] == "COMPLETE" and r["value"] is not None]
    if not done:
        return None
    sign = 1.0 if direction == "maximize" else -1.0
    return max(done, key=lambda r: (sign * r["value"], -r["trial"]))


def trials_markdown(
    rows: Sequence[Mapping[str, Any]], params: Sequence[str], metric: str, direction: str
) -> str:
    """The table as markdown, the best trial's row in bold, with a line naming it."""
    best = best_row(rows, direction)
    lines = [f"# Trials: {metric} ({direction})", ""]
    if best is None:
        lines.append("No trial has completed yet.")
    else:
        lines.append(f"Best: trial {best['trial']}, {metric} = {best['value']:.6g}.")
    header = _header(params)
    lines += ["", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [c.replace("|", "\\|") for c in _cells(row, params, exact=False)]
        if best is not None and row["trial"] == best["trial"]:
            cells = [f"**{c}**" if c else c for c in cells]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def objective_figure(rows: Sequence[Mapping[str, Any]], metric: str, direction: str) -> bytes:
    """PNG: each complete trial's objective against its number, the best so far as a step
    line, failed trials as marks on the axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    done = [r for r in rows if r["state"] == "COMPLETE" and r["value"] is not None]
    failed = [r["trial"] for r in rows if r["state"] == "FAIL"]
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    if done:
        x = [r["trial"] for r in done]
        y = [r["value"] for r in done]
        ax.plot(x, y, "o", color="tab:blue", label="trial")
        pick = max if direction == "maximize" else min
        best, running = [], -math.inf if direction == "maximize" else math.inf
        for v in y:
            running = pick(running, v)
            best.append(running)
        ax.step(x, best, where="post", color="tab:orange", label=f"best so far ({direction})")
    if failed:
        ax.plot(
            failed,
            [0] * len(failed),
            "x",
            color="tab:red",
            label="failed",
            transform=ax.get_xaxis_transform(),
            clip_on=False,
        )
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel(metric)
    ax.set_title(f"{metric} over trials")
    ax.grid(alpha=0.3)
    if done or failed:
        ax.legend(loc="best")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def write_report(
    folder: Path,
    rows: Sequence[Mapping[str, Any]],
    params: Sequence[str],
    metric: str,
    direction: str,
) -> None:
    """``trials.csv``, ``trials.md`` and ``objective.png`` in ``folder``, each atomically."""
    atomic_write(folder / "trials.csv", trials_csv(rows, params))
    atomic_write(folder / "trials.md", trials_markdown(rows, params, metric, direction))
    atomic_write(folder / "objective.png", objective_figure(rows, metric, direction))
