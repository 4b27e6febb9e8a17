r"""On-disk cache of model runs, so that an interrupted sweep resumes from its finished points.

The key of a run is the sha256 of (scenario hash, model, options, seed, adrswarm version and a
fingerprint of its Python sources): equal inputs and code give the same key on any machine, and
editing any module of the package (a model, say) makes every earlier entry a miss, never a stale
hit. Each entry is one compressed NetCDF Result that records the request it answers (the key,
scenario hash, model, options and seed) and is written whole or not at all
(:mod:`adrswarm.atomic`).

An entry is trusted only when it reads back and its record matches the request: a file copied
or renamed under another key, a truncated or unreadable file, or one written by an older
version is logged (logger ``adrswarm.design.cache``, level WARNING) and treated as a miss, so
the run is computed again and the entry replaced.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
from pathlib import Path

import xarray as xr

from adrswarm.atomic import atomic_path
from adrswarm.result import load_result, save_result

__all__ = ["ResultCache", "cache_key", "default_cache_dir", "source_fingerprint", "run_request"]

log = logging.getLogger(__name__)

#: Attribute of a cache entry holding the JSON of the request it answers.
REQUEST_ATTR = "cache_request"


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
    root = Path(__file__).resolve().parent.parent if root is None else Path(root)  # src/adrswarm
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def run_request(scenario_hash: str, model: str, options: dict | None, seed: int | None) -> dict:
    """The inputs of one run as plain data (what a cache entry records and is checked against)."""
    return {"scenario_hash": scenario_hash, "model": model, "options": options or {}, "seed": seed}


def _canonical(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def cache_key(scenario_hash: str, model: str, options: dict | None, seed: int | None) -> str:
    """sha256 hex of the run's inputs, the package version and :func:`source_fingerprint`
    (options compared as sorted JSON)."""
    from adrswarm._version import __version__

    blob = _canonical(
        {
            "scenario": scenario_hash,
            "model": model,
            "options": options or {},
            "seed": seed,
            "version": __version__,
            "code": source_fingerprint(),
        }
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

    def get(self, key: str, request: dict) -> xr.Dataset | None:
        """The cached Result of ``request`` (see :func:`run_request`), fully loaded, or None when
        there is no entry, it cannot be read, or its record does not match (both logged)."""
        path = self.path(key)
        if not path.exists():
            return None
        try:
            result = load_result(path)
        except Exception as exc:  # noqa: BLE001 - any unreadable file (truncated HDF5, not NetCDF, ...) is a miss
            log.warning("cache entry %s is unreadable (%s: %s); computing the run again", path, type(exc).__name__, exc)
            return None
        problems = _mismatches(result, key, request)
        if problems:
            log.warning(
                "cache entry %s does not match the run requested (%s); computing it again", path, "; ".join(problems)
            )
            return None
        return result

    def put(self, key: str, result: xr.Dataset, request: dict) -> Path:
        """Store a Result with the record of its ``request``, atomically and compressed; an
        existing entry is replaced."""
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        entry = result.copy()
        entry.attrs[REQUEST_ATTR] = _canonical({"key": key, **request})
        with atomic_path(path) as tmp:
            save_result(entry, tmp, overwrite=True, compress=True)
        return path


def _mismatches(result: xr.Dataset, key: str, request: dict) -> list[str]:
    """What differs between an entry and the request, as ``field: recorded X, requested Y``."""
    try:
        recorded = json.loads(result.attrs[REQUEST_ATTR])
    except (KeyError, TypeError, ValueError):
        return [f"it records no request ({REQUEST_ATTR} attribute missing or not JSON)"]
    expected = {"key": key, **request}
    problems = [
        f"{name}: recorded {_canonical(recorded.get(name))}, requested {_canonical(value)}"
        for name, value in expected.items()
        if _canonical(recorded.get(name)) != _canonical(value)
    ]
    # The Result's own provenance must tell the same story as the record (deterministic models
    # record no seed, and an unseeded micro run records the one it drew).
    own = {"scenario_hash": result.attrs.get("scenario_hash"), "model": result.attrs.get("model")}
    seed = result.attrs.get("seed")
    if request["seed"] is not None and seed not in (None, "none"):
        own["seed"] = int(seed)
    problems += [
        f"the Result's own {name} is {value!r}, requested {request[name]!r}"
        for name, value in own.items()
        if value != request[name]
    ]
    return problems
