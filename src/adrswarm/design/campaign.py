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
:func:`best_fixed_policy` finds the fixed policy to compare with, by a campaign of each candidate
on the planning model.
"""

from __future__ import annotations

import json
import logging
import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from adrswarm.design.objectives import Objective
from adrswarm.design.variables import InfeasibleDesign, ScenarioTemplate, Variable, as_template
from adrswarm.flight_state import FlightState
from adrswarm.progress import progress_bar
from adrswarm.scenario import Scenario, ScenarioError

__all__ = [
    "campaign",
    "best_fixed_policy",
    "FixedPolicy",
    "RecedingHorizon",
    "CarryOver",
    "KeepRegionSize",
    "moving_region",
    "flights_to_target",
    "save_campaign",
    "load_campaign",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CarryOver:
    """A tie (applied after a design point is built) that starts the flight from ``state``
    (its robots fly): :meth:`FlightState.start`. Lets the optimisers plan the next flight."""

    state: FlightState

    def apply(self, scenario: Scenario) -> Scenario:
        try:
            return self.state.start(scenario)
        except ScenarioError as exc:
            raise InfeasibleDesign(exc.problems) from None


@dataclass(frozen=True)
class KeepRegionSize:
    """A tie that keeps an initial region's size while a variable moves its lower corner:
    ``upper = lower + size`` for ``initial[index]`` (a single box); size [length] per axis, None
    to leave an axis alone. The hive lane of a pollination campaign is ``initial[0].region.lower[1]``."""

    index: int
    size: tuple[float | None, ...]

    @classmethod
    def of(cls, scenario: Scenario, index: int) -> KeepRegionSize:
        """Keep the size that ``initial[index]``'s box has in ``scenario``."""
        if not 0 <= index < len(scenario.initial):
            raise ScenarioError([f"initial[{index}] does not exist (the scenario has {len(scenario.initial)})"])
        region = scenario.initial[index].region
        if isinstance(region, list) or not hasattr(region, "upper"):
            raise ScenarioError([f"initial[{index}].region must be a single rectangle to keep its size"])
        return cls(index, tuple(float(u - lo) for lo, u in zip(region.lower, region.upper)))

    def apply(self, scenario: Scenario) -> Scenario:
        data = scenario.to_dict()
        try:
            region = data["initial"][self.index]["region"]
        except IndexError:
            raise InfeasibleDesign([f"initial[{self.index}] does not exist"]) from None
        if isinstance(region, list) or region.get("shape") != "rectangle":
            raise InfeasibleDesign([f"initial[{self.index}].region must be a single rectangle to keep its size"])
        region["upper"] = [lo + s if s is not None else up
                           for lo, up, s in zip(region["lower"], region["upper"], self.size)]
        try:
            return Scenario.from_dict(data)
        except ScenarioError as exc:
            raise InfeasibleDesign(exc.problems) from None


def moving_region(scenario: Scenario, index: int, axis: int, lower: float, upper: float, name: str | None = None):
    """Make the lower corner of ``initial[index]``'s box a decision variable along ``axis`` (0 = x),
    in ``[lower, upper]``, keeping the box's size: ``(template, variable, tie)``.

    The template's box spans ``[lower, upper + size)`` on that axis, so that every value builds
    a valid scenario; the tie (:class:`KeepRegionSize`, apply it after the variable) then gives
    the box its size again. The pollination hive lane is ``moving_region(plan, 0, 1, 0, 15)``.
    """
    keep = KeepRegionSize.of(scenario, index)
    data = scenario.to_dict()
    region = data["initial"][index]["region"]
    region["lower"][axis], region["upper"][axis] = float(lower), float(upper) + keep.size[axis]
    size = tuple(s if a == axis else None for a, s in enumerate(keep.size))
    label = name or f"initial{index}_{'xyz'[axis]}"
    variable = Variable(label, float(lower), float(upper), targets=(f"initial[{index}].region.lower[{axis}]",))
    return ScenarioTemplate(base=Scenario.from_dict(data)), variable, KeepRegionSize(index, size)


@dataclass(frozen=True)
class FixedPolicy:
    """The same decision values every flight; ``assignment`` {name or path: value}."""

    assignment: Mapping[str, float]

    def plan(self, state: FlightState | None, template, ties) -> tuple[dict, dict]:
        return dict(self.assignment), {}

    def describe(self) -> str:
        return "fixed " + json.dumps(dict(self.assignment), sort_keys=True)


