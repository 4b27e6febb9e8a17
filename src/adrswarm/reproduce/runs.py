r"""The runs of a reproduction: specification, on-disk cache, and parallel execution.

A :class:`Run` names a built-in pollination scenario (by its keyword arguments), a model, a seed
and model options. Its ``key`` is a hash of all four, so figures that need the same run share
one file, and a reproduction that was interrupted resumes from the files it finished. Runs go
through the design module's Dask runner (:mod:`adrswarm.design.executor`: a LocalCluster of
single-threaded workers, or a scheduler given by address); each worker saves its Result itself
and returns only the path. ``workers=1`` runs everything in this process.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import xarray as xr

__all__ = ["Run", "run_spec", "execute", "load", "RUN_ID_ATTR", "PAPER_MACRO"]

RUN_ID_ATTR = "reproduce_run_id"


def _freeze(value):
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, float) and value.is_integer():
        return float(value)
    return value


@dataclass(frozen=True)
class Run:
    """One simulation: ``pollination(**scenario)`` run with ``model``, ``seed`` and ``options``.

    Two figures asking for the same run get the same ``key``, hence one file.
    """

    model: str
    scenario: tuple[tuple[str, object], ...]
    seed: int | None = None
    options: tuple[tuple[str, object], ...] = ()

    @property
    def run_id(self) -> str:
        payload = json.dumps(
            {"model": self.model, "scenario": self.scenario, "seed": self.seed, "options": self.options},
            sort_keys=True,
            default=str,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:12]

    @property
    def key(self) -> str:
        """A readable, unique file stem, e.g. ``par1-N10000-k3-micro-s0-<hash>``."""
        sc = dict(self.scenario)
        parts = [str(sc.get("params", "par1")), f"N{sc.get('n_robots', 10_000)}"]
        if "k" in sc:
            parts.append(f"k{sc['k']:g}")
        if "hive" in sc or "canopy" in sc:
            parts.append("layout")
        parts.append(self.model)
        if self.seed is not None:
            parts.append(f"s{self.seed}")
        return "-".join(parts + [self.run_id])

    def build(self):
        """The Scenario of this run."""
        from adrswarm.scenarios import pollination

        return pollination(**dict(self.scenario))


#: Options of a macro run as the paper made it (the package default is the finite-volume method).
PAPER_MACRO = {"method": "paper"}


def run_spec(model: str, *, seed: int | None = None, options: Mapping | None = None, **scenario) -> Run:
    """A :class:`Run` of ``pollination(**scenario)``; keyword order does not matter.

    A macro run names its method: the paper's SPH unless ``options`` say otherwise, so the
    reproduction does not change when the package's default method does.
    """
    if model == "macro":
        options = {**PAPER_MACRO, **(options or {})}
    return Run(
        model=model,
        scenario=tuple(sorted((k, _freeze(v)) for k, v in scenario.items())),
        seed=seed,
        options=tuple(sorted((k, _freeze(v)) for k, v in (options or {}).items())),
    )


def _path(results_dir: Path, run: Run) -> Path:
    return results_dir / f"{run.key}.nc"


def _stored_id(run: Run, stand_in: Mapping[str, str] | None) -> str:
    # a stand-in run must never be mistaken for the real model's
    sub = (stand_in or {}).get(run.model)
    return run.run_id if sub is None else f"{run.run_id}+standin-{sub}"


def _is_done(path: Path, run: Run, stand_in: Mapping[str, str] | None = None) -> bool:
    if not path.exists():
        return False
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            return ds.attrs.get(RUN_ID_ATTR) == _stored_id(run, stand_in)
    except (OSError, ValueError):  # a damaged file is simply rerun
        return False


def _execute_one(run: Run, path: str, stand_in: Mapping[str, str] | None = None) -> tuple[str, float]:
    """Worker: simulate ``run`` and save its Result to ``path``; returns (key, wall [s]).

    ``stand_in`` maps a model name to the model run in its place (development only: the
    stand-in ignores the run's seed and options, and the Result says so).
    """
    from adrswarm.result import save_result
    from adrswarm.simulate import simulate

    model = (stand_in or {}).get(run.model, run.model)
    options = dict(run.options) if model == run.model else {}
    start = time.perf_counter()
    result = simulate(run.build(), model=model, seed=run.seed, **options)
    wall = time.perf_counter() - start
    if model != run.model:
        result.attrs["stand_in_for"] = run.model
        result.attrs["model"] = f"{model} (stand-in for {run.model})"
    result.attrs[RUN_ID_ATTR] = _stored_id(run, stand_in)
    save_result(result, path, overwrite=True)
    return run.key, wall


def _execute_safe(job) -> tuple[str, str | None]:
    """``_execute_one`` that returns its error as text, so one failed run does not cancel the
    others on the cluster: (key, None) or (key, "ErrorType: message")."""
    run, path, stand_in = job
    try:
        _execute_one(run, path, stand_in)
    except Exception as exc:  # reported by name to the caller
        return run.key, f"{type(exc).__name__}: {exc}"
    return run.key, None


def execute(
    runs: Iterable[Run],
    results_dir: Path,
    *,
    workers: int = 2,
    progress: bool = True,
    failures: dict[str, str] | None = None,
    stand_in: Mapping[str, str] | None = None,
    scheduler: str | None = None,
) -> dict[str, Path]:
    """Run every Run not already saved in ``results_dir``; returns ``{key: path}`` of the runs
    that are saved.

    ``workers`` = 1 runs in this process (no pool). A failed run raises after the others finish,
    naming every failed run, unless ``failures`` is a dict: then ``{key: message}`` is recorded
    there and the run is left out of the returned mapping. ``stand_in``: see :func:`_execute_one`.
    ``scheduler``: address of a running Dask scheduler (default: a LocalCluster of ``workers``).
    """
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    unique = {r.key: r for r in runs}
    paths = {key: _path(results_dir, r) for key, r in unique.items()}
    todo = [r for key, r in unique.items() if not _is_done(paths[key], r, stand_in)]
    # longest first (micro runs with many robots), so the pool's tail is short
    todo.sort(key=lambda r: (r.model == "micro") * dict(r.scenario).get("n_robots", 10_000), reverse=True)
    desc = f"simulations ({len(unique) - len(todo)} of {len(unique)} cached)"
    jobs = [(r, str(paths[r.key]), stand_in) for r in todo]
    if scheduler is None and (workers <= 1 or len(todo) <= 1):
        from adrswarm.progress import progress_bar

        outcomes = []
        with progress_bar(progress, len(jobs), desc, unit="run") as bar:
            for job in jobs:
                outcomes.append(_execute_safe(job))
                bar.update(1)
    else:
        from adrswarm.design.executor import open_client, run_all

        with open_client(scheduler=scheduler, workers=workers) as client:
            outcomes = run_all(_execute_safe, jobs, client, progress=progress, desc=desc)
        # A run that failed on a worker is retried once here: a worker-side fault (a lost worker,
        # say) must not lose the run, and a real problem of the run fails again, with the same
        # message.
        by_key = {job[0].key: job for job in jobs}
        outcomes = [(key, error) if error is None else _execute_safe(by_key[key]) for key, error in outcomes]
    failed = {key: error for key, error in outcomes if error is not None}
    if failed and failures is None:
        raise RuntimeError("runs failed:\n  " + "\n  ".join(f"{k}: {v}" for k, v in failed.items()))
    if failures is not None:
        failures.update(failed)
    return {k: p for k, p in paths.items() if k not in failed}


@lru_cache(maxsize=64)
def _load_cached(path: str, mtime: float) -> xr.Dataset:
    from adrswarm.result import load_result

    return load_result(path)


def load(path: Path) -> xr.Dataset:
    """Load a saved Result (memoised per file version)."""
    path = Path(path)
    return _load_cached(str(path), path.stat().st_mtime)
