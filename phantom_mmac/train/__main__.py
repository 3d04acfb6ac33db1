"""``python -m phantom_mmac.train``: the ``train`` command."""

from phantom_mmac.train.cli import main

raise SystemExit(main())
