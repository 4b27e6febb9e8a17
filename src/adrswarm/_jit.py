"""The one numba ``jit`` wrapper: every compiled kernel in adrswarm goes through it.

It owns the choices that should be changed in one place: on-disk caching (so a second process,
for example a Dask worker, does not recompile), ``nogil``, ``fastmath`` and bounds checking.
Set ``ADRSWARM_BOUNDSCHECK=1`` to compile with bounds checks while debugging.
"""

from __future__ import annotations

import os

import numba

__all__ = ["jit", "prange", "set_threads", "get_threads"]

prange = numba.prange
_BOUNDSCHECK = os.environ.get("ADRSWARM_BOUNDSCHECK", "0") == "1"


def jit(func=None, *, parallel: bool = False, fastmath: bool = False, cache: bool = True, inline: bool = False):
    """``numba.njit`` with adrswarm's defaults; use as ``@jit`` or ``@jit(parallel=True)``.

    fastmath is off by default: it may reorder sums, and results must not depend on the number
    of threads. Kernels that only do element-wise work may opt in. ``inline=True`` inlines a
    helper into its callers at numba IR level: helpers called per element in a hot loop with
    array arguments are otherwise real calls that cost tens of ns each.
    """
    options = dict(cache=cache, nogil=True, parallel=parallel, fastmath=fastmath)
    if inline:
        options["inline"] = "always"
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
