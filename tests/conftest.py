"""Suite-wide set-up: with xdist, numba's cache is filled once before the workers start.

The kernels are compiled with ``cache=True`` into files next to the sources. On an empty cache
every xdist worker, and every command or Dask worker a test starts, would compile the same
kernels again; instead the controller runs the two groups of tests/warm_numba_cache.py first,
side by side (distinct kernels, one per core), so the tests load the kernels. A kernel it misses
is compiled by the first test that needs it, as without it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

WARM = Path(__file__).with_name("warm_numba_cache.py")
TIMEOUT = 600  # s: a compile that hangs fails here, not in every worker


def _run(groups: list[str]) -> list[str]:
    """Run the warm-up ``groups`` side by side; the error lines of those that failed."""
    procs = [
        subprocess.Popen([sys.executable, str(WARM), group], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
        for group in groups
    ]
    errors = []
    for group, proc in zip(groups, procs, strict=True):
        _, err = proc.communicate(timeout=TIMEOUT)
        if proc.returncode:
            last = err.strip().splitlines()[-1] if err.strip() else f"exit {proc.returncode}"
            errors.append(f"{group}: {last}")
    return errors


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session: pytest.Session) -> None:
    config = session.config
    distributed = getattr(config.option, "numprocesses", None) and not hasattr(
        config, "workerinput"
    )
    if not distributed or config.option.collectonly:
        return
    errors = _run(["env", "policies"])
    if errors:  # the tests compile what was missed, and show the failure where it lies
        reporter = config.pluginmanager.get_plugin("terminalreporter")
        reporter.write_line("numba cache warm-up failed: " + "; ".join(errors), yellow=True)
