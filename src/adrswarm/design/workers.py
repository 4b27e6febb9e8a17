r"""What the workers of a LocalCluster started by :func:`adrswarm.design.executor.open_client`
are given when they start (Dask worker plugins; this module imports ``distributed``, so only
the executor imports it, on first use)."""

from __future__ import annotations

import logging

from distributed.comm.core import CommClosedError
from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["NumbaThreads", "QuietClose", "THREADS_ATTRIBUTE"]

#: The worker attribute holding the numba threads of each of its tasks.
THREADS_ATTRIBUTE = "adrswarm_numba_threads"

#: What a worker logs when the scheduler closed the connection under an in-flight heartbeat.
HEARTBEAT_MESSAGE = "Failed to communicate with scheduler during heartbeat"


class NumbaThreads(WorkerPlugin):
    """Each task of the worker uses ``threads`` numba threads (cores split between workers)."""

    name = "adrswarm-numba-threads"

    def __init__(self, threads: int):
        self.threads = int(threads)

    def setup(self, worker) -> None:
        setattr(worker, THREADS_ATTRIBUTE, self.threads)


class _ClosedHeartbeat(logging.Filter):
    """Drops the worker's heartbeat error whose cause is a connection the scheduler closed."""

    def filter(self, record: logging.LogRecord) -> bool:
        if not record.getMessage().startswith(HEARTBEAT_MESSAGE) or not record.exc_info:
            return True
        return not isinstance(record.exc_info[1], CommClosedError)


class QuietClose(WorkerPlugin):
    """A cluster closed by :func:`~adrswarm.design.executor.open_client` prints no traceback.

    When the cluster closes, the scheduler drops each worker's connection; a heartbeat in
    flight at that moment fails and the worker logs the ``CommClosedError`` with a traceback
    (dask/distributed issue 7105), which a user reads as a failure of the study. Only that
    record is dropped: a heartbeat that fails for any other reason is still logged.
    """

    name = "adrswarm-quiet-close"

    def setup(self, worker) -> None:
        logger = logging.getLogger("distributed.worker")
        if not any(isinstance(f, _ClosedHeartbeat) for f in logger.filters):
            logger.addFilter(_ClosedHeartbeat())
