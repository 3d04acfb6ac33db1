"""Dask distributed for the commands that scale out (``evaluate --scheduler``, ``sweep
--scheduler``): the command-line options, opening a client, telling a lost scheduler apart.

    --scheduler local              a LocalCluster on this machine, bound to 127.0.0.1 only
    --scheduler tcp://HOST:PORT    an existing cluster's scheduler (``dask scheduler``)
    --scheduler tls://HOST:PORT    the same over TLS, with --tls-ca-file, --tls-cert, --tls-key

dask and distributed are the optional ``cluster`` extra: this module imports them only when a
client is opened, so importing it (and the commands) stays light. Every failure to reach a
cluster is a :class:`ClusterError`, one line naming the address, raised before any task runs.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import socket
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

if TYPE_CHECKING:
    import distributed

LOCAL = "local"
SCHEMES = ("tcp", "tls")
# s: how long a scheduler (and then its first worker) may take to answer, and how long a
# client that lost its scheduler tries to reconnect before its futures are cancelled
CONNECT_TIMEOUT = 10.0
# Workers run one task at a time on one core: the episodes are single-threaded NumPy/numba
# code, and torch's default of one thread per core would fight the other workers for them.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
TLS_OPTIONS = ("tls_ca_file", "tls_cert", "tls_key")


class ClusterError(Exception):
    """A cluster that cannot be used or went away: one line naming the address, e.g.
    ``--scheduler tcp://10.0.0.5:8786: no scheduler answered within 10 s``."""


class SchedulerLost(Exception):
    """The cluster's scheduler went away, or left no worker, while work was out: the command
    keeps what had finished and exits with :attr:`status`."""

    status = 1

    def __init__(self, message: str = "the scheduler went away") -> None:
        super().__init__(message)


def scheduler_address(text: str) -> str:
    """``text`` if it is ``local`` or ``tcp://HOST:PORT`` / ``tls://HOST:PORT`` (argparse type)."""
    if text == LOCAL:
        return text
    try:
        parts = urlsplit(text)
        well_formed = (
            parts.scheme in SCHEMES
            and bool(parts.hostname)
            and parts.port is not None
            and not (parts.path or parts.query or parts.fragment or parts.username)
        )
    except ValueError:  # a port that is not a number in 0..65535
        well_formed = False
    if not well_formed:
        raise argparse.ArgumentTypeError(
            f"expected 'local', tcp://HOST:PORT or tls://HOST:PORT, got {text!r}"
        )
    return text


def add_scheduler_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--scheduler ADDRESS`` and the TLS options (``--tls-ca-file``, ``--tls-cert``,
    ``--tls-key``: the :class:`distributed.Security` of a ``tls://`` address) to ``parser``."""
    group = parser.add_argument_group(
        "cluster (needs the 'cluster' extra: pip install 'phantom-mmac[cluster]')"
    )
    group.add_argument(
        "--scheduler",
        type=scheduler_address,
        metavar="ADDRESS",
        help="run on a Dask distributed cluster: 'local' (a LocalCluster of --workers "
        "processes on 127.0.0.1), tcp://HOST:PORT or tls://HOST:PORT (an existing "
        "scheduler); default: this machine's process pool",
    )
    group.add_argument(
        "--tls-ca-file",
        type=Path,
        metavar="FILE",
        help="with a tls:// scheduler: the PEM certificate of the authority that signed the "
        "cluster's certificates",
    )
    group.add_argument(
        "--tls-cert",
        type=Path,
        metavar="FILE",
        help="with a tls:// scheduler: this client's PEM certificate",
    )
    group.add_argument(
        "--tls-key",
        type=Path,
        metavar="FILE",
        help="with a tls:// scheduler: this client's PEM private key",
    )


def _tls_files(address: str, security_args: Any) -> dict[str, str]:
    """The TLS files named in ``security_args`` (checked readable), {} for tcp:// and local."""
    given = {k: getattr(security_args, k, None) for k in TLS_OPTIONS}
    given = {k: v for k, v in given.items() if v is not None}
    flags = {k: "--" + k.replace("_", "-") for k in TLS_OPTIONS}
    if not address.startswith("tls://"):
        if given:
            raise ClusterError(
                f"--scheduler {address}: {flags[next(iter(given))]} goes with a tls:// address"
            )
        return {}
    missing = [flags[k] for k in TLS_OPTIONS if k not in given]
    if missing:
        raise ClusterError(f"--scheduler {address}: a tls:// address needs {', '.join(missing)}")
    for key, path in given.items():
        if not (Path(path).is_file() and os.access(path, os.R_OK)):
            raise ClusterError(f"--scheduler {address}: {flags[key]} {path}: cannot read the file")
    return {k: str(v) for k, v in given.items()}


def _import_distributed(address: str) -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ClusterError(
            f"--scheduler {address}: needs the 'cluster' extra (dask, distributed): {exc}"
        ) from None
    return distributed


def _probe(address: str) -> None:
    """ClusterError at once if nothing listens at ``address`` (refused, unknown host), and
    within ``CONNECT_TIMEOUT`` if a tcp:// port accepts but does not speak."""
    parts = urlsplit(address)
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=CONNECT_TIMEOUT) as s:
            # a scheduler speaks first (its handshake); a silent port could hold the client's
            # own handshake forever (seen under load), so it is refused here. TLS waits for us.
            if parts.scheme == "tcp" and not s.recv(1):
                raise ClusterError(f"--scheduler {address}: closed the connection unanswered")
    except socket.gaierror as err:
        raise ClusterError(f"--scheduler {address}: unknown host ({err.strerror})") from None
    except TimeoutError:
        raise ClusterError(
            f"--scheduler {address}: no scheduler answered within {CONNECT_TIMEOUT:g} s"
        ) from None
    except OSError as err:
        raise ClusterError(f"--scheduler {address}: cannot connect ({err.strerror})") from None


