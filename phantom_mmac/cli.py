"""The ``phantom-mmac`` command: ``phantom-mmac evaluate …``, ``train …`` and ``sweep …``.
What the commands share at run time is in :mod:`phantom_mmac._runtime`."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from phantom_mmac._runtime import Interrupted, stop_on_signals

USAGE = "usage: phantom-mmac {evaluate,train,sweep} [options]   (phantom-mmac COMMAND --help)"


def main(argv: Sequence[str] | None = None) -> int:
    """``phantom-mmac COMMAND …``; returns the exit status (a signal while the command's
    modules load ends it with 130/143 and one line, as it would inside the command)."""
    try:
        with stop_on_signals():
            return _dispatch(list(sys.argv[1:] if argv is None else argv))
    except Interrupted as stop:
        print(f"phantom-mmac: interrupted by {stop}; nothing written", file=sys.stderr)
        return stop.status


def _dispatch(args: list[str]) -> int:
    if not args or args[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command == "evaluate":
        from phantom_mmac.evaluate.cli import main as evaluate_main

        return evaluate_main(rest)
    if command == "train":
        try:
            from phantom_mmac.train.cli import main as train_main
        except ImportError as exc:
            print(f"phantom-mmac train: error: needs the 'rl' extra ({exc})", file=sys.stderr)
            return 2
        return train_main(rest)
    if command == "sweep":
        from phantom_mmac.train.sweep import main as sweep_main

        return sweep_main(rest)
    print(f"phantom-mmac: error: unknown command {command!r}; {USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
