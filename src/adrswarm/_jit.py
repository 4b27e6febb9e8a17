"""The one numba ``jit`` wrapper: every compiled kernel in adrswarm goes through it.

It owns the choices that should be changed in one place: on-disk caching (so a second process,
for example a Dask worker, does not recompile), ``nogil``, ``fastmath`` and bounds checking.
Set ``ADRSWARM_BOUNDSCHECK=1`` to compile with bounds checks while debugging.

:func:`compile_notice` tells the user when a run really compiles (the on-disk cache missed):
the first run after installing or upgrading spends most of its time in numba, not in the model.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from contextlib import contextmanager

import numba
from numba.core import event as _event

__all__ = ["jit", "prange", "set_threads", "get_threads", "compile_notice", "COMPILE_MESSAGE"]

log = logging.getLogger(__name__)

#: What :func:`compile_notice` says, once, at the first real compilation.
COMPILE_MESSAGE = "compiling kernels, first run only (numba; cached in {where})"

prange = numba.prange
_BOUNDSCHECK = os.environ.get("ADRSWARM_BOUNDSCHECK", "0") == "1"


def jit(
    func=None,
    *,
    parallel: bool = False,
    fastmath: bool = False,
    cache: bool = True,
    inline: bool = False,
    error_model: str | None = None,
):
    """``numba.njit`` with adrswarm's defaults; use as ``@jit`` or ``@jit(parallel=True)``.

    fastmath is off by default: it may reorder sums, and results must not depend on the number
    of threads. Kernels that only do element-wise work may opt in. ``inline=True`` inlines a
    helper into its callers at numba IR level: helpers called per element in a hot loop with
    array arguments are otherwise real calls that cost tens of ns each. ``error_model="numpy"``
    makes a division by zero give inf or nan, as numpy does, instead of raising.
    """
    options = dict(cache=cache, nogil=True, parallel=parallel, fastmath=fastmath)
    if inline:
        options["inline"] = "always"
    if error_model is not None:
        options["error_model"] = error_model
    if _BOUNDSCHECK:
        options["boundscheck"] = True

    def wrap(f):
        return numba.njit(**options)(f)

    return wrap(func) if func is not None else wrap


def set_threads(n: int | None) -> int:
    """Use ``n`` numba threads (None: all available); returns the number in force."""
    n = numba.config.NUMBA_NUM_THREADS if n is None else int(n)
    if not 1 <= n <= numba.config.NUMBA_NUM_THREADS:
        raise ValueError(f"threads must be in [1, {numba.config.NUMBA_NUM_THREADS}], got {n}")
    numba.set_num_threads(n)
    return n


def get_threads() -> int:
    return numba.get_num_threads()


class _FirstCompile(_event.Listener):
    """Calls ``notify`` at the start of the first ``numba:compile`` event it hears. numba sends
    that event only after the dispatcher found no compiled version in memory or in the on-disk
    cache, so a run whose kernels all load from the cache never triggers it."""

    def __init__(self, notify: Callable[[str], None]):
        self._say = notify
        self.heard = False
        self._lock = threading.Lock()  # Dask worker threads may compile at the same time

    def on_start(self, event) -> None:
        with self._lock:
            first, self.heard = not self.heard, True
        if first:
            where = numba.config.CACHE_DIR or "__pycache__ next to the sources"
            self._say(COMPILE_MESSAGE.format(where=where))

    def on_end(self, event) -> None:
        pass


@contextmanager
def compile_notice(notify: Callable[[str], None] | None = None):
    """Within the block, call ``notify(message)`` (default: log at INFO) once, when numba first
    compiles a function because its on-disk cache missed; yields the listener (``.heard``)."""
    listener = _FirstCompile(notify or log.info)
    with _event.install_listener("numba:compile", listener):
        yield listener
