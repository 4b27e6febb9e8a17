r"""Grid sweeps: every combination of the given values, run through Dask, as one xarray Dataset.

    >>> from adrswarm.design import sweep, objectives
    >>> ds = sweep("pollination", {"k": range(1, 16)}, [objectives.ratio(6.2)], model="macro")
    >>> best(ds, "ratio@6.2")
    {'k': 3.0, 'ratio@6.2': ...}

The Dataset has one dimension per variable (coordinates: the values) and the data variables

* one per objective (NaN where a point was infeasible or refused),
* ``feasible`` (bool), ``reason`` (why not), ``from_cache`` (bool), ``run_time`` [s], ``worker``,
* ``flight_speed`` [length/time] and ``D_<motion>`` [length^2/time] of each point,

and attributes recording the model, options, seed, template, objectives and their senses, the
scheduler, the number of points computed and loaded from the cache, and the wall time.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import time as _time
from collections.abc import Mapping, Sequence

import numpy as np
import xarray as xr

from adrswarm.design.evaluate import Outcome
from adrswarm.design.objectives import Objective
from adrswarm.design.settings import RunSettings, make_cache
from adrswarm.design.variables import as_template

__all__ = [
    "sweep",
    "best",
    "parse_values",
    "outcomes_to_arrays",
    "make_cache",
    "var_name",
    "MAX_AXIS_POINTS",
    "MAX_SWEEP_POINTS",
]


#: Most values one sweep axis may have, and most points (the product of the axes) of one sweep.
MAX_AXIS_POINTS = 10_000
MAX_SWEEP_POINTS = 100_000

_VALUES_FORMS = "use start:stop:step (stop included, step > 0), start:stop:Nj or a,b,c"


def parse_values(text: str, name: str | None = None) -> list[float]:
    """Values of a sweep axis: ``"1:15:1"`` (start:stop:step, stop included), ``"1:15:8j"``
    (8 points from 1 to 15), or a list ``"1,2,5"``. Every value must be finite and an axis has at
    most :data:`MAX_AXIS_POINTS` values, counted before any is made; ``name`` (the variable)
    labels the messages."""
    text = text.strip()
    label = f"{name}={text}" if name else repr(text)
    try:
        if ":" not in text:
            values = [float(x) for x in text.split(",") if x.strip()]
            parts = []
        else:
            parts = text.split(":")
        if parts:
            if len(parts) != 3:
                raise ValueError
            start, stop = float(parts[0]), float(parts[1])
            linspace = parts[2].endswith("j")
            count = float(int(parts[2][:-1])) if linspace else None
            step = None if linspace else float(parts[2])
            if (linspace and count < 1) or (not linspace and not (step > 0 and stop >= start)):
                raise ValueError
    except ValueError:
        raise ValueError(f"cannot read values {label}: {_VALUES_FORMS}") from None
    if not parts:
        return _checked_axis(values, label)
    if not all(math.isfinite(x) for x in (start, stop) + (() if linspace else (step,))):
        raise ValueError(f"values {label}: start, stop and step must be finite numbers")
    if not linspace:
        span = (stop - start) / step  # may overflow to inf: compared, never made
        count = math.floor(span + 1e-9) + 1.0 if span <= MAX_AXIS_POINTS else span + 1.0
    _check_axis_size(count, label)
    if linspace:
        return _checked_axis(np.linspace(start, stop, int(count)).tolist(), label)
    return _checked_axis([float(round(start + i * step, 12)) for i in range(int(count))], label)


def _check_axis_size(count: float, label: str) -> None:
    if count > MAX_AXIS_POINTS:
        raise ValueError(f"values {label} give {count:.6g} points; a sweep axis has at most {MAX_AXIS_POINTS}")


def _checked_axis(values: list[float], label: str) -> list[float]:
    """``values`` when every one is finite and there are not too many of them."""
    bad = [v for v in values if not math.isfinite(v)]
    if bad:
        raise ValueError(f"values {label}: every value must be a finite number, got {bad[0]}")
    _check_axis_size(len(values), label)
    return values


def var_name(name: str) -> str:
    """A NetCDF-safe variable name for an objective or path (``ratio@6.2`` -> ``ratio_at_6.2``)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", name.replace("@", "_at_"))


def outcomes_to_arrays(outcomes: list[Outcome], objectives: Sequence[Objective], shape: tuple[int, ...]) -> dict:
    """Stack outcomes (in C order over ``shape``) into named numpy arrays of that shape."""
    arrays: dict[str, np.ndarray] = {}
    for o in objectives:
        arrays[o.name] = np.array([out.values.get(o.name, math.nan) for out in outcomes]).reshape(shape)
    arrays["feasible"] = np.array([out.feasible for out in outcomes]).reshape(shape)
    arrays["reason"] = np.array([out.reason for out in outcomes], dtype=object).reshape(shape)
    arrays["from_cache"] = np.array([out.from_cache for out in outcomes]).reshape(shape)
    arrays["run_time"] = np.array([out.run_time for out in outcomes]).reshape(shape)
    arrays["worker"] = np.array([out.worker for out in outcomes], dtype=object).reshape(shape)
    derived = sorted({k for out in outcomes for k in out.derived})
    for k in derived:
        arrays[k] = np.array([out.derived.get(k, math.nan) for out in outcomes]).reshape(shape)
    return arrays


