"""The Dask executor: results in order, and numba's thread count set per task (not by changing
NUMBA_NUM_THREADS, which numba refuses once its threads have started)."""

from __future__ import annotations

import os

import numba
import pytest

from adrswarm._jit import get_threads, set_threads
from adrswarm.design.executor import THREADS_VARIABLE, _call_with_threads, open_client, run_all


def _worker_report(i):
    """In a worker: the thread count in force, whether NUMBA_NUM_THREADS was touched, and a
    parallel kernel compiled and run there (numba checks its environment at every compilation)."""
    import numpy as np

    @numba.njit(parallel=True, cache=False)
    def total(x):
        s = 0.0
        for k in numba.prange(x.shape[0]):
            s += x[k]
        return s

    return i, numba.get_num_threads(), os.environ.get("NUMBA_NUM_THREADS"), total(np.ones(1000))


def test_a_task_gets_the_thread_count_from_the_variable(monkeypatch):
    before = get_threads()
    try:
        monkeypatch.setenv(THREADS_VARIABLE, "1")
        assert _call_with_threads(lambda _: get_threads(), None) == 1
        # More than numba has is capped, not an error.
        monkeypatch.setenv(THREADS_VARIABLE, "999")
        assert _call_with_threads(lambda _: get_threads(), None) == numba.config.NUMBA_NUM_THREADS
        set_threads(1)
        monkeypatch.delenv(THREADS_VARIABLE)
        assert _call_with_threads(lambda _: get_threads(), None) == 1  # unset: left as it is
    finally:
        set_threads(before)


@pytest.mark.timeout(180)
def test_local_process_workers_split_the_cores_without_touching_numba_env():
    cores = os.cpu_count() or 1
    with open_client(workers=2) as client:
        # Two rounds: the second compiles again in workers whose numba threads are running.
        reports = run_all(_worker_report, list(range(6)), client)
        reports += run_all(_worker_report, list(range(6, 8)), client)
    assert [r[0] for r in reports] == list(range(8))
    assert {r[1] for r in reports} == {min(max(1, cores // 2), numba.config.NUMBA_NUM_THREADS)}
    assert {r[2] for r in reports} == {os.environ.get("NUMBA_NUM_THREADS")}  # inherited, never set
    assert all(r[3] == 1000.0 for r in reports)


def _square(x):
    return x * x


@pytest.mark.timeout(180)
def test_the_process_cluster_speaks_tls_on_localhost_only_to_holders_of_its_credentials():
    from distributed import Client
    from distributed.security import Security

    with open_client(workers=1, processes=True) as client:
        address = client.scheduler.address
        assert address.startswith("tls://127.0.0.1:")
        assert client.security.require_encryption
        # Another user of the machine: no credentials (no TLS context at all), plain TCP, or
        # credentials of its own (mutual TLS: the scheduler accepts only its own CA's certificates).
        with pytest.raises(OSError, match="TLS certificate does not match"):
            Client(address, security=Security.temporary(), timeout="3s", set_as_default=False)
        with pytest.raises(OSError):
            Client(address.replace("tls://", "tcp://"), timeout="3s", set_as_default=False)
        # The holder of the cluster's credentials connects and runs tasks.
        with Client(address, security=client.security, timeout="30s") as other:
            assert other.submit(_square, 7).result(timeout=60) == 49
        assert run_all(_square, [1, 2, 3], client) == [1, 4, 9]
        workers = client.scheduler_info()["workers"]
        assert workers and all(w.startswith("tls://127.0.0.1:") for w in workers)
        with pytest.raises(TypeError, match="TLS expects a `ssl_context`"):
            Client(address, timeout="3s", set_as_default=False)  # (a failed default Client would outlive it)


def test_the_default_cluster_is_threads_of_this_process_unreachable_from_outside():
    with open_client(workers=2) as client:
        cluster = client.cluster
        assert client.scheduler.address.startswith("inproc://")
        assert all(w.startswith("inproc://") for w in client.scheduler_info()["workers"])
        # The HTTP servers Dask starts anyway listen on the loopback interface only.
        servers = [cluster.scheduler.http_server] + [w.http_server for w in cluster.workers.values()]
        hosts = {s.getsockname()[0] for server in servers for s in server._sockets.values()}
        assert hosts == {"127.0.0.1"}
        # Each worker's tasks get cores // workers numba threads (numba keeps them per thread).
        expected = min(max(1, (os.cpu_count() or 1) // 2), numba.config.NUMBA_NUM_THREADS)
        assert {r[1] for r in run_all(_worker_report, list(range(4)), client)} == {expected}


def test_only_the_heartbeat_error_of_a_closed_connection_is_dropped():
    """The worker's heartbeat error at cluster close (a CommClosedError: the scheduler dropped
    the connection) is filtered out; the same message with another cause, and other records,
    are kept."""
    import logging
    import sys

    from distributed.comm.core import CommClosedError

    from adrswarm.design.workers import HEARTBEAT_MESSAGE, _ClosedHeartbeat

    def record(message, error):
        try:
            raise error
        except OSError:
            info = sys.exc_info()
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, message, (), info)

    keep = _ClosedHeartbeat().filter
    assert not keep(record(HEARTBEAT_MESSAGE + ".", CommClosedError("in <TLS (closed)>: Stream is closed")))
    assert keep(record(HEARTBEAT_MESSAGE + ".", TimeoutError("no answer")))
    assert keep(record("Some other failure", CommClosedError("closed")))
    assert keep(logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, HEARTBEAT_MESSAGE, (), None))
