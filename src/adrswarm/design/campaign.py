r"""Multi-flight campaigns with feedback (docs/campaigns.md).

A campaign flies ``flights`` flights over one field. Each flight starts the robots at the hive
again, carries the stationary state (the flowers) over from the previous flight
(:class:`~adrswarm.flight_state.FlightState`), and may lose robots: in flight through the
scenario's own reactions (a failure rate, ``B_i -> X``), between flights a fraction
``lost_fraction`` of those that came home. A *controller* picks each flight's decision
variables:

* :class:`FixedPolicy` -- the same values every flight;
* :class:`RecedingHorizon` -- after each flight, the state observed on the flown model (the micro
  model: the orchard) is the initial state of an optimisation of the next flight on the planning
  model (the macro model: the predictor), by :func:`adrswarm.design.optimize`; the best point is
  flown, and so on until ``target`` or ``flights``.

:func:`campaign` returns the summary Dataset over ``flight`` (decision values, robots flown, the
measured ``progress`` and ``waste`` of every flight, the prediction the controller planned with)
and, with ``out``, writes every flight's Result and the summary as NetCDF.
The controllers live in :mod:`adrswarm.design.controllers`, the ties between flights in
:mod:`adrswarm.design.campaign_ties`, the files in :mod:`adrswarm.design.campaign_io` and
:func:`~adrswarm.design.best_fixed.best_fixed_policy` (the fixed policy to compare with) in
:mod:`adrswarm.design.best_fixed`; their names are importable from here too.
"""

from __future__ import annotations

import json
import logging
import math
import time as _time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from adrswarm.design.campaign_io import load_campaign, save_campaign
from adrswarm.design.campaign_ties import CarryOver, KeepRegionSize, moving_region
from adrswarm.design.controllers import FixedPolicy, RecedingHorizon
from adrswarm.design.objectives import Objective
from adrswarm.design.settings import RunSettings
from adrswarm.design.variables import as_template
from adrswarm.flight_state import FlightState
from adrswarm.progress import progress_bar
from adrswarm.scenario import ScenarioError

__all__ = [
    "campaign",
    "flights_to_target",
    "FixedPolicy",
    "RecedingHorizon",
    "CarryOver",
    "KeepRegionSize",
    "moving_region",
    "save_campaign",
    "load_campaign",
]

log = logging.getLogger(__name__)


