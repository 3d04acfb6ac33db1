"""The ``phantom-mmac`` command: ``phantom-mmac evaluate …`` and ``phantom-mmac train …``."""

from __future__ import annotations

import sys
from collections.abc import Sequence

USAGE = "usage: phantom-mmac {evaluate,train} [options]   (phantom-mmac COMMAND --help)"


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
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
    print(f"phantom-mmac: error: unknown command {command!r}; {USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