@dataclass(frozen=True)
class RecedingHorizon:
    """Plan each flight from the observed state by optimising ``variables`` for ``objective``
    on ``model`` (default the macro model), started from that state.

    method : one of :data:`adrswarm.design.optimize.METHODS` (``budget`` runs, ``x0`` the first
        point) or ``"grid"``: every combination of ``budget`` evenly spaced values per variable
        (:func:`adrswarm.design.sweep`; sure to find the best of a piecewise-constant objective,
        such as a hive lane that moves by whole output cells). options : the planning model's
        options. fixed : values that are not decided (applied before the variables).
    Planning runs are not cached (each plan starts from a new state).
    """

    variables: tuple[Variable, ...]
    objective: Objective
    model: str = "macro"
    method: str = "grid"
    budget: int = 16
    options: Mapping = field(default_factory=dict)
    fixed: Mapping[str, float] = field(default_factory=dict)
    x0: Mapping[str, float] | None = None
    seed: int = 0

    def __post_init__(self):
        from adrswarm.design.optimize import METHODS

        if self.method not in METHODS + ("grid",):
            raise ValueError(f"method must be one of {', '.join(METHODS + ('grid',))}, got {self.method!r}")
        if self.method == "grid" and any(len(v.targets) != 1 for v in self.variables):
            raise ValueError("method 'grid' needs variables that set one target each")
        least = 2 if self.method == "grid" else 1
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < least:
            raise ValueError(f"budget must be a whole number >= {least}, got {self.budget!r}")

    def plan(self, state: FlightState | None, template, ties) -> tuple[dict, dict]:
        from adrswarm.design.optimize import best_point, optimize
        from adrswarm.design.sweep import best, sweep

        if template.builtin is not None:
            start = ScenarioTemplate(builtin=template.builtin, arguments={**template.arguments, **self.fixed})
        else:
            start = ScenarioTemplate(base=template.build(dict(self.fixed)))
        all_ties = tuple(ties) + ((CarryOver(state),) if state is not None else ())
        common = {"model": self.model, "options": self.options, "ties": all_ties, "cache": False, "workers": 1}
        if self.method == "grid":
            axes = {v.targets[0]: list(np.linspace(v.lower, v.upper, self.budget)) for v in self.variables}
            study = sweep(start, axes, [self.objective], **common)
            found = best(study, self.objective.name)
            values = {v.name: found[v.targets[0]] for v in self.variables}
            runs = int(np.prod([len(a) for a in axes.values()]))
        else:
            study = optimize(start, self.variables, self.objective, method=self.method, budget=self.budget,
                             x0=self.x0, seed=self.seed, **common)
            found = best_point(study)
            values = {v.name: found[v.name] for v in self.variables}
            runs = int(study.sizes["evaluation"])
        assignment = {**self.fixed}
        for v in self.variables:
            for target in v.targets:
                assignment[target] = values[v.name]
        return assignment, {"predicted": found[self.objective.name], "evaluations": runs}

    def describe(self) -> str:
        names = ", ".join(f"{v.name} in [{v.lower:g}, {v.upper:g}]" for v in self.variables)
        return (f"receding horizon: {self.method} ({self.budget} {self.model} runs) over {names} "
                f"for {self.objective.name}")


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
    model: str = "micro",
    options: Mapping | None = None,
    ties: Sequence = (),
    lost_fraction: float = 0.0,
    seed: int = 0,
    out: str | Path | None = None,
    overwrite: bool = False,
    show_progress: bool = False,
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
    model, options : the flown model ("micro": the orchard) and its options; seed : flight ``i``
        runs with seed ``seed + i``.
    ties : applied to every flight after the controller's values (e.g. FlightSpeedTie,
        KeepRegionSize). lost_fraction : of the robots that come home, the fraction lost before
        the next flight (rounded to whole robots).
    out : a directory for ``flight-NN.nc`` (every flight's Result) and ``campaign.nc``.
    """
    from adrswarm.result import save_result
    from adrswarm.simulate import simulate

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
        existing = [p for p in [out / "campaign.nc"] + [out / f"flight-{i + 1:02d}.nc" for i in range(flights)]
                    if p.exists()]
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
            result = simulate(scenario, model=model, seed=seed + i, keep_stationary=model == "micro", initial=state,
                              **dict(options or {}))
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
            log.info("flight %d: %s -> %s = %.6g (predicted %.6g), %d robots flown, %.6g home", i + 1, assignment,
                     progress_objective.name, row["progress"], row["predicted"], row["robots_flown"], came_home)
            if out is not None:
                save_result(result, out / f"flight-{i + 1:02d}.nc", overwrite=overwrite)
            bar.update(1)
            if _reached(row["progress"], target, progress_objective.sense) or next_robots == 0:
                break
    summary = _summary(rows, controller, progress_objective, waste_objective, target, model, lost_fraction, seed,
                       flights, _time.perf_counter() - start)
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


def _summary(rows, controller, progress_objective, waste_objective, target, model, lost_fraction, seed, flights,
             wall) -> xr.Dataset:
    names = sorted({k for r in rows for k in r["assignment"]})
    n = len(rows)
    data = {}
    for name in names:
        data[f"decision:{name}"] = ("flight", np.array([float(r["assignment"].get(name, math.nan)) for r in rows]),
                                    {"long_name": f"decision {name}"})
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
        data[key] = ("flight", np.array([r[key] for r in rows], dtype=np.float64), {"long_name": long_name,
                                                                                     "units": units})
    data["total_waste"] = ("flight", np.cumsum(data["waste"][1]), {"long_name": "waste of the campaign so far",
                                                                   "units": "1"})
    ds = xr.Dataset(data, coords={"flight": ("flight", np.arange(1, n + 1), {"long_name": "flight number"})})
    reached = flights_to_target(ds["progress"].values, target, progress_objective.sense) if target is not None else None
    ds.attrs.update({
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
    })
    return ds


def save_campaign(ds: xr.Dataset, path, overwrite: bool = False) -> Path:
    """Write a campaign summary to NetCDF atomically (variable names with ``:`` are kept as attributes)."""
    from adrswarm.atomic import atomic_path
    from adrswarm.result import ENGINE

    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    renamed = ds.rename({v: v.replace(":", "_") for v in ds.data_vars if ":" in v})
    for v in ds.data_vars:
        if ":" in v:
            renamed[v.replace(":", "_")].attrs["decision"] = v.split(":", 1)[1]
    with atomic_path(path) as tmp:
        renamed.to_netcdf(tmp, engine=ENGINE)
    return path


def load_campaign(path) -> xr.Dataset:
    """Read a summary written by :func:`save_campaign` (decision variables named ``decision:NAME`` again)."""
    from adrswarm.result import ENGINE

    with xr.open_dataset(path, engine=ENGINE) as ds:
        ds = ds.load()
    return ds.rename({v: f"decision:{ds[v].attrs['decision']}" for v in ds.data_vars if "decision" in ds[v].attrs})


def best_fixed_policy(
    plan,
    candidates: Sequence[Mapping[str, float]],
    *,
    flights: int,
    progress_objective: Objective,
    waste_objective: Objective | None = None,
    target: float | None = None,
    model: str = "macro",
    options: Mapping | None = None,
    ties: Sequence = (),
    lost_fraction: float = 0.0,
) -> tuple[dict, list[xr.Dataset]]:
    """The best of ``candidates`` (fixed assignments) flown as whole campaigns on ``model``:
    fewest flights to ``target``, then the best final progress, then the least total waste.
    Returns ``(assignment, summaries)``, one summary per candidate."""
    if not candidates:
        raise ValueError("give at least one candidate fixed policy")
    summaries, keys = [], []
    sign = 1.0 if progress_objective.sense == "max" else -1.0
    for candidate in candidates:
        ds = campaign(plan, FixedPolicy(dict(candidate)), flights=flights, progress_objective=progress_objective,
                      waste_objective=waste_objective, target=None, model=model, options=options, ties=ties,
                      lost_fraction=lost_fraction)
        values = ds["progress"].values
        reached = flights_to_target(values, target, progress_objective.sense) if target is not None else None
        waste = float(ds["total_waste"].values[(reached or len(values)) - 1]) if waste_objective else 0.0
        keys.append((reached if reached is not None else math.inf, -sign * float(values[-1]), waste))
        summaries.append(ds)
    best = min(range(len(candidates)), key=lambda j: keys[j])
    return dict(candidates[best]), summaries
