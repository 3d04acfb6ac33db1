"""What the commands share at run time: stopping on SIGINT/SIGTERM (:class:`Interrupted`, exit
130/143), claiming an output folder (:func:`make_folder`, :class:`FolderLock`) and the one-line
error of a bad command line (:class:`CliError`).

A leaf: it imports no module of the package, so the commands and the modules below them can all
use it without importing the command dispatcher (:mod:`phantom_mmac.cli`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import filelock

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# Python code that C calls back through ctypes, where an exception is printed and dropped
# ("Exception ignored on calling ctypes callback"): LLVM calls numba's code generator back
# while it compiles a kernel. A signal that lands there is sent again a moment later.
CALLBACK_MODULES = ("llvmlite", "numba.core.codegen")
RESEND_DELAY = 0.05  # s


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: the command stops with exit status ``128 + signal number``
    (130, 143). A BaseException like KeyboardInterrupt, so no ``except Exception`` swallows it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def status(self) -> int:
        return 128 + self.signum


class _Stopper:
    """The handler of SIGINT and SIGTERM: raises :class:`Interrupted`, or, inside
    :meth:`deferred`, remembers the signal and raises it when the block ends."""

    def __init__(self) -> None:
        self.depth = 0
        self.pending: int | None = None

    def __call__(self, signum: int, frame: Any) -> None:
        if self.depth:
            self.pending = self.pending or signum
            return
        if frame is not None and frame.f_globals.get("__name__", "").startswith(CALLBACK_MODULES):
            resend = threading.Timer(RESEND_DELAY, os.kill, (os.getpid(), signum))
            resend.daemon = True
            resend.start()
            return
        raise Interrupted(signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Signals wait until the block is done (a file set is written whole, then we stop)."""
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if not self.depth and self.pending is not None:
            signum, self.pending = self.pending, None
            raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[_Stopper]:
    """Inside the block SIGINT and SIGTERM raise :class:`Interrupted` (the previous handlers
    come back afterwards). Outside the main thread, where Python cannot install handlers,
    the handlers stay as they are and ``deferred`` still works."""
    stopper = _Stopper()
    if threading.current_thread() is not threading.main_thread():
        yield stopper
        return
    previous = {s: signal.signal(s, stopper) for s in STOP_SIGNALS}
    try:
        yield stopper
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class CliError(Exception):
    """A bad command line: reported as one line, exit status 2."""


def ignore_stop_signals() -> None:
    """For worker processes: Ctrl-C reaches the whole process group, but only the parent
    decides what an interruption means (it keeps what finished and ends the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class FolderError(Exception):
    """An output folder that cannot be made, written, or is in use: one line, exit 2."""


def check_folder(folder: Path, flag: str) -> None:
    """FolderError (naming ``flag``) if :func:`make_folder` could not make ``folder``: it is a
    file, lies under a file, or its nearest existing parent is not writable. Creates nothing."""
    if folder.exists() and not folder.is_dir():
        raise FolderError(f"{flag} {folder}: exists and is not a folder")
    parent = folder.absolute()
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise FolderError(f"{flag} {folder}: a parent of it is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise FolderError(f"{flag} {folder}: {parent} is not writable")


def make_folder(folder: Path, flag: str) -> bool:
    """Create ``folder`` and its parents if needed; True if this call created it (exactly one
    of several racing processes gets True). FolderError naming ``flag`` if it is a file, lies
    under a file, or cannot be created or written."""
    created = True
    try:
        folder.mkdir(parents=True)
    except FileExistsError:
        if not folder.is_dir():
            raise FolderError(f"{flag} {folder}: exists and is not a folder") from None
        created = False
    except NotADirectoryError:
        raise FolderError(f"{flag} {folder}: a parent of it is a file, not a folder") from None
    except OSError as err:
        raise FolderError(f"{flag} {folder}: cannot create it ({err.strerror})") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise FolderError(f"{flag} {folder}: not writable")
    return created


def in_use(folder: Path, flag: str, owner: str) -> str:
    """The message for a folder another process owns."""
    return f"{flag} {folder}: in use by another run (process {owner}); nothing written"


class FolderLock:
    """An exclusive claim on ``folder``: an operating-system lock on ``folder/.lock`` (filelock's
    native lock, ``flock`` on POSIX), the file holding the owner's pid. The system drops the lock
    when the owner exits, even on SIGKILL, so a lock is never stale; no soft lock (a marker
    file), which a killed owner would leave behind. The file itself stays: removing it would let
    two processes lock two inodes."""

    NAME = ".lock"

    def __init__(self, folder: Path, flag: str) -> None:
        self.path = folder / self.NAME
        self._lock: filelock.BaseFileLock | None = _os_lock(self.path, on_acquired=_write_pid)
        try:
            self._lock.acquire(blocking=False)
        except filelock.Timeout:
            self._lock = None
            raise FolderError(in_use(folder, flag, _recorded_pid(self.path))) from None
        except OSError as err:
            self._lock = None
            why = err.strerror
            raise FolderError(f"{flag} {folder}: cannot create {self.NAME} ({why})") from None

    @classmethod
    def owner(cls, folder: Path) -> str | None:
        """The pid written by the process that holds ``folder``'s lock, None if none does."""
        path = folder / cls.NAME
        if not path.is_file():
            return None  # no lock file: nobody ever claimed it (and the probe must not make one)
        probe = _os_lock(path)
        try:
            probe.acquire(blocking=False)
        except filelock.Timeout:
            return _recorded_pid(path)
        except OSError:
            return None
        probe.release()
        return None

    def release(self) -> None:
        """Give the folder up."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None


def _os_lock(path: Path, on_acquired: Callable[[int], None] | None = None) -> filelock.FileLock:
    # thread_local=False: the claim belongs to the process, whichever thread releases it
    return filelock.FileLock(
        path,
        thread_local=False,
        fallback_to_soft=False,
        preserve_lock_file=True,
        on_acquired=on_acquired,
    )


def _write_pid(fd: int) -> None:
    """Replace the lock file's content by this process's pid (``fd``: the locked file)."""
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    os.write(fd, f"{os.getpid()}\n".encode())


def _recorded_pid(path: Path) -> str:
    """The pid the lock's owner wrote, "?" if it cannot be read (yet)."""
    try:
        return path.read_text(errors="replace").strip() or "?"
    except OSError:
        return "?"