def _one_torch_thread() -> None:
    """Run on every worker: one torch thread where torch is already loaded (a new import
    reads OMP_NUM_THREADS, set here for the processes the worker starts)."""
    os.environ.update(WORKER_ENV)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def dask_setup(worker: Any) -> None:
    """distributed's preload hook, run in each worker process a LocalCluster of
    :func:`open_client` starts: SIGINT ignored there (as the process pool's workers do)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _quiet_logs() -> Iterator[None]:
    """distributed logs a lost connection as a traceback on stderr; the commands say it in one
    line. Its loggers set their own levels, so the handlers they share are silenced instead."""
    handlers = logging.getLogger("distributed").handlers
    levels = [h.level for h in handlers]
    for h in handlers:
        h.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for h, level in zip(handlers, levels, strict=True):
            h.setLevel(level)


@contextlib.contextmanager
def open_client(
    address: str, *, n_workers: int = 2, security_args: Any = None
) -> Iterator[distributed.Client]:
    """A :class:`distributed.Client` of the cluster at ``address``, closed (with the cluster
    it started, for ``local``) when the block ends.

    ``local`` starts a LocalCluster of ``n_workers`` worker processes with one thread each,
    bound to 127.0.0.1 (no dashboard). Any other address connects to its scheduler, over TLS
    with the files of ``security_args`` (the namespace :func:`add_scheduler_arguments` filled:
    ``tls_ca_file``, ``tls_cert``, ``tls_key``). ClusterError, before anything runs, if the
    extra is missing, the scheduler does not answer or no worker joins within
    ``CONNECT_TIMEOUT``. Every worker gets OMP_NUM_THREADS=1 and one torch thread."""
    tls = _tls_files(address, security_args)
    distributed = _import_distributed(address)
    with contextlib.ExitStack() as stack:
        stack.enter_context(_quiet_logs())
        if address == LOCAL:
            try:
                cluster = distributed.LocalCluster(
                    n_workers=n_workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    # the scheduler's HTTP server (health, metrics) runs without the
                    # dashboard too: on a free loopback port, not on a busy :8787
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    env=WORKER_ENV,
                    # workers without Ctrl-C (it reaches the whole process group): the command
                    # decides what an interruption means and closes the cluster
                    preload=[__name__],
                    silence_logs=logging.CRITICAL,
                )
            except (RuntimeError, OSError, TimeoutError) as err:
                raise ClusterError(
                    f"--scheduler local: the LocalCluster did not start ({err})"
                ) from None
            stack.enter_context(cluster)
            client = stack.enter_context(distributed.Client(cluster))
        else:
            _probe(address)
            security = None
            if tls:
                security = distributed.Security(
                    tls_ca_file=tls["tls_ca_file"],
                    tls_client_cert=tls["tls_cert"],
                    tls_client_key=tls["tls_key"],
                    require_encryption=True,
                )
            try:
                client = distributed.Client(address, timeout=CONNECT_TIMEOUT, security=security)
            except (OSError, TimeoutError) as err:
                raise ClusterError(
                    f"--scheduler {address}: no scheduler answered within {CONNECT_TIMEOUT:g} s "
                    f"({type(err).__name__})"
                ) from None
            stack.enter_context(client)
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError):
                raise ClusterError(
                    f"--scheduler {address}: no worker joined within {CONNECT_TIMEOUT:g} s"
                ) from None
        client.run(_one_torch_thread)
        yield client


def scheduler_lost(exc: BaseException) -> bool:
    """Whether ``exc``, raised while waiting for a cluster's results, means the scheduler
    went away rather than an error of the task itself: the client's connection closed, or it
    cancelled its futures when the connection was lost (``FutureCancelledError``, reason
    ``scheduler-connection-lost``: at once when the scheduler's process ends)."""
    import concurrent.futures

    try:
        from distributed.comm.core import CommClosedError
    except ImportError:  # no distributed, so no cluster to lose
        return False
    return isinstance(exc, (CommClosedError, concurrent.futures.CancelledError))
