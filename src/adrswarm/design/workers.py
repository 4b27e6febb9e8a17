r"""What the workers of a LocalCluster started by :func:`adrswarm.design.executor.open_client`
are given when they start (a Dask worker plugin; this module imports ``distributed``, so only
the executor imports it, on first use)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["NumbaThreads", "THREADS_ATTRIBUTE"]

#: The worker attribute holding the numba threads of each of its tasks.
THREADS_ATTRIBUTE = "adrswarm_numba_threads"


class NumbaThreads(WorkerPlugin):
    """Each task of the worker uses ``threads`` numba threads (cores split between workers)."""

    name = "adrswarm-numba-threads"

    def __init__(self, threads: int):
        self.threads = int(threads)

    def setup(self, worker) -> None:
        setattr(worker, THREADS_ATTRIBUTE, self.threads)
