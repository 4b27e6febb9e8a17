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
