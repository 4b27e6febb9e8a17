r"""Running many model evaluations on ``dask.distributed``.

Every sweep, ensemble and population-based optimizer goes through :func:`open_client` and
:func:`run_all`: a :class:`distributed.LocalCluster` of worker processes by default, or an
existing scheduler by address (``tcp://host:port``), or a Client the caller already holds.
Results come back in submission order; a tqdm bar shows progress as they finish.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
from collections.abc import Callable, Iterator, Sequence

__all__ = ["open_client", "run_all", "DEFAULT_WORKERS", "THREADS_VARIABLE"]

#: Worker processes of the default LocalCluster.
DEFAULT_WORKERS = 2

#: Environment variable read by every task: the numba threads it may use (unset: all of them).
#: Not NUMBA_NUM_THREADS itself: numba compares that variable with its thread pool at every
#: compilation and refuses to compile once they differ, which a worker's environment set after
#: its start made happen (seen in full reproductions).
THREADS_VARIABLE = "ADRSWARM_NUMBA_THREADS"


@contextlib.contextmanager
def open_client(
    client=None, scheduler: str | None = None, workers: int | None = None, processes: bool = True
) -> Iterator:
    """A ``distributed.Client``: ``client`` as given, one connected to ``scheduler``, or a new
    LocalCluster of ``workers`` (default 2) single-threaded worker processes that is closed on exit.

    Local workers get ``ADRSWARM_NUMBA_THREADS = cores // workers`` so that parallel kernels in
    several workers do not oversubscribe the machine (workers of another cluster may set it too).
    """
    if client is not None and scheduler is not None:
        raise ValueError("give a client or a scheduler address, not both")
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler, timeout="30s") as c:
            yield c
        return
    n = DEFAULT_WORKERS if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    threads = str(max(1, (os.cpu_count() or 1) // n))
    kwargs = {"env": {THREADS_VARIABLE: threads, "OMP_NUM_THREADS": "1"}} if processes else {}
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=processes,
        dashboard_address=None,
        # The scheduler serves /health on an HTTP port even without a dashboard: take a free one,
        # not 8787, which another cluster on the machine may hold.
        scheduler_kwargs={"dashboard_address": ":0"},
        silence_logs=logging.ERROR,
        **kwargs,
    )
    try:
        with Client(cluster) as c:
            yield c
    finally:
        cluster.close()


def run_all(func: Callable, items: Sequence, client, *, progress: bool = False, desc: str = "runs") -> list:
    """``[func(item) for item in items]`` on the cluster behind ``client``, in order.

    An exception in any task is raised here after the remaining tasks are cancelled.
    """
    from distributed import as_completed
    from tqdm.auto import tqdm

    if not items:
        return []
    futures = client.map(functools.partial(_call_with_threads, func), list(items), pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    out: list = [None] * len(futures)
    try:
        with tqdm(total=len(futures), desc=desc, disable=not progress, unit="run") as bar:
            for future in as_completed(futures):
                out[index[future.key]] = future.result()
                bar.update(1)
    except BaseException:
        client.cancel(futures)
        raise
    return out


def _call_with_threads(func: Callable, item):
    """``func(item)`` with numba's thread count for this task from :data:`THREADS_VARIABLE`."""
    value = os.environ.get(THREADS_VARIABLE)
    if value:
        import numba

        from adrswarm._jit import set_threads

        set_threads(max(1, min(int(value), numba.config.NUMBA_NUM_THREADS)))
    return func(item)
