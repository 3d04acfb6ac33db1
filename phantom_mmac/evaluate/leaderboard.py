"""``phantom-mmac leaderboard``: every shipped controller (and the shipped agents, when the
``rl`` extra is installed) plus any ``--policy`` on the benchmark track
(:mod:`~phantom_mmac.evaluate.track`), written as a Markdown page and its JSON beside it.

    phantom-mmac leaderboard [--policy [LABEL=]SPEC ...] [--out docs/leaderboard.md]
                             [--seeds N] [--duration S] [--workers K] [--reference LABEL]
                             [--quiet]

The JSON (``--out`` with the suffix ``.json``) records the track's version, the package's
version and provenance, the command, the configuration (seeds, duration, reference, metric,
bootstrap resamples, the policies and their specs) and, per scenario, its env id and options,
its seeds, every policy's mean metrics and its paired comparison with the reference; the
Markdown page shows the same numbers. Both files are written atomically, the JSON first.
Bad input is one line and exit 2 before any episode; SIGINT/SIGTERM 130/143, nothing
written.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from phantom_mmac._io import atomic_write, provenance, to_json
from phantom_mmac._runtime import CliError, Interrupted, stop_on_signals
from phantom_mmac.evaluate.cli import (
    add_policy_arguments,
    checked_workers,
    episode_duration,
    positive_int,
    print_failures,
    print_policy_listing,
)
from phantom_mmac.evaluate.cli_policies import check_plugins, policy_runs, split_label
from phantom_mmac.evaluate.policy_sources import PolicySpecError
from phantom_mmac.evaluate.statistics import DEFAULT_ALPHA, DEFAULT_CONFIDENCE, DEFAULT_RESAMPLES
from phantom_mmac.evaluate.track import (
    DEFAULT_SEEDS,
    METRIC,
    REFERENCE,
    SEED_BLOCK,
    TRACK,
    TRACK_DURATION,
    TrackResult,
    run_track,
    track_scenarios,
)
from phantom_mmac.policies.registry import POLICY_NAMES
from phantom_mmac.pretrained import rl_available, shipped_agents

PROG = "phantom-mmac leaderboard"
DEFAULT_OUT = Path("docs/leaderboard.md")
DESCRIPTION = "Rank the shipped controllers, agents and your policies on the benchmark track."


def track_seeds(text: str) -> int:
    value = positive_int(text)
    if not 2 <= value <= SEED_BLOCK:
        raise argparse.ArgumentTypeError(
            f"expected from 2 (the paired test needs two) to {SEED_BLOCK} seeds, got {value}"
        )
    return value


def add_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``leaderboard`` sub-parser, added to the ``phantom-mmac`` command's ``commands``."""
    p = commands.add_parser("leaderboard", help=DESCRIPTION, description=DESCRIPTION)
    add_policy_arguments(p)
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="FILE.md",
        help="the Markdown page; the JSON is written beside it as FILE.json (default: "
        "%(default)s)",
    )
    p.add_argument(
        "--seeds",
        type=track_seeds,
        default=DEFAULT_SEEDS,
        metavar="N",
        help=f"episodes per scenario and policy, 2 to {SEED_BLOCK} (default: %(default)s)",
    )
    p.add_argument(
        "--duration",
        type=episode_duration,
        default=TRACK_DURATION,
        metavar="S",
        help="episode length in seconds (default: the track's %(default)g s; another length "
        "gives numbers that are not the track's)",
    )
    p.add_argument(
        "--workers", type=positive_int, default=1, metavar="K", help="worker processes (1)"
    )
    p.add_argument(
        "--reference",
        default=REFERENCE,
        metavar="LABEL",
        help="the policy every other is compared with (default: %(default)s)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar and no printed table")
    p.set_defaults(handler=run)
    return p


def shipped_policies() -> dict[str, str]:
    """Label → spec of every shipped controller, and of the shipped agents when the ``rl``
    extra is installed."""
    out = {name: name for name in POLICY_NAMES}
    if rl_available():
        out.update({path.stem: f"{kind}:{path}" for kind, path in shipped_agents()})
    return out


