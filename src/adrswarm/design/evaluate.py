r"""One evaluation of a design point: assignment -> Scenario -> cached model run -> objectives.

:class:`Evaluator` holds everything fixed across a study (template, ties, robot constraints,
model, options, objectives, cache) and evaluates lists of points through Dask
(:mod:`adrswarm.design.executor`). Points are prepared on the client: a point whose values do
not make a valid scenario, or whose policy the robots cannot run, is marked infeasible with its
reasons and never run. Bad input that concerns every point (an objective time that is not an
output, an unknown option) raises before any work starts.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from adrswarm.design.cache import ResultCache, cache_key, run_request
from adrswarm.design.objectives import Objective
from adrswarm.design.variables import InfeasibleDesign, ScenarioTemplate
from adrswarm.policy import RobotConstraints, flight_speed, policy_problems
from adrswarm.scenario import Scenario, ScenarioError

__all__ = ["Evaluator", "Outcome", "RunSpec", "run_one", "outputs_read"]


@dataclass(frozen=True)
class RunSpec:
    """What a worker needs for one run: the Scenario itself (a thread worker uses it as it is,
    a process worker unpickles it without validating it again), the model, its options, the
    seed, the objectives and the cache directory."""

    scenario: Scenario
    model: str
    options: dict
    seed: int | None
    objectives: tuple[Objective, ...]
    cache_dir: str | None

    @property
    def request(self) -> dict:
        return run_request(self.scenario.hash, self.model, self.options, self.seed)

    @property
    def key(self) -> str:
        return cache_key(self.scenario.hash, self.model, self.options, self.seed)


def run_one(spec: RunSpec) -> dict:
    """Run (or load from the cache) one model evaluation and compute its objectives.

    Returns a small summary, never the Result: ``{"values": {name: float}, "from_cache": bool,
    "run_time": s, "error": str | None, "worker": address}``.
    A model that refuses the scenario (ScenarioError/ValueError, e.g. a stability bound) gives an
    ``error`` instead of values; anything else propagates. A cache entry that cannot be read or
    does not match the request is computed again (and replaced).
    """
    from adrswarm.simulate import simulate

    start = _time.perf_counter()
    cache = ResultCache(spec.cache_dir) if spec.cache_dir else None
    key, request = spec.key, spec.request
    result = cache.get(key, request) if cache is not None else None
    from_cache = result is not None
    if result is None:
        try:
            result = simulate(spec.scenario, model=spec.model, seed=spec.seed)
        except (ScenarioError, ValueError) as exc:
            elapsed = _time.perf_counter() - start
            return {
                "values": {},
                "from_cache": False,
                "run_time": elapsed,
                "error": str(exc),
                "worker": _worker_address(),
            }
        if cache is not None:
            cache.put(key, result, request)
    values = {o.name: o(result) for o in spec.objectives}
    return {
        "values": values,
        "from_cache": from_cache,
        "run_time": _time.perf_counter() - start,
        "error": None,
        "worker": _worker_address(),
    }


def outputs_read(scenario: Scenario, objectives: Sequence[Objective]) -> Scenario:
    """``scenario`` with only the output times the objectives read, ending at the latest of them;
    unchanged when an objective does not declare its times (:attr:`Objective.reads`) or when it
    already has exactly these outputs.

    Every output costs the models work (the macro schemes end a step and map the fields to the
    output grid at each one), and nothing after the last time read is needed at all.
    """
    wanted = [o.times_read(scenario) for o in objectives]
    if any(w is None for w in wanted):
        return scenario
    times = np.unique(np.concatenate(wanted))
    if np.array_equal(times, scenario.output_times()):
        return scenario
    end = float(times[-1])
    if end <= 0.0:  # only the initial state is read: keep the flight, a t_end must be > 0
        end = scenario.time.t_end
    time = {**scenario.time.model_dump(), "t_end": end, "output_times": times.tolist(), "output_every": None}
    return scenario.replace(time=time)


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return ""


@dataclass
class Outcome:
    """The evaluation of one point: objective values (NaN when not run), feasibility and reasons,
    derived quantities (``flight_speed`` [length/time], ``D_<motion>`` [length^2/time]) and the
    address of the Dask worker that ran it."""

    assignment: dict
    values: dict
    feasible: bool
    reason: str = ""
    derived: dict = field(default_factory=dict)
    from_cache: bool = False
    run_time: float = math.nan
    scenario_hash: str = ""
    worker: str = ""


@dataclass
class Evaluator:
    """Evaluate points of a design space with one model.

    ties : transformations applied after the assignment (e.g. :class:`FlightSpeedTie`).
    constraints : robot limits checked on each point's policy (None: not checked).
    cache : a :class:`ResultCache`, or None for no caching.
    trim_outputs : run each point with only the output times its objectives read
        (:func:`outputs_read`); the objective values are those of the full run.
    """

    template: ScenarioTemplate
    objectives: tuple[Objective, ...]
    model: str = "macro"
    options: Mapping = field(default_factory=dict)
    seed: int | None = None
    ties: Sequence = ()
    constraints: RobotConstraints | None = None
    cache: ResultCache | None = None
    trim_outputs: bool = True

    def __post_init__(self):
        from adrswarm.options import MODEL_NAMES

        if self.model not in MODEL_NAMES:
            raise ValueError(f"model must be one of {', '.join(MODEL_NAMES)}, got {self.model!r}")
        if not self.objectives:
            raise ValueError("give at least one objective")
        names = [o.name for o in self.objectives]
        if len(set(names)) != len(names):
            raise ValueError(f"objective names must be distinct, got {names}")
        self.objectives = tuple(self.objectives)
        self.options = dict(self.options)

    def scenario(self, assignment: Mapping) -> Scenario:
        """The scenario of a point, ties and options applied; :class:`InfeasibleDesign` if none."""
        scenario = self.template.build(assignment)
        for tie in self.ties:
            scenario = tie.apply(scenario)
        if self.options:
            try:
                scenario = scenario.with_options(self.model, **self.options)
            except ScenarioError as exc:
                raise ValueError("; ".join(p.replace("options.", "option ", 1) for p in exc.problems)) from None
        if self.constraints is not None:
            problems = policy_problems(scenario, self.constraints)
            if problems:
                raise InfeasibleDesign(problems)
        return scenario

    def _derived(self, scenario: Scenario) -> dict:
        out = {"flight_speed": 0.0}
        for name, motion in scenario.motions.items():
            out[f"D_{name}"] = scenario.diffusion_bounds[name]  # the largest, for a D that varies
            out["flight_speed"] = max(out["flight_speed"], flight_speed(scenario, motion))
        return out

    def prepare(
        self, assignments: Sequence[Mapping], seeds: Sequence | None = None
    ) -> tuple[list[Outcome], list[RunSpec | None]]:
        """Outcomes with feasibility filled in and the run of each feasible point; raises
        ``ValueError`` listing input problems that are not a matter of the point (objective times)."""
        outcomes, specs, problems = [], [], []
        for i, assignment in enumerate(assignments):
            assignment = {k: (v.item() if hasattr(v, "item") else v) for k, v in assignment.items()}
            nan = {o.name: math.nan for o in self.objectives}
            try:
                scenario = self.scenario(assignment)
            except InfeasibleDesign as exc:
                outcomes.append(Outcome(assignment, nan, False, "; ".join(exc.reasons)))
                specs.append(None)
                continue
            for o in self.objectives:
                problems.extend(q for q in o.check(scenario) if q not in problems)
            options = scenario.options.for_model(self.model).model_dump(mode="json")
            seed = self.seed if seeds is None else seeds[i]
            run = outputs_read(scenario, self.objectives) if self.trim_outputs else scenario
            spec = RunSpec(
                run,
                self.model,
                options,
                None if seed is None else int(seed),
                self.objectives,
                None if self.cache is None else str(self.cache.directory),
            )
            outcomes.append(
                Outcome(assignment, nan, True, derived=self._derived(scenario), scenario_hash=scenario.hash)
            )
            specs.append(spec)
        if problems:
            raise ValueError("; ".join(problems))
        return outcomes, specs

    def evaluate(
        self, assignments: Sequence[Mapping], client, *, seeds=None, progress=False, desc="runs", prepared=None
    ) -> list[Outcome]:
        """Evaluate every point through ``client`` (infeasible points are not run); ``prepared``:
        what :meth:`prepare` returned for these points, so that they are not built twice."""
        from adrswarm.design.executor import run_all

        outcomes, specs = self.prepare(assignments, seeds) if prepared is None else prepared
        todo = [i for i, s in enumerate(specs) if s is not None]
        results = run_all(run_one, [specs[i] for i in todo], client, progress=progress, desc=desc)
        for i, res in zip(todo, results):
            out = outcomes[i]
            out.from_cache, out.run_time, out.worker = res["from_cache"], res["run_time"], res["worker"]
            if res["error"] is not None:
                out.feasible, out.reason = False, f"{self.model} model refused the run: {res['error']}"
            else:
                out.values = res["values"]
        return outcomes
