"""The ``phantom-mmac`` command: one argparse parser whose sub-parsers are the commands
``evaluate``, ``leaderboard``, ``train`` and ``sweep``, each added by its module's
``add_parser(commands)`` (:mod:`phantom_mmac.evaluate.cli`,
:mod:`phantom_mmac.evaluate.leaderboard`, :mod:`phantom_mmac.train.cli`,
:mod:`phantom_mmac.train.sweep`) with the function that runs it. ``python -m
phantom_mmac.evaluate`` and ``python -m phantom_mmac.train`` come here too.

This is the top of the package: no module of it imports this one. What the commands share at
run time is in :mod:`phantom_mmac._runtime`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from phantom_mmac._runtime import Interrupted, stop_on_signals

PROG = "phantom-mmac"


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, ``PROG COMMAND: error: …``, and exit status 2 (no
    usage dump). The sub-parsers are of this class too: argparse makes them of the parent's."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """As argparse's, but an argument nobody takes is an error of the parser it was given
        to: argparse would hand a sub-parser's leftovers to ``phantom-mmac``, whose message
        would not name the command."""
        parsed, extra = super().parse_known_args(args, namespace)
        if extra:
            self.error(f"unrecognized arguments: {' '.join(extra)}")
        return parsed, extra


def build_parser() -> OneLineParser:
    """The ``phantom-mmac`` parser with every command's sub-parser; a parsed command line's
    ``handler`` runs it."""
    from phantom_mmac.evaluate import cli as evaluate_cli
    from phantom_mmac.evaluate import leaderboard
    from phantom_mmac.train import cli as train_cli
    from phantom_mmac.train import sweep

    parser = OneLineParser(
        prog=PROG,
        description="PHANToM testbed: evaluate policies, rank them on the benchmark track, "
        "train RL agents, sweep train configs.",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in (evaluate_cli, leaderboard, train_cli, sweep):
        module.add_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``phantom-mmac COMMAND …`` with ``argv`` (default ``sys.argv[1:]``); returns the exit
    status: the command's, 2 (one line) for bad arguments, 0 after ``--help``. A signal while
    the command's modules load ends it with 130/143 and one line, as it would inside the
    command."""
    words = list(sys.argv[1:] if argv is None else argv)
    try:
        with stop_on_signals():
            parser = build_parser()
            try:
                args = parser.parse_args(words)
            except SystemExit as done:  # --help (0) or a bad argument (2, its line printed)
                return done.code if isinstance(done.code, int) else 0
            args.argv = words  # what the run folders record as the command
            return args.handler(args)
    except Interrupted as stop:
        print(f"{PROG}: interrupted by {stop}; nothing written", file=sys.stderr)
        return stop.status


if __name__ == "__main__":
    sys.exit(main())
