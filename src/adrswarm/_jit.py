"""The one numba ``jit`` wrapper: every compiled kernel in adrswarm goes through it.

It owns the choices that should be changed in one place: on-disk caching (so a second process,
for example a Dask worker, does not recompile), ``nogil``, ``fastmath`` and bounds checking.
Set ``ADRSWARM_BOUNDSCHECK=1`` to compile with bounds checks while debugging.

:func:`compile_notice` tells the user when a run really compiles (the on-disk cache missed):
the first run after installing or upgrading spends most of its time in numba, not in the model.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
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
_PACKAGE = os.path.dirname(os.path.abspath(__file__))

# A module compiles kernels when it decorates with numba (through this wrapper or directly).
_KERNELS = re.compile(r"^\s*@(?:jit|njit|numba\.njit|vectorize|guvectorize)\b", re.M)
# Module-level ``from X import a, b`` and ``import adrswarm.X`` (X absolute or relative): what a
# kernel can read as a global; imports inside functions cannot reach compiled code.
_FROM = re.compile(r"^from\s+(\.+[\w.]*|adrswarm(?:\.[\w.]+)?)\s+import\s+(\([^)]*\)|[^\n]*)", re.M)
_IMPORT = re.compile(r"^import\s+(adrswarm(?:\.[\w.]+)?)", re.M)


def _module_file(package: str, parts: list[str]) -> str | None:
    """The file of module ``parts`` (relative to the package folder ``package``), or None."""
    base = os.path.join(package, *parts)
    for path in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(path):
            return path
    return None


def _imported_files(package: str, path: str, source: str) -> set[str]:
    """The source files of ``package`` that ``source`` (the text of ``path``) imports."""
    here = os.path.relpath(os.path.dirname(path), package).split(os.sep)
    here = [] if here == ["."] else here
    found = set()
    targets = [(m, names) for m, names in _FROM.findall(source)] + [(m, "") for m in _IMPORT.findall(source)]
    for module, names in targets:
        if module.startswith("."):
            dots = len(module) - len(module.lstrip("."))
            parts = here[: len(here) - (dots - 1)] + [p for p in module.lstrip(".").split(".") if p]
        else:
            parts = module.split(".")[1:]
        for name in re.findall(r"\w+", names.split("#")[0]):  # a name may be a submodule
            sub = _module_file(package, parts + [name])
            if sub is not None:
                found.add(sub)
        target = _module_file(package, parts)
        if target is not None:
            found.add(target)
    return found


def kernel_sources_digest(package: str = _PACKAGE) -> str:
    """sha256 (hex) of every package source that compiled code is built from: the modules that
    compile kernels and, transitively, the package modules they import.

    numba's cache checks only the file a kernel is written in, but a kernel's machine code also
    holds the helpers it calls from other modules and the constants it reads from them; when one
    of those changed, numba would load stale code (seen: tabulated rates read as 0). The cache
    directory is keyed by this digest (:func:`cache_dir`), so any such change starts a fresh one.
    """
    sources: dict[str, str] = {}
    todo = []
    for folder, _, files in os.walk(package):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                with open(path, encoding="utf-8") as f:
                    text = f.read()
                if _KERNELS.search(text):
                    sources[path] = text
                    todo.append(path)
    while todo:
        path = todo.pop()
        for dep in _imported_files(package, path, sources[path]):
            if dep not in sources:
                with open(dep, encoding="utf-8") as f:
                    sources[dep] = f.read()
                todo.append(dep)
    digest = hashlib.sha256()
    for path in sorted(sources):
        digest.update(os.path.relpath(path, package).encode() + b"\0" + sources[path].encode() + b"\0")
    return digest.hexdigest()


def _writable(folder: str) -> bool:
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


def _cache_dir() -> str:
    """Where adrswarm's kernels are cached: ``adrswarm-kernels-<digest>`` inside
    ``NUMBA_CACHE_DIR`` when it is set, else inside the package's ``__pycache__`` (as numba does
    by default), else inside the user's cache directory (an installed, read-only package)."""
    name = f"adrswarm-kernels-{kernel_sources_digest()[:16]}"
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return os.path.join(os.path.abspath(user), name)
    beside = os.path.join(_PACKAGE, "__pycache__")
    if _writable(beside):
        return os.path.join(beside, name)
    home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(home, "adrswarm", name)


_CACHE_DIR = _cache_dir()


def cache_dir() -> str:
    """The directory numba caches adrswarm's kernels in (keyed by :func:`kernel_sources_digest`)."""
    return _CACHE_DIR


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
        if not cache:
            return numba.njit(**options)(f)
        # numba picks a function's cache directory when it is decorated; set it for adrswarm's
        # kernels only (other numba code in the process keeps its own setting).
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = _CACHE_DIR
        try:
            return numba.njit(**options)(f)
        finally:
            numba.config.CACHE_DIR = saved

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
            where = _CACHE_DIR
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
