"""Environment report for bug reports: versions, threads and numba settings."""

from __future__ import annotations

import os
import platform
import sys

__all__ = ["environment_report"]


def environment_report() -> str:
    import numba
    import numpy
    import scipy
    import xarray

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
        f"numba cache dir       {numba.config.CACHE_DIR or '(next to sources)'}",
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
