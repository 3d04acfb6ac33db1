"""``python -m phantom_mmac.evaluate``: the same as ``phantom-mmac evaluate``."""

import sys

from phantom_mmac.cli import main

if __name__ == "__main__":
    sys.exit(main(["evaluate", *sys.argv[1:]]))
