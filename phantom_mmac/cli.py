"""The ``phantom-mmac`` command: one argparse parser whose sub-parsers are the commands
``evaluate``, ``leaderboard``, ``train`` and ``sweep``, each added by its module's
``add_parser(commands)`` (:mod:`phantom_mmac.evaluate.cli`,
:mod:`phantom_mmac.evaluate.leaderboard`, :mod:`phantom_mmac.train.cli`,
:mod:`phantom_mmac.train.sweep`) with the function that runs it, and ``schema``, which prints
the JSON Schema of a train config, sweep or study file (:mod:`phantom_mmac.schemas`).
``python -m phantom_mmac.evaluate`` and ``python -m phantom_mmac.train`` come here too.

This is the top of the package: no module of it imports this one. What the commands share at
run time is in :mod:`phantom_mmac._runtime`.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from phantom_mmac._runtime import Interrupted, stop_on_signals

PROG = "phantom-mmac"
#: the files ``phantom-mmac schema KIND`` describes
SCHEMA_FILES = {
    "train": "a train config file (phantom-mmac train --config)",
    "sweep": "a sweep file (phantom-mmac sweep --config)",
    "study": "a study file (phantom-mmac evaluate --study)",
}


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
        "train RL agents, sweep train configs, print the schemas of their files.",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in (evaluate_cli, leaderboard, train_cli, sweep):
        module.add_parser(commands)
    what = "Print the JSON Schema of a config file (for editors and validators)."
    schema = commands.add_parser("schema", help=what, description=what)
    schema.add_argument(
        "kind", choices=SCHEMA_FILES, help="; ".join(f"{k}: {v}" for k, v in SCHEMA_FILES.items())
    )
    schema.set_defaults(handler=print_schema)
    return parser


def json_schema(kind: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the files of ``kind`` (:data:`SCHEMA_FILES`)."""
    if kind == "train":
        from phantom_mmac.schemas.train import file_json_schema
    elif kind == "sweep":
        from phantom_mmac.schemas.sweep import file_json_schema
    else:
        from phantom_mmac.schemas.study import file_json_schema
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **file_json_schema()}


def print_schema(args: argparse.Namespace) -> int:
    """``phantom-mmac schema KIND``: the JSON Schema on stdout."""
    print(json.dumps(json_schema(args.kind), indent=2))
    return 0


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
