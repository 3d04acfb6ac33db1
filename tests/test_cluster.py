"""phantom_mmac.cluster: the --scheduler options, opening a client, a lost scheduler."""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import time
import types

import pytest

from phantom_mmac import cluster
from phantom_mmac.cluster import ClusterError, open_client, scheduler_lost

distributed = pytest.importorskip("distributed")


def free_port() -> int:
    """A port nothing listens on (the kernel's pick, closed again)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(exit_on_error=False)
    cluster.add_scheduler_arguments(p)
    return p


@pytest.mark.parametrize(
    "text", ["local", "tcp://127.0.0.1:8786", "tls://scheduler.example:443", "tcp://[::1]:1"]
)
def test_accepted_addresses_are_kept_as_given(text):
    assert parser().parse_args(["--scheduler", text]).scheduler == text


@pytest.mark.parametrize(
    "text",
    ["127.0.0.1:8786", "http://h:1", "tcp://h", "tcp://:8786", "tcp://h:99999", "tcp://h:1/x"],
)
def test_malformed_addresses_are_refused_with_the_accepted_forms(text):
    with pytest.raises(argparse.ArgumentTypeError, match="tcp://HOST:PORT"):
        cluster.scheduler_address(text)


def test_no_scheduler_option_means_none():
    args = parser().parse_args([])
    assert (args.scheduler, args.tls_ca_file, args.tls_cert, args.tls_key) == (None,) * 4


def test_unreachable_address_is_one_line_naming_it_at_once():
    address = f"tcp://127.0.0.1:{free_port()}"
    start = time.monotonic()
    with pytest.raises(ClusterError) as err, open_client(address):
        raise AssertionError("a client opened on a port nothing listens on")
    # refused at once by the probe, not after the client's 10 s timeout
    assert time.monotonic() - start < 0.5 * cluster.CONNECT_TIMEOUT
    message = str(err.value)
    assert message.startswith(f"--scheduler {address}: cannot connect") and "\n" not in message


def test_a_silent_scheduler_times_out_naming_the_address(monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    with socket.socket() as server:  # accepts TCP connections (the kernel does) but never speaks
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        start = time.monotonic()
        with pytest.raises(ClusterError) as err, open_client(address):
            raise AssertionError("a client opened on a silent port")
        took = time.monotonic() - start
    assert str(err.value).startswith(f"--scheduler {address}: no scheduler answered within 1 s")
    assert took < 5  # the 1 s timeout (plus the client's shutdown), not distributed's 30 s


def test_tls_needs_its_three_files_and_tcp_refuses_them(tmp_path):
    address = "tls://127.0.0.1:1"
    args = parser().parse_args(["--scheduler", address, "--tls-cert", str(tmp_path / "c.pem")])
    with pytest.raises(ClusterError, match=r"tls:// address needs --tls-ca-file, --tls-key$"):
        cluster._tls_files(address, args)
    for name in ("ca.pem", "c.pem"):
        (tmp_path / name).write_text("x")
    args = parser().parse_args(
        ["--tls-ca-file", str(tmp_path / "ca.pem"), "--tls-cert", str(tmp_path / "c.pem"),
         "--tls-key", str(tmp_path / "missing.pem")]
    )  # fmt: skip
    with pytest.raises(ClusterError, match=r"--tls-key \S+missing.pem: cannot read the file"):
        cluster._tls_files(address, args)
    with pytest.raises(
        ClusterError, match=r"^--scheduler tcp://h:1: --tls-ca-file goes with a tls"
    ):
        cluster._tls_files("tcp://h:1", args)
    (tmp_path / "missing.pem").write_text("x")
    files = cluster._tls_files(address, args)
    assert files == {k: str(getattr(args, k)) for k in cluster.TLS_OPTIONS}
    assert cluster._tls_files("local", argparse.Namespace()) == {}


def test_without_the_extra_the_message_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ClusterError, match=r"^--scheduler local: needs the 'cluster' extra"):
        with open_client("local"):
            raise AssertionError("opened without distributed")


def test_local_cluster_is_two_one_thread_processes_on_loopback():
    with open_client("local", n_workers=2) as client:
        workers = client.scheduler_info()["workers"]
        assert sorted(w["nthreads"] for w in workers.values()) == [1, 1]
        assert all(addr.startswith("tcp://127.0.0.1:") for addr in workers)
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        pids = client.run(os.getpid)
        assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
        omp = client.run(os.environ.get, "OMP_NUM_THREADS")
        assert set(omp.values()) == {"1"}
        assert client.submit(sum, [1, 2, 3]).result() == 6
        # every port the cluster's processes listen on is on the loopback interface
        import psutil

        listening = [
            c.laddr.ip
            for pid in [os.getpid(), *pids.values()]
            for c in psutil.Process(pid).net_connections("inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert len(listening) >= 3 and set(listening) == {"127.0.0.1"}
        scheduler = client.scheduler.address
    # the block's end closed the cluster: nothing listens there any more
    with pytest.raises(ClusterError, match="cannot connect"):
        cluster._probe(scheduler)


def test_lost_scheduler_errors_are_told_from_task_errors():
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError

    lost = FutureCancelledError("k", reason="scheduler-connection-lost", msg="")
    assert scheduler_lost(lost) and scheduler_lost(CommClosedError("closed"))
    # what a task itself raises is re-raised as such: not a lost scheduler
    for exc in (ValueError("bad"), FileNotFoundError("x"), ZeroDivisionError(), KeyError("k")):
        assert not scheduler_lost(exc)


def test_workers_get_one_torch_thread(monkeypatch):
    calls = []
    monkeypatch.setitem(sys.modules, "torch", types.SimpleNamespace(set_num_threads=calls.append))
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    cluster._one_torch_thread()
    assert calls == [1]
    assert os.environ["OMP_NUM_THREADS"] == "1"


def _certificates(folder) -> dict[str, str]:
    """A throw-away CA and one certificate it signed for 127.0.0.1 (PEM files, by openssl)."""

    def openssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out",
            "ca.pem", "-days", "1", "-subj", "/CN=phantom-test-ca")  # fmt: skip
    openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "key.pem", "-out", "cert.csr",
            "-subj", "/CN=127.0.0.1")  # fmt: skip
    (folder / "san.cnf").write_text("subjectAltName=IP:127.0.0.1\n")
    openssl("x509", "-req", "-in", "cert.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
            "-CAcreateserial", "-out", "cert.pem", "-days", "1", "-extfile", "san.cnf")  # fmt: skip
    names = {"tls_ca_file": "ca.pem", "tls_cert": "cert.pem", "tls_key": "key.pem"}
    return {k: str(folder / v) for k, v in names.items()}


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for certificates")
def test_a_tls_scheduler_is_reached_with_the_three_files(tmp_path):
    files = _certificates(tmp_path)
    flags = [x for k, v in files.items() for x in ("--" + k.replace("_", "-"), v)]
    address = f"tls://127.0.0.1:{free_port()}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    port = address.rsplit(":", 1)[1]
    procs = [
        subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                          "127.0.0.1", "--port", port, "--protocol", "tls", "--no-dashboard",
                          *flags], **quiet),
        subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                          "--nthreads", "1", "--no-dashboard", *flags], **quiet),
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while True:  # the scheduler's port open
            try:
                cluster._probe(address)
                break
            except ClusterError:
                assert time.monotonic() < deadline, "the TLS scheduler did not start"
                time.sleep(0.5)
        args = parser().parse_args(["--scheduler", address, *flags])
        with open_client(address, security_args=args) as client:
            assert client.scheduler.address == address
            assert client.submit(sum, [1, 2, 3]).result() == 6
        # without the client's certificate the same scheduler is refused
        with pytest.raises(ClusterError, match=r"needs --tls-ca-file, --tls-cert, --tls-key$"):
            with open_client(address, security_args=argparse.Namespace()):
                pass
    finally:
        for p in procs:
            p.kill()
            p.wait()