def chosen_policies(values: Sequence[str]) -> tuple[dict[str, str], dict[str, str]]:
    """``(label → spec, label → the --policy value)`` of the shipped policies and ``values``;
    CliError for a spec that does not resolve or a label that is taken."""
    policies = shipped_policies()
    given: dict[str, str] = {}
    for value, run in zip(dict.fromkeys(values), policy_runs(list(dict.fromkeys(values))),
                          strict=True):
        spec = split_label(value)[1]
        if run.label in policies and policies[run.label] != spec:
            raise CliError(
                f"--policy {value}: label {run.label!r} is a shipped policy's; give it another "
                "label (LABEL=SPEC)"
            )
        policies[run.label] = spec
        given[run.label] = value
    return policies, given


def check_given(given: Mapping[str, str], duration: float) -> None:
    """Build and check every ``--policy`` plug-in against each track env before any episode."""
    runs = tuple(policy_runs(list(given.values())))
    check_plugins([sc.with_runs(runs) for sc in track_scenarios(duration)], dict(given))


def finite(data: Any) -> Any:
    """``data`` with every non-finite float as None (the JSON is strict)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, Mapping):
        return {k: finite(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [finite(v) for v in data]
    return data


def leaderboard_document(
    result: TrackResult, policies: Mapping[str, str], command: str, workers: int, wall: float
) -> dict[str, Any]:
    """The leaderboard's JSON document (module docstring)."""
    from phantom_mmac import __version__

    described = result.describe()
    return finite(
        {
            "track": TRACK,
            "package_version": __version__,
            "versions": provenance(),
            "command": command,
            "configuration": {
                "seeds": result.seeds,
                "duration_s": result.duration,
                "track_duration_s": TRACK_DURATION,
                "reference": result.reference,
                "metric": METRIC,
                "n_resamples": result.n_resamples,
                "confidence": DEFAULT_CONFIDENCE,
                "alpha": DEFAULT_ALPHA,
                "workers": workers,
                "policies": dict(policies),
            },
            "env_ids": sorted({s["env_id"] for s in described["scenarios"].values()}),
            "wall_time_s": wall,
            **described,
        }
    )


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x * 100:+.1f} %"


def comparison_cell(vs: Mapping[str, Any] | None) -> str:
    """A paired comparison in a table cell: mean relative difference, its interval, p and the
    verdict."""
    if vs is None:
        return "reference"
    lo, hi = vs["ci"]
    p = "n/a" if vs["p_value"] is None else f"{vs['p_value']:.2g}"
    return f"{_pct(vs['mean_relative'])} [{_pct(lo)}, {_pct(hi)}], p = {p}: {vs['verdict']}"


def _mrad(x: float | None) -> str:
    return "–" if x is None else f"{x * 1000:.2f}"


