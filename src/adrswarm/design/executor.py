r"""Running many model evaluations on ``dask.distributed``.

Every sweep, ensemble and population-based optimizer goes through :func:`open_client` and
:func:`run_all`: a :class:`distributed.LocalCluster` started for the study, an existing scheduler
by address, or a Client the caller already holds. Results come back in submission order; a tqdm
bar shows progress as they finish.

The default LocalCluster runs its workers as **threads of this process** (``processes=False``):
every compiled kernel is ``nogil`` (``adrswarm._jit``), so two threads run two flights at once,
while the cluster starts in a fraction of a second, the package is imported and each numba
kernel loaded from its cache once (not once per worker process), and the Scenario and the
summary of each run cross no process boundary. Its scheduler and workers talk over ``inproc://``,
which nothing outside the process can reach; the HTTP servers Dask always starts listen on
127.0.0.1 only and serve ``/health`` only.

``processes=True`` starts worker processes instead (for models that hold the GIL, or to isolate
runs). That cluster listens on 127.0.0.1 only and speaks TLS with mutual authentication under
credentials made for it (``Security.temporary()``: a fresh key and self-signed certificate held
in memory, never written), so another user of the machine can neither connect to it nor submit
tasks.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
from collections.abc import Callable, Iterator, Sequence

__all__ = ["open_client", "run_all", "DEFAULT_WORKERS", "THREADS_VARIABLE", "LOCAL_HOST"]

#: Workers of the default LocalCluster.
DEFAULT_WORKERS = 2

#: The only interface a LocalCluster started here listens on.
LOCAL_HOST = "127.0.0.1"

#: Environment variable read by every task: the numba threads it may use (unset: all of them).
#: Not NUMBA_NUM_THREADS itself: numba compares that variable with its thread pool at every
#: compilation and refuses to compile once they differ, which a worker's environment set after
#: its start made happen (seen in full reproductions).
THREADS_VARIABLE = "ADRSWARM_NUMBA_THREADS"

#: HTTP routes of the schedulers and workers started here: the health check, nothing else.
_HTTP_ROUTES = {
    "distributed.scheduler.http.routes": ["distributed.http.health"],
    "distributed.worker.http.routes": ["distributed.http.health"],
}


@contextlib.contextmanager
def open_client(
    client=None, scheduler: str | None = None, workers: int | None = None, processes: bool = False
) -> Iterator:
    """A ``distributed.Client``: ``client`` as given, one connected to ``scheduler``, or a new
    LocalCluster of ``workers`` (default 2) single-threaded workers, closed on exit: threads of
    this process (default) or, with ``processes=True``, worker processes on 127.0.0.1 over TLS
    with temporary credentials.

    Each local worker's tasks use ``cores // workers`` numba threads, so parallel kernels in
    several workers do not oversubscribe the machine (workers of another cluster may set
    ``ADRSWARM_NUMBA_THREADS`` in their environment for the same effect).
    """
    if client is not None and scheduler is not None:
        raise ValueError("give a client or a scheduler address, not both")
    if client is not None:
        yield client
        return
    from distributed import Client

    if scheduler is not None:
        with Client(scheduler, timeout="30s") as c:
            yield c
        return
    n = DEFAULT_WORKERS if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    threads = max(1, (os.cpu_count() or 1) // n)
    cluster = _local_cluster(n, threads, processes)
    try:
        from adrswarm.design.workers import NumbaThreads, QuietClose

        with Client(cluster) as c:
            c.register_plugin(NumbaThreads(threads))
            c.register_plugin(QuietClose())
            yield c
    finally:
        cluster.close()


def _local_cluster(n: int, threads: int, processes: bool):
    """A LocalCluster of ``n`` single-threaded workers reachable from this process only (threads,
    ``inproc://``) or from holders of its temporary credentials only (processes, TLS on 127.0.0.1)."""
    import dask
    from distributed import LocalCluster

    kwargs: dict = {}
    if processes:
        from distributed.security import Security

        # OMP_NUM_THREADS: numpy's BLAS must not start a thread per core in each worker.
        kwargs = {
            "protocol": "tls://",
            "host": LOCAL_HOST,
            "security": Security.temporary(),
            "env": {THREADS_VARIABLE: str(threads), "OMP_NUM_THREADS": "1"},
        }
    with dask.config.set(_HTTP_ROUTES):
        return LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=None,
            # The scheduler and each worker serve /health over HTTP even without a dashboard:
            # on a free port of the loopback interface, never on every interface.
            scheduler_kwargs={"dashboard_address": f"{LOCAL_HOST}:0"},
            worker_dashboard_address=f"{LOCAL_HOST}:0",
            silence_logs=logging.ERROR,
            **kwargs,
        )


def run_all(func: Callable, items: Sequence, client, *, progress: bool = False, desc: str = "runs") -> list:
    """``[func(item) for item in items]`` on the cluster behind ``client``, in order.

    An exception in any task is raised here after the remaining tasks are cancelled.
    """
    from distributed import as_completed

    from adrswarm.progress import progress_bar

    if not items:
        return []
    futures = client.map(functools.partial(_call_with_threads, func), list(items), pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    out: list = [None] * len(futures)
    try:
        with progress_bar(progress, len(futures), desc, unit="run") as bar:
            for future in as_completed(futures):
                out[index[future.key]] = future.result()
                bar.update(1)
    except BaseException:
        client.cancel(futures)
        raise
    return out


def _task_threads() -> int | None:
    """The numba threads of the current task: set on the worker by
    :class:`adrswarm.design.workers.NumbaThreads`, else
    :data:`THREADS_VARIABLE`, else None (leave numba as it is)."""
    try:
        from distributed import get_worker

        from adrswarm.design.workers import THREADS_ATTRIBUTE

        threads = getattr(get_worker(), THREADS_ATTRIBUTE, None)
    except (ImportError, ValueError):
        threads = None
    if threads is None:
        value = os.environ.get(THREADS_VARIABLE)
        threads = int(value) if value else None
    return threads


def _call_with_threads(func: Callable, item):
    """``func(item)`` with numba's thread count for this task (numba keeps it per thread)."""
    threads = _task_threads()
    if threads is not None:
        import numba

        from adrswarm._jit import set_threads

        set_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    return func(item)
