"""The run-time pieces the commands share (phantom_mmac/_runtime.py): the output folder lock,
and the stop on a signal.

A lock is an operating-system lock on ``FOLDER/.lock`` holding the owner's pid: a second claim
is refused naming that pid, and a killed owner's lock does not block the next claim."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest

from phantom_mmac._runtime import (
    RESEND_DELAY,
    FolderError,
    FolderLock,
    Interrupted,
    stop_on_signals,
)

HOLD = (
    "import sys, time\n"
    "from pathlib import Path\n"
    "from phantom_mmac._runtime import FolderLock\n"
    "lock = FolderLock(Path(sys.argv[1]), '--out')\n"
    "print('locked', flush=True)\n"
    "time.sleep(300)\n"
)


def test_a_second_claim_is_refused_naming_the_owner(tmp_path):
    assert FolderLock.owner(tmp_path) is None
    assert not (tmp_path / ".lock").exists()  # asking makes no lock file
    lock = FolderLock(tmp_path, "--out")
    assert (tmp_path / FolderLock.NAME).read_text() == f"{os.getpid()}\n"
    assert FolderLock.owner(tmp_path) == str(os.getpid())
    with pytest.raises(FolderError) as refused:
        FolderLock(tmp_path, "--out")
    assert str(refused.value) == (
        f"--out {tmp_path}: in use by another run (process {os.getpid()}); nothing written"
    )
    lock.release()
    assert FolderLock.owner(tmp_path) is None
    FolderLock(tmp_path, "--out").release()  # free again
    assert [p.name for p in tmp_path.iterdir()] == [".lock"]  # the file stays


def test_a_killed_owner_leaves_no_stale_lock(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], env=env,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "locked\n"
        assert FolderLock.owner(tmp_path) == str(holder.pid)
        with pytest.raises(FolderError, match=f"process {holder.pid}"):
            FolderLock(tmp_path, "--out")
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert FolderLock.owner(tmp_path) is None
    lock = FolderLock(tmp_path, "--out")
    assert (tmp_path / ".lock").read_text() == f"{os.getpid()}\n"  # the pid is ours now
    lock.release()


def test_a_folder_that_cannot_hold_the_lock_file_is_one_line(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    with pytest.raises(FolderError, match=f"--out {a_file}: cannot create .lock"):
        FolderLock(a_file, "--out")


@pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(),
    reason="Python installs signal handlers in the main thread only",
)
def test_a_signal_inside_a_compiler_callback_is_sent_again():
    """A SIGTERM handled inside numba's code-generator callback (where ctypes would drop the
    exception) does not raise there; it comes again and stops the block from plain Python."""
    callback_frame = types.SimpleNamespace(f_globals={"__name__": "numba.core.codegen"})
    returned = False
    with pytest.raises(Interrupted) as caught:
        with stop_on_signals() as stopper:
            stopper(signal.SIGTERM, callback_frame)
            returned = True  # nothing raised inside the callback
            time.sleep(60 * RESEND_DELAY)  # the signal sent again ends this sleep
    assert returned and caught.value.signum == signal.SIGTERM and caught.value.status == 143