def leaderboard_markdown(doc: Mapping[str, Any]) -> str:
    """The Markdown page of a leaderboard document: the ranking, then one table per
    scenario; every number is the JSON's."""
    cfg = doc["configuration"]
    ref = cfg["reference"]
    scenarios = doc["scenarios"]
    rev = (doc["versions"].get("git_revision") or "unknown")[:12]
    lines = [
        f"# Leaderboard: {doc['track']}",
        "",
        f"Made by `{doc['command']}` (phantom-mmac {doc['package_version']}, git {rev}). "
        f"{cfg['seeds']} seeds per scenario, {cfg['duration_s']:g} s episodes"
        + ("" if cfg["duration_s"] == cfg["track_duration_s"] else " (not the track's length)")
        + f". Every policy is compared with `{ref}` seed by seed on `{cfg['metric']}` (RMS of "
        "the joint-error norm over the episode): the mean relative difference (negative: "
        f"smaller errors than {ref}), its {cfg['confidence'] * 100:g} % bootstrap interval "
        f"({cfg['n_resamples']} resamples) and the Wilcoxon signed-rank p; *better* or *worse* "
        f"when the interval excludes 0 and p < {cfg['alpha']:g}. The track and how to enter "
        "it: [benchmark_track.md](benchmark_track.md); the numbers: "
        "[leaderboard.json](leaderboard.json).",
        "",
        "## Ranking",
        "",
        f"By the mean over the scenarios of the relative difference to `{ref}`.",
        "",
        "| rank | policy | mean vs " + ref + " | better / worse / n.d. | "
        + " | ".join(scenarios) + " |",
        "|" + "---|" * (4 + len(scenarios)),
    ]
    for k, row in enumerate(doc["ranking"], start=1):
        label = row["policy"]
        counts = "–" if label == ref else (
            f"{row['better']} / {row['worse']} / {row['not_distinguishable']}"
        )
        cells = [
            comparison_cell(s["policies"][label].get("vs_reference")) for s in scenarios.values()
        ]
        lines.append(
            f"| {k} | {label} | {_pct(row['mean_relative']) if label != ref else 'reference'} "
            f"| {counts} | " + " | ".join(cells) + " |"
        )
    for name, s in scenarios.items():
        seeds = s["seeds"]
        lines += [
            "",
            f"## {name}",
            "",
            f"{s['description']} `{s['env_id']}`, seeds {seeds[0]}–{seeds[-1]}.",
            "",
            f"| policy | RMS ‖e‖ [mrad] | peak e, max joint [mrad] | ∫‖τ‖²dt [N²m²s] | "
            f"diverged | vs {ref} |",
            "|---|---|---|---|---|---|",
        ]
        for label, p in s["policies"].items():
            peak = p["means"]["peak_error"]
            effort = p["means"]["effort"]
            lines.append(
                f"| {label} | {_mrad(p['means'][cfg['metric']])} "
                f"| {_mrad(max(peak) if peak and None not in peak else None)} "
                f"| {'–' if effort is None else f'{effort:.4g}'} "
                f"| {p['diverged']} of {len(seeds)} "
                f"| {p['vs_reference']['sentence'] if 'vs_reference' in p else 'reference'} |"
            )
        failed = {k: p["failure"] for k, p in s["policies"].items() if p["failure"]}
        if failed:
            lines += ["", "Ended by their policy: " + "; ".join(
                f"{k} ({why})" for k, why in failed.items()
            ) + "."]
    return "\n".join(lines) + "\n"


def out_paths(out: Path) -> tuple[Path, Path]:
    """The Markdown and JSON paths of ``--out``; CliError unless it is a ``.md`` file in a
    folder that exists or can be made."""
    if out.suffix != ".md":
        raise CliError(f"--out {out}: expected a .md file (the JSON is written beside it)")
    if out.is_dir():
        raise CliError(f"--out {out}: is a folder; expected a .md file")
    parent = out.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not _writable(parent):
        raise CliError(f"--out {out}: cannot write in {parent}")
    return out, out.with_suffix(".json")


def _writable(folder: Path) -> bool:
    import os

    return os.access(folder, os.W_OK | os.X_OK)


def run(args: argparse.Namespace) -> int:
    """Run the parsed ``leaderboard`` command; the exit status (module docstring)."""
    try:
        with stop_on_signals() as stopper:
            return _leaderboard(args, stopper)
    except CliError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as stop:
        print(f"{PROG}: interrupted by {stop}; nothing written", file=sys.stderr)
        return stop.status


def _leaderboard(args: argparse.Namespace, stopper: Any) -> int:
    if args.list_policies:
        return print_policy_listing()
    md_path, json_path = out_paths(args.out)
    policies, given = chosen_policies(args.policy or [])
    if args.reference not in policies:
        raise CliError(
            f"--reference {args.reference}: not among the policies; accepted: "
            + ", ".join(policies)
        )
    check_given(given, args.duration)
    workers = checked_workers(args.workers)
    start = time.perf_counter()
    try:
        result = run_track(
            policies,
            seeds=args.seeds,
            duration=args.duration,
            workers=workers,
            reference=args.reference,
            n_resamples=DEFAULT_RESAMPLES,
            quiet=args.quiet,
        )
    except PolicySpecError as err:  # a shipped agent whose files cannot be used
        raise CliError(f"policy {err.spec}: {err.cause}") from None
    wall = time.perf_counter() - start
    print_failures([r for c in result.comparisons.values() for r in c.results])
    command = " ".join(["phantom-mmac", *args.argv])
    doc = leaderboard_document(result, policies, command, workers, wall)
    markdown = leaderboard_markdown(doc)
    with stopper.deferred():  # both files, then a signal takes effect
        atomic_write(json_path, to_json(doc))
        atomic_write(md_path, markdown)
    if not args.quiet:
        print(markdown)
    print(f"wrote {md_path} and {json_path}")
    return 0