def _check(flights, target, lost_fraction, model) -> None:
    from adrswarm.simulate import MODELS

    problems = []
    if isinstance(flights, bool) or not isinstance(flights, (int, np.integer)) or not 1 <= flights <= 1000:
        problems.append(f"flights must be a whole number in [1, 1000], got {flights!r}")
    if target is not None and not (isinstance(target, (int, float)) and math.isfinite(target)):
        problems.append(f"target must be a finite number, got {target!r}")
    if not (isinstance(lost_fraction, (int, float)) and 0 <= lost_fraction < 1):
        problems.append(f"lost_fraction (robots lost between flights) must lie in [0, 1), got {lost_fraction!r}")
    if model not in MODELS:
        problems.append(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if problems:
        raise ScenarioError(problems)


def _reached(value: float, target: float | None, sense: str) -> bool:
    if target is None or not math.isfinite(value):
        return False
    return value >= target if sense == "max" else value <= target


def campaign(
    plan,
    controller,
    *,
    flights: int,
    progress_objective: Objective,
    waste_objective: Objective | None = None,
    target: float | None = None,
    lost_fraction: float = 0.0,
    seed: int = 0,
    out: str | Path | None = None,
    overwrite: bool = False,
    show_progress: bool = False,
    settings: RunSettings | None = None,
    **run,
) -> xr.Dataset:
    r"""Fly a campaign and return its summary Dataset (dimension ``flight``).

    plan : the flight plan (a built-in name, Scenario or :class:`ScenarioTemplate`); the first
        flight starts from its initial conditions, every later one from the previous flight's
        :class:`FlightState`.
    controller : :class:`FixedPolicy` or :class:`RecedingHorizon` (anything with ``plan(state,
        template, ties) -> (assignment, info)``).
    progress_objective : read from each flight's Result (e.g. ``eta_poll()``: the pollinated
        fraction so far, since flowers carry over); ``target`` stops the campaign once reached
        (>= for a maximised, <= for a minimised objective).
    waste_objective : a per-flight cost read from each Result (e.g. ``eta_waste()``; markers
        restart at zero every flight, so it is that flight's own); summed in ``total_waste``.
    settings : :class:`~adrswarm.design.settings.RunSettings` (or its fields as keywords): the
        flown ``model`` ("micro" by default: the orchard) and its ``options``; ``ties`` applied
        to every flight after the controller's values (e.g. FlightSpeedTie, KeepRegionSize);
        ``progress`` as ``show_progress``.
    seed : flight ``i`` runs with seed ``seed + i``.
    lost_fraction : of the robots that come home, the fraction lost before the next flight
        (rounded to whole robots).
    out : a directory for ``flight-NN.nc`` (every flight's Result) and ``campaign.nc``.
    """
    from adrswarm.result import save_result
    from adrswarm.simulate import simulate

    run = RunSettings.resolve(settings, run, "campaign", "micro").in_process("campaign")
    model, options, ties = run.model, run.options, run.ties
    show_progress = show_progress or run.progress

    _check(flights, target, lost_fraction, model)
    template = as_template(plan)
    first = template.build({})
    for obj in (progress_objective, waste_objective):
        if obj is not None:
            problems = obj.check(first)
            if problems:
                raise ScenarioError(problems)
    if out is not None:
        out = Path(out)
        existing = [
            p for p in [out / "campaign.nc"] + [out / f"flight-{i + 1:02d}.nc" for i in range(flights)] if p.exists()
        ]
        if existing and not overwrite:
            raise FileExistsError(f"{existing[0]} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    state: FlightState | None = None
    rows: list[dict] = []
    results: list[xr.Dataset] = []
    start = _time.perf_counter()
    with progress_bar(show_progress, flights, "campaign", unit="flight") as bar:
        for i in range(flights):
            t0 = _time.perf_counter()
            assignment, info = controller.plan(state, template, ties)
            planned = _time.perf_counter() - t0
            scenario = template.build(assignment)
            for tie in ties:
                scenario = tie.apply(scenario)
            t1 = _time.perf_counter()
            result = simulate(
                scenario,
                model=model,
                seed=seed + i,
                keep_stationary=model == "micro",
                initial=state,
                **dict(options or {}),
            )
            flown = _time.perf_counter() - t1
            state = FlightState.from_result(result)
            came_home = state.robots
            next_robots = int(round(came_home * (1.0 - lost_fraction)))
            state = state.with_robots(next_robots)
            row = {
                "assignment": assignment,
                "robots_flown": _robots_at_start(result),
                "robots_home": came_home,
                "progress": progress_objective(result),
                "waste": waste_objective(result) if waste_objective is not None else math.nan,
                "predicted": info.get("predicted", math.nan),
                "planning_runs": info.get("evaluations", 0),
                "plan_time_s": planned,
                "flight_time_s": flown,
            }
            rows.append(row)
            results.append(result)
            log.info(
                "flight %d: %s -> %s = %.6g (predicted %.6g), %d robots flown, %.6g home",
                i + 1,
                assignment,
                progress_objective.name,
                row["progress"],
                row["predicted"],
                row["robots_flown"],
                came_home,
            )
            if out is not None:
                save_result(result, out / f"flight-{i + 1:02d}.nc", overwrite=overwrite)
            bar.update(1)
            if _reached(row["progress"], target, progress_objective.sense) or next_robots == 0:
                break
    summary = _summary(
        rows,
        controller,
        progress_objective,
        waste_objective,
        target,
        model,
        lost_fraction,
        seed,
        flights,
        _time.perf_counter() - start,
    )
    if out is not None:
        save_campaign(summary, out / "campaign.nc", overwrite=overwrite)
    return summary


def _robots_at_start(result: xr.Dataset) -> float:
    """Robots at the first output of a flight: the count (micro) or the mobile mass over m."""
    from adrswarm.result import scenario_of

    mobile = list(scenario_of(result).mobile_species)
    first = result.isel(time=0)
    if "count" in result:
        return float(first["count"].sel(species=mobile).sum())
    return float(first["mass"].sel(species=mobile).sum()) / float(result.attrs["element_mass"])


def flights_to_target(values: Sequence[float], target: float, sense: str = "max") -> int | None:
    """The number of the first flight (1-based) whose value reaches ``target``, or None."""
    for i, v in enumerate(values):
        if _reached(float(v), target, sense):
            return i + 1
    return None


def _summary(
    rows, controller, progress_objective, waste_objective, target, model, lost_fraction, seed, flights, wall
) -> xr.Dataset:
    names = sorted({k for r in rows for k in r["assignment"]})
    n = len(rows)
    data = {}
    for name in names:
        data[f"decision:{name}"] = (
            "flight",
            np.array([float(r["assignment"].get(name, math.nan)) for r in rows]),
            {"long_name": f"decision {name}"},
        )
    for key, long_name, units in (
        ("robots_flown", "robots that flew", "1"),
        ("robots_home", "robots that came home (not failed in flight)", "1"),
        ("progress", f"{progress_objective.name} measured after the flight", "1"),
        ("waste", f"{waste_objective.name if waste_objective else 'waste'} of the flight", "1"),
        ("predicted", f"{progress_objective.name} the controller predicted for the flight", "1"),
        ("planning_runs", "model runs of the flight's planning", "1"),
        ("plan_time_s", "wall time of the planning", "s"),
        ("flight_time_s", "wall time of the flight", "s"),
    ):
        data[key] = (
            "flight",
            np.array([r[key] for r in rows], dtype=np.float64),
            {"long_name": long_name, "units": units},
        )
    data["total_waste"] = (
        "flight",
        np.cumsum(data["waste"][1]),
        {"long_name": "waste of the campaign so far", "units": "1"},
    )
    ds = xr.Dataset(data, coords={"flight": ("flight", np.arange(1, n + 1), {"long_name": "flight number"})})
    reached = flights_to_target(ds["progress"].values, target, progress_objective.sense) if target is not None else None
    ds.attrs.update(
        {
            "kind": "campaign",
            "controller": controller.describe(),
            "model": model,
            "progress_objective": progress_objective.name,
            "progress_sense": progress_objective.sense,
            "waste_objective": waste_objective.name if waste_objective else "none",
            "target": "none" if target is None else float(target),
            "flights_to_target": "not reached" if reached is None else int(reached),
            "flights_planned": int(flights),
            "lost_fraction": float(lost_fraction),
            "seed": int(seed),
            "wall_time_s": float(wall),
            "decisions": json.dumps(names),
        }
    )
    return ds
