"""What the commands that play policies (``evaluate``, ``leaderboard``) share on the command
line: argument types, the ``--policy`` / ``--list-policies`` arguments, the cap on
``--workers`` and the notes on runs a policy ended. Below the command modules, so that one
command does not import another.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from phantom_mmac.evaluate.cli_policies import failure_lines, listing
from phantom_mmac.evaluate.runner import RunResult
from phantom_mmac.policies.registry import POLICY_NAMES

MIN_DURATION = 0.005  # s: one control period
MAX_DURATION = 86_400.0  # s: one day, 17.28 M control steps


def positive_int(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def episode_duration(text: str) -> float:
    """An argparse type: an episode length [s] from one control step to one day."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (MIN_DURATION <= value <= MAX_DURATION):  # also refuses NaN
        raise argparse.ArgumentTypeError(
            f"expected a duration from {MIN_DURATION} s (one control step) to {MAX_DURATION:g} s "
            f"(one day), got {text}"
        )
    return value


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def checked_workers(requested: int, prog: str) -> int:
    """``requested`` capped at the usable cores (said on stderr as ``prog``'s note: more
    processes than cores only add memory, each worker holds its own compiled kernels)."""
    cores = usable_cores()
    if requested <= cores:
        return requested
    print(f"{prog}: note: --workers {requested} capped at {cores} (usable cores)", file=sys.stderr)
    return cores


def add_policy_arguments(p: argparse.ArgumentParser) -> None:
    """``--policy [LABEL=]SPEC`` (repeatable) and ``--list-policies``, as ``evaluate`` and
    ``leaderboard`` take them."""
    p.add_argument(
        "--policy",
        action="append",
        metavar="[LABEL=]SPEC",
        help="policy to run (repeatable, a policy given twice runs once; default: each "
        "scenario's own), under LABEL if given: a fixed "
        f"controller ({', '.join(POLICY_NAMES)}), a learned agent "
        "residual:PATH / switching:PATH / zoo:FOLDER (an rl-zoo3 run of a direct-torque agent), "
        "a plain SB3 zip sb3:ALGO:PATH, the name of an installed plug-in (entry point group "
        "phantom_mmac.policies) or module:attr (a policy object or a zero-argument factory); "
        "plug-ins are built and checked before any episode",
    )
    p.add_argument(
        "--list-policies",
        action="store_true",
        help="print every policy name and spec form with a description, where it comes from "
        "and whether it is stateful, and exit",
    )


def print_policy_listing() -> int:
    """``--list-policies``: the listing on stdout, exit status 0."""
    print(listing())
    return 0


def print_failures(results: Sequence[RunResult], prog: str) -> None:
    """A note on stderr (as ``prog``'s) for each run whose policy ended some of its episodes
    (their reason is in the results written too): the other runs are whole."""
    for line in failure_lines(results):
        print(f"{prog}: note: {line}", file=sys.stderr)