def sweep(
    scenario,
    vary: Mapping[str, Sequence[float]],
    objectives: Sequence[Objective],
    *,
    seed: int | None = None,
    settings: RunSettings | None = None,
    **run,
) -> xr.Dataset:
    r"""Run the model at every combination of the ``vary`` values and tabulate the objectives.

    scenario : a Scenario, a :class:`ScenarioTemplate` or a built-in name.
    vary : ``{name or path: values}``; see :mod:`adrswarm.design.variables` for names.
    seed : the seed of every run. settings : :class:`RunSettings` (model, default "macro",
        options, ties, constraints, cache, client, scheduler, workers, processes, progress), or
        its fields as keywords.
    """
    run = RunSettings.resolve(settings, run, "sweep", "macro")
    model = run.model
    if not vary:
        raise ValueError("vary must name at least one parameter")
    template = as_template(scenario)
    names = list(vary)
    axes = [np.asarray(list(vary[n]), dtype=np.float64) for n in names]
    for n, ax in zip(names, axes):
        if ax.size == 0:
            raise ValueError(f"vary[{n!r}] has no values")
        _checked_axis(ax.tolist(), f"vary[{n!r}]")
    total = math.prod(ax.size for ax in axes)
    if total > MAX_SWEEP_POINTS:
        raise ValueError(
            f"the sweep has {total} points ({' x '.join(str(ax.size) for ax in axes)}); "
            f"a sweep has at most {MAX_SWEEP_POINTS}"
        )
    problems = template.check_names(names)
    if problems:
        raise ValueError("; ".join(problems))
    evaluator = run.evaluator(template, objectives, seed)
    points = [dict(zip(names, combo)) for combo in itertools.product(*[ax.tolist() for ax in axes])]
    shape = tuple(len(ax) for ax in axes)
    start = _time.perf_counter()
    prepared = evaluator.prepare(points)  # every input error before a cluster is started
    with run.open_client() as c:
        address = c.scheduler.address if c.scheduler is not None else "?"
        n_workers = len(c.scheduler_info().get("workers", {}))
        outcomes = evaluator.evaluate(points, c, progress=run.progress, desc=f"sweep ({model})", prepared=prepared)
    wall = _time.perf_counter() - start
    arrays = outcomes_to_arrays(outcomes, evaluator.objectives, shape)
    coords = {var_name(n): (var_name(n), ax, {"long_name": n}) for n, ax in zip(names, axes)}
    dims = tuple(coords)
    ds = xr.Dataset(
        {var_name(k): (dims, v, {"long_name": k}) for k, v in arrays.items()},
        coords=coords,
    )
    ds.attrs.update(
        {
            "kind": "sweep",
            **run.attrs(),
            "seed": "none" if seed is None else int(seed),
            "template": template.describe(),
            "variables": json.dumps(names),
            "objectives": json.dumps({o.name: o.sense for o in evaluator.objectives}),
            "ties": json.dumps([repr(t) for t in run.ties]),
            "constraints": "none" if run.constraints is None else run.constraints.model_dump_json(),
            "scheduler": address,
            "n_workers": n_workers,
            "n_points": len(points),
            "n_computed": sum(1 for o in outcomes if o.scenario_hash and not o.from_cache),
            "n_cached": sum(1 for o in outcomes if o.from_cache),
            "n_infeasible": sum(1 for o in outcomes if not o.feasible),
            "wall_time_s": wall,
            "cache": "none" if evaluator.cache is None else str(evaluator.cache.directory),
        }
    )
    return ds


def best(ds: xr.Dataset, objective: str | None = None) -> dict:
    """The feasible point that optimises ``objective`` (default: the first), by its sense:
    ``{variable: value, ..., objective: value}``."""
    senses = json.loads(ds.attrs["objectives"])
    name = objective or next(iter(senses))
    if name not in senses:
        raise KeyError(f"no objective {name!r} in the Dataset; it has {', '.join(senses)}")
    da = ds[var_name(name)].where(ds["feasible"])
    if bool(da.isnull().all()):
        raise ValueError(f"no feasible point has a value of {name}")
    flat = da.values.ravel()
    i = int(np.nanargmax(flat) if senses[name] == "max" else np.nanargmin(flat))
    idx = np.unravel_index(i, da.shape)
    out = {ds[d].attrs.get("long_name", d): float(ds[d].values[j]) for d, j in zip(da.dims, idx)}
    out[name] = float(flat[i])
    return out
