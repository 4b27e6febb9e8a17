r"""On-disk cache of model runs, so that an interrupted sweep resumes from its finished points.

The key of a run is the sha256 of (scenario hash, model, options, seed, adrswarm version and a
fingerprint of its Python sources): equal inputs and code give the same key on any machine, and
editing any module of the package (a model, say) makes every earlier entry a miss, never a stale
hit. Each entry is one compressed
NetCDF Result, written under a temporary name and renamed, so a killed process never leaves a
half-written entry behind.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path

import xarray as xr

from adrswarm.result import load_result, save_result

__all__ = ["ResultCache", "cache_key", "default_cache_dir", "source_fingerprint"]


def default_cache_dir() -> Path:
    """``$ADRSWARM_CACHE`` if set, else ``$XDG_CACHE_HOME/adrswarm/runs`` (``~/.cache/...``)."""
    if os.environ.get("ADRSWARM_CACHE"):
        return Path(os.environ["ADRSWARM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "adrswarm" / "runs"


@functools.lru_cache(maxsize=8)
def source_fingerprint(root: str | os.PathLike | None = None) -> str:
    """sha256 hex of every ``*.py`` file under ``root`` (default: the installed adrswarm package),
    names and contents, in sorted order. Computed once per process (about 1 ms)."""
    import adrswarm

    root = Path(adrswarm.__file__).parent if root is None else Path(root)
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def cache_key(scenario_hash: str, model: str, options: dict | None, seed: int | None) -> str:
    """sha256 hex of the run's inputs, the package version and :func:`source_fingerprint`
    (options compared as sorted JSON)."""
    from adrswarm._version import __version__

    blob = json.dumps(
        {"scenario": scenario_hash, "model": model, "options": options or {}, "seed": seed, "version": __version__,
         "code": source_fingerprint()},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(blob.encode()).hexdigest()


class ResultCache:
    """A directory of Results by key: ``get``, ``put``, ``in``, ``keys()``."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)

    def __repr__(self) -> str:
        return f"ResultCache({str(self.directory)!r})"

    def path(self, key: str) -> Path:
        return self.directory / key[:2] / f"{key}.nc"

    def __contains__(self, key: str) -> bool:
        return self.path(key).exists()

    def keys(self) -> list[str]:
        return sorted(p.stem for p in self.directory.glob("*/*.nc"))

    def get(self, key: str) -> xr.Dataset | None:
        """The cached Result, fully loaded, or None."""
        path = self.path(key)
        return load_result(path) if path.exists() else None

    def put(self, key: str, result: xr.Dataset) -> Path:
        """Store a Result (atomically, compressed); an existing entry is replaced by the same content."""
        return save_result(result, self.path(key), overwrite=True, compress=True)
