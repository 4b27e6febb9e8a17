r"""Monte Carlo ensembles: many seeded runs of one design (by default the micro model), on Dask.

A chosen design is verified by running the agent model ``n`` times with independent seeds and
reporting each objective's mean with a Student-t confidence interval,

    mean +- t_{(1+level)/2, n-1} s / sqrt(n),      s the sample standard deviation,

which a macro prediction should fall inside (up to the model's own bias, e.g. the shortcut's
truncated Gaussian).
"""

from __future__ import annotations

import json
import math
import time as _time
from collections.abc import Mapping, Sequence

import numpy as np
import xarray as xr

from adrswarm.design.objectives import Objective
from adrswarm.design.settings import RunSettings
from adrswarm.design.sweep import var_name
from adrswarm.design.variables import as_template

__all__ = ["ensemble", "confidence_interval", "member_seeds"]


def member_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent run seeds derived from one ``seed`` (numpy SeedSequence)."""
    return [int(s) for s in np.random.SeedSequence(int(seed)).generate_state(n, dtype=np.uint32)]


def confidence_interval(values, level: float = 0.95) -> tuple[float, float, float]:
    """``(mean, low, high)`` of the Student-t interval for the mean of ``values`` (NaNs dropped)."""
    from scipy.stats import t as student_t

    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size == 1:
        return mean, math.nan, math.nan
    half = float(student_t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def ensemble(
    scenario,
    objectives: Sequence[Objective],
    *,
    n: int = 16,
    seed: int = 0,
    level: float = 0.95,
    assignment: Mapping[str, float] | None = None,
    settings: RunSettings | None = None,
    **run,
) -> xr.Dataset:
    r"""Run ``n`` seeded copies of one design and summarise its objectives.

    scenario : a Scenario, template or built-in name; assignment : values for its open parameters.
    Returns a Dataset over ``member`` (``seed`` coordinate) with each objective, and for each
    objective ``<name>_mean``, ``<name>_low``, ``<name>_high`` (the ``level`` interval) and
    ``<name>_std``; attributes as for a sweep. settings : :class:`RunSettings` (model, default
    "micro", options, ties, constraints, cache, client, ...), or its fields as keywords.
    """
    run = RunSettings.resolve(settings, run, "ensemble", "micro")
    model = run.model
    if n < 2:
        raise ValueError(f"an ensemble needs n >= 2 members for an interval, got {n}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    template = as_template(scenario)
    evaluator = run.evaluator(template, objectives, None)
    seeds = member_seeds(seed, n)
    points = [dict(assignment or {})] * n
    prepared = evaluator.prepare(points, seeds)
    if not prepared[0][0].feasible:
        raise ValueError(f"the design is infeasible: {prepared[0][0].reason}")
    start = _time.perf_counter()
    with run.open_client() as c:
        outcomes = evaluator.evaluate(
            points, c, seeds=seeds, progress=run.progress, desc=f"ensemble ({model})", prepared=prepared
        )
        address = c.scheduler.address if c.scheduler is not None else "?"
    wall = _time.perf_counter() - start
    data = {}
    for o in evaluator.objectives:
        values = np.array([out.values.get(o.name, math.nan) for out in outcomes])
        key = var_name(o.name)
        data[key] = ("member", values, {"long_name": o.name, "sense": o.sense})
        mean, low, high = confidence_interval(values, level)
        finite = values[np.isfinite(values)]
        data[f"{key}_mean"] = ((), mean)
        data[f"{key}_low"] = ((), low)
        data[f"{key}_high"] = ((), high)
        data[f"{key}_std"] = ((), float(finite.std(ddof=1)) if finite.size > 1 else math.nan)
    data["feasible"] = ("member", np.array([out.feasible for out in outcomes]))
    data["reason"] = ("member", np.array([out.reason for out in outcomes], dtype=object))
    data["from_cache"] = ("member", np.array([out.from_cache for out in outcomes]))
    data["run_time"] = ("member", np.array([out.run_time for out in outcomes]))
    ds = xr.Dataset(data, coords={"member": np.arange(n), "seed": ("member", np.array(seeds, dtype=np.int64))})
    ds.attrs.update(
        {
            "kind": "ensemble",
            **run.attrs(),
            "base_seed": int(seed),
            "level": level,
            "template": template.describe(),
            "assignment": json.dumps(dict(assignment or {})),
            "objectives": json.dumps({o.name: o.sense for o in evaluator.objectives}),
            "scenario_hash": outcomes[0].scenario_hash,
            "n_members": n,
            "n_cached": int(sum(out.from_cache for out in outcomes)),
            "scheduler": address,
            "wall_time_s": wall,
        }
    )
    return ds
