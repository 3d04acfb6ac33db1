"""``python -m phantom_mmac.train``: the same as ``phantom-mmac train``."""

import sys

from phantom_mmac.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
