"""``phantom-mmac leaderboard``: every shipped controller (and the shipped agents, when the
``rl`` extra is installed) plus any ``--policy`` on the benchmark track
(:mod:`~phantom_mmac.evaluate.track`), written as a Markdown page and its JSON beside it.

    phantom-mmac leaderboard [--policy [LABEL=]SPEC ...] [--no-shipped]
                             [--out docs/leaderboard.md] [--seeds N] [--duration S]
                             [--workers K] [--reference LABEL] [--quiet]

The JSON (``--out`` with the suffix ``.json``) records the track's version, the package's
version and provenance, the command, the configuration (seeds, duration, reference, metric,
bootstrap resamples, the policies and their specs) and, per scenario, its env id and options,
its seeds, every policy's mean metrics, its per-seed ``METRIC`` and termination reasons, and
its paired comparison with the reference; the Markdown page is made from the JSON alone
(docs/benchmark_track.md). Both files are written atomically, the JSON first; the ranking is
printed unless ``--quiet``. Bad input is one line and exit 2 before any episode;
SIGINT/SIGTERM 130/143, nothing written.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from phantom_mmac._io import atomic_write, provenance, to_json
from phantom_mmac._runtime import CliError, Interrupted, stop_on_signals
from phantom_mmac.evaluate.cli_common import (
    add_policy_arguments,
    checked_workers,
    episode_duration,
    positive_int,
    print_failures,
    print_policy_listing,
)
from phantom_mmac.evaluate.cli_policies import policy_runs, split_label
from phantom_mmac.evaluate.policy_sources import PolicySpecError, checked_policy, resolve
from phantom_mmac.evaluate.statistics import (
    DEFAULT_ALPHA,
    DEFAULT_CONFIDENCE,
    DEFAULT_RESAMPLES,
    NOT_DISTINGUISHABLE,
    change_words,
)
from phantom_mmac.evaluate.track import (
    DEFAULT_SEEDS,
    METRIC,
    REFERENCE,
    SEED_BLOCK,
    TRACK,
    TRACK_DURATION,
    TRACK_SCENARIOS,
    TrackResult,
    run_track,
)
from phantom_mmac.policies.registry import POLICY_NAMES
from phantom_mmac.pretrained import rl_available, shipped_agents

PROG = "phantom-mmac leaderboard"
DEFAULT_OUT = Path("docs/leaderboard.md")
DESCRIPTION = "Rank the shipped controllers, agents and your policies on the benchmark track."
# the one policy the contract lets see the plant's parameters (the nominal θ): a bound, not an
# entry, and the page says so
PRIVILEGED = "computed_torque"


def track_seeds(text: str) -> int:
    """An argparse type: seeds per track scenario, 2 (the paired test needs two) to
    ``SEED_BLOCK`` (a scenario's block)."""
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
    p.add_argument(
        "--no-shipped",
        action="store_true",
        help="play only the --policy values, the reference among them (a quick look at your "
        "own policies; the page then ranks only those)",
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


def chosen_policies(
    values: Sequence[str], shipped: bool = True
) -> tuple[dict[str, str], dict[str, str]]:
    """``(label → spec, label → the --policy value)`` of the shipped policies (unless not
    ``shipped``) and ``values``; CliError for a spec that does not resolve or a label that is
    taken."""
    policies = shipped_policies() if shipped else {}
    given: dict[str, str] = {}
    unique = list(dict.fromkeys(values))  # a value given twice runs once, as in evaluate
    for value, run in zip(unique, policy_runs(unique), strict=True):
        spec = split_label(value)[1]
        if run.label in policies and policies[run.label] != spec:
            raise CliError(
                f"--policy {value}: label {run.label!r} is a shipped policy's; give it another "
                "label (LABEL=SPEC)"
            )
        policies[run.label] = spec
        given[run.label] = value
    return policies, given


def check_given(given: Mapping[str, str]) -> None:
    """Build every ``--policy`` once per env of the track and check it against the env's
    spaces, before any episode: CliError naming the value and the cause."""
    envs = {(sc.env_id, repr(sc.env_kwargs)): sc for sc in TRACK_SCENARIOS}
    for value in given.values():
        source = resolve(split_label(value)[1])  # resolved once already: cannot fail here
        for sc in envs.values():
            try:
                checked_policy(source, sc.env_id, sc.env_kwargs)
            except PolicySpecError as err:
                raise CliError(f"--policy {value}: {err.cause}") from None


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
                "track_seeds": DEFAULT_SEEDS,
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
    return "–" if x is None else change_words(x, 1)


def comparison_cell(vs: Mapping[str, Any] | None) -> str:
    """A paired comparison in a ranking cell: the mean relative difference [its interval],
    p; in bold when the verdict holds (the interval excludes 0 and p < alpha)."""
    if vs is None:
        return "reference"
    lo, hi = vs["ci"]
    p = "n/a" if vs["p_value"] is None else f"{vs['p_value']:.2g}"
    text = f"{_pct(vs['mean_relative'])} [{_pct(lo)} to {_pct(hi)}], p = {p}"
    return text if vs["verdict"] == NOT_DISTINGUISHABLE else f"**{text}**"


def _mrad(x: float | None) -> str:
    return "–" if x is None else f"{x * 1000:.2f}"


def _peak(values: Sequence[float | None] | None) -> float | None:
    """The largest joint's mean peak error (None unless every joint has one)."""
    return None if not values or None in values else max(values)


def ranking_lines(doc: Mapping[str, Any]) -> list[str]:
    """The ranking of a leaderboard document as Markdown lines: its sentence and its table."""
    ref = doc["configuration"]["reference"]
    scenarios = doc["scenarios"]
    lines = [
        f"By the mean over the scenarios of the mean relative difference to `{ref}`.",
        "",
        f"| rank | policy | mean vs {ref} | better / worse / n.d. | "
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
        mean = "reference" if label == ref else _pct(row["mean_relative"])
        lines.append(f"| {k} | {label} | {mean} | {counts} | " + " | ".join(cells) + " |")
    return lines


def leaderboard_markdown(doc: Mapping[str, Any]) -> str:
    """The Markdown page of a leaderboard document: the ranking, then one table per
    scenario; every number is the JSON's."""
    cfg = doc["configuration"]
    ref = cfg["reference"]
    scenarios = doc["scenarios"]
    rev = (doc["versions"].get("git_revision") or "unknown")[:12]
    # the track is its seeds and its episode length: another choice gives other numbers
    other = (cfg["seeds"], cfg["duration_s"]) != (cfg["track_seeds"], cfg["track_duration_s"])
    lines = [
        f"# Leaderboard: {doc['track']}",
        "",
        f"Made by `{doc['command']}` (phantom-mmac {doc['package_version']}, git {rev}, "
        f"{doc['wall_time_s']:.0f} s with {cfg['workers']} worker(s)). {cfg['seeds']} seeds per "
        f"scenario, {cfg['duration_s']:g} s episodes"
        + (f" (**not the track's {cfg['track_seeds']} seeds of {cfg['track_duration_s']:g} s: "
           "these are not the track's numbers**)" if other else "")
        + f". Every policy is compared with `{ref}` seed by seed on `{cfg['metric']}`, the RMS "
        "of the joint-error norm over the episode: the mean over the seeds of the relative "
        f"difference, as lower or higher than {ref}'s (lower: smaller errors), its "
        f"{cfg['confidence'] * 100:g} % bootstrap interval ({cfg['n_resamples']} resamples) "
        "and the two-sided Wilcoxon signed-rank p. A difference counts (bold; *better* / "
        f"*worse*) only when the interval excludes 0 and p < {cfg['alpha']:g}, else it is "
        "*not distinguishable*. The track and how to enter it: "
        "[benchmark_track.md](benchmark_track.md); every number here and the per-seed "
        "values: [leaderboard.json](leaderboard.json).",
        "",
        "## Ranking",
        "",
        *ranking_lines(doc),
    ]
    if PRIVILEGED in cfg["policies"]:
        lines += [
            "",
            f"`{PRIVILEGED}` is handed the nominal θ, which no other policy may use "
            "(docs/policy_contract.md): it is the ideal reference, not an entry.",
        ]
    for name, s in scenarios.items():
        seeds = s["seeds"]
        lines += [
            "",
            f"## {name}",
            "",
            f"{s['description']} `{s['env_id']}`, seeds {seeds[0]}–{seeds[-1]}.",
            "",
            f"| policy | RMS ‖e‖ [mrad] | peak e, max joint [mrad] | ∫‖τ‖²dt [N²m²s] | "
            f"diverged | RMS ‖e‖ vs {ref}'s |",
            "|---|---|---|---|---|---|",
        ]
        for label, p in s["policies"].items():
            effort = p["means"]["effort"]
            vs = p["vs_reference"]["sentence"] if "vs_reference" in p else "reference"
            lines.append(
                f"| {label} | {_mrad(p['means'][cfg['metric']])} "
                f"| {_mrad(_peak(p['means']['peak_error']))} "
                f"| {'–' if effort is None else f'{effort:.4g}'} "
                f"| {p['diverged']} of {len(seeds)} | {vs} |"
            )
        failed = {k: p["failure"] for k, p in s["policies"].items() if p["failure"]}
        if failed:
            lines += ["", "Episodes ended by their policy: " + "; ".join(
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
    policies, given = chosen_policies(args.policy or [], shipped=not args.no_shipped)
    if args.reference not in policies:
        if not policies:
            raise CliError("--no-shipped: name the policies with --policy, the reference among "
                           f"them (--policy {args.reference})")
        raise CliError(
            f"--reference {args.reference}: not among the policies; accepted: "
            + ", ".join(policies)
        )
    check_given(given)
    workers = checked_workers(args.workers, PROG)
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
    print_failures([r for c in result.comparisons.values() for r in c.results], PROG)
    command = " ".join(["phantom-mmac", *args.argv])
    doc = leaderboard_document(result, policies, command, workers, wall)
    markdown = leaderboard_markdown(doc)
    with stopper.deferred():  # both files, then a signal takes effect
        atomic_write(json_path, to_json(doc))
        atomic_write(md_path, markdown)
    if not args.quiet:  # the ranking; the scenarios' tables are in the page
        print("\n".join(ranking_lines(doc)) + "\n")
    print(f"wrote {md_path} and {json_path}")
    return 0
