"""Reports for people: the environment for bug reports (versions, threads, numba settings), and
an object's text summary as its short ``repr`` and as HTML for notebooks (``_repr_html_``)."""

from __future__ import annotations

import html
import os
import platform
import sys

__all__ = ["environment_report", "summary_repr", "summary_html", "Summarised", "REPR_LIMIT"]

#: Most characters of a summary's repr; the lines past it are counted, not shown.
REPR_LIMIT = 400


def environment_report() -> str:
    import numba
    import numpy
    import scipy
    import xarray

    from adrswarm._jit import cache_dir
    from adrswarm._version import __version__

    lines = [
        f"adrswarm   {__version__}",
        f"python     {sys.version.split()[0]} ({platform.platform()})",
        f"numpy      {numpy.__version__}",
        f"scipy      {scipy.__version__}",
        f"xarray     {xarray.__version__}",
        f"numba      {numba.__version__}",
        f"cpu cores  {os.cpu_count()}",
        f"numba threads         {numba.config.NUMBA_NUM_THREADS} (layer: {numba.config.THREADING_LAYER})",
        f"numba cache dir       {cache_dir()}",
        f"numba disable jit     {bool(numba.config.DISABLE_JIT)}",
    ]
    for mod in ("h5netcdf", "h5py", "dask", "distributed", "matplotlib", "pydantic", "cma"):
        try:
            version = __import__(mod).__version__
        except Exception:  # optional package missing or broken: report, do not fail
            version = "not installed"
        lines.append(f"{mod:<10} {version}")
    env = {k: v for k, v in os.environ.items() if k.startswith(("NUMBA_", "OMP_", "OPENBLAS_", "MKL_"))}
    for key, value in sorted(env.items()):
        lines.append(f"env {key}={value}")
    return "\n".join(lines)


def summary_repr(summary: str, limit: int = REPR_LIMIT) -> str:
    """``summary`` (its first line a headline, the others details) cut to whole lines within
    ``limit`` characters; the lines left out are counted on a last line that says where to see
    them all (``.summary()``)."""
    lines = summary.splitlines()
    kept, size = [], 0
    for i, line in enumerate(lines):
        tail = len(lines) - i - 1
        need = size + len(line) + 1 + (0 if tail == 0 else 40)  # room for the "more lines" note
        if kept and need > limit:
            break
        kept.append(line)
        size += len(line) + 1
    hidden = len(lines) - len(kept)
    if hidden:
        kept.append(f"  ... {hidden} more line{'s' if hidden != 1 else ''}: .summary()")
    return "\n".join(kept)


def summary_html(summary: str) -> str:
    """``summary`` as a small HTML block: the headline in bold, each other line an item of a
    list (indentation dropped, text escaped)."""
    head, *rest = summary.splitlines() or [""]
    items = "".join(f"<li>{html.escape(line.strip())}</li>" for line in rest if line.strip())
    body = f'<ul style="margin: 0.2em 0">{items}</ul>' if items else ""
    return f'<div class="adrswarm-summary"><strong>{html.escape(head)}</strong>{body}</div>'


class Summarised:
    """Mixin for a class with a ``summary()`` (a headline starting with the class's name in lower
    case, then detail lines): ``repr`` is the summary cut to :data:`REPR_LIMIT` characters, ``str``
    the whole summary, ``_repr_html_`` its HTML (the summary, not a dump of every field)."""

    def __repr__(self) -> str:
        name = type(self).__name__
        return f"<{name} {summary_repr(self.summary()).removeprefix(name.lower() + ' ')}>"

    def __str__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        return summary_html(self.summary())
