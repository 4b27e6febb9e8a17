r"""Optimizers over decision variables, evaluating a model (by default the macro model) on Dask.

Methods:

* ``"cma"`` -- CMA-ES (the ``cma`` package) for global or noisy problems; each generation's
  population is evaluated in parallel. Infeasible points get a fitness worse than every feasible
  one (CMA-ES uses ranks only, so the size of the penalty does not matter).
* ``"L-BFGS-B"`` -- scipy's bounded quasi-Newton method for smooth problems; the forward-difference
  gradient's ``n + 1`` points are evaluated in parallel.
* ``"Nelder-Mead"``, ``"Powell"`` -- scipy's bounded derivative-free local methods (serial).
* ``"bounded"`` -- scipy's bounded scalar minimiser (Brent), for one variable.
* ``"gradient"`` -- optimal control of whole fields by gradients of the macro model: the
  variables are :class:`adrswarm.adjoint.Controls` (fields on grids and constants); see
  :func:`adrswarm.design.optimal_control.optimize_controls` (options in ``gradient``).

The search runs in the unit cube (each variable mapped by :meth:`Variable.to_unit`, linear or
log). The result is a Dataset over ``evaluation`` (every point tried, in order) with the variable
values, every objective, ``feasible``, ``from_cache`` and ``batch``; its attributes give the
optimum (``best`` as JSON), the method, its stopping message and the number of evaluations.
"""

from __future__ import annotations

import json
import math
import time as _time
from collections.abc import Mapping, Sequence

import numpy as np
import xarray as xr

from adrswarm.design.evaluate import Evaluator
from adrswarm.design.objectives import Objective
from adrswarm.design.settings import RunSettings
from adrswarm.design.sweep import var_name
from adrswarm.design.variables import Variable, as_template
from adrswarm.progress import progress_bar

__all__ = ["optimize", "check_arguments", "METHODS", "best_point"]

METHODS = ("cma", "L-BFGS-B", "Nelder-Mead", "Powell", "bounded", "gradient")
_FD_STEP = 1e-4  # forward-difference step in the unit cube


class _Study:
    """Evaluates batches of unit-cube points and keeps the history."""

    def __init__(self, evaluator: Evaluator, variables, objective: Objective, client, bar=None):
        self.evaluator, self.variables, self.objective = evaluator, variables, objective
        self.client, self.bar = client, bar
        self.history: list = []  # (batch, outcome)
        self.n_batches = 0

    def assignment(self, u) -> dict:
        out: dict = {}
        for var, ui in zip(self.variables, np.atleast_1d(u)):
            value = var.from_unit(ui)
            for target in var.targets:
                out[target] = value
        return out

    def losses(self, batch: Sequence) -> list[float]:
        """Signed objective (to minimise) at each unit point; NaN where infeasible."""
        points = [self.assignment(u) for u in batch]
        outcomes = self.evaluator.evaluate(points, self.client, progress=False)
        for out, u in zip(outcomes, batch):
            out.assignment = {v.name: v.from_unit(ui) for v, ui in zip(self.variables, np.atleast_1d(u))}
            self.history.append((self.n_batches, out))
        self.n_batches += 1
        if self.bar is not None:
            worst = self._worst()
            best = self.objective.signed(self._best()) if math.isfinite(self._best()) else math.nan
            self.bar.update(len(batch))
            self.bar.set_postfix_str(f"best {self.objective.name} = {best:.6g}" if worst is not None else "")
        return [self.objective.signed(o.values[self.objective.name]) if o.feasible else math.nan for o in outcomes]

    def loss(self, u) -> float:
        value = self.losses([np.asarray(u, dtype=float)])[0]
        return _penalised([value], self._worst())[0]

    def _best(self) -> float:
        vals = [
            self.objective.signed(o.values[self.objective.name])
            for _, o in self.history
            if o.feasible and math.isfinite(o.values[self.objective.name])
        ]
        return min(vals) if vals else math.nan

    def _worst(self) -> float:
        vals = [
            self.objective.signed(o.values[self.objective.name])
            for _, o in self.history
            if o.feasible and math.isfinite(o.values[self.objective.name])
        ]
        return max(vals) if vals else 0.0


def _penalised(values, worst: float) -> list[float]:
    """NaN or inf (infeasible, or a metric with nothing to divide) -> worse than the worst seen."""
    finite = [v for v in values if math.isfinite(v)]
    bad = max(finite + [worst]) + 1.0 + abs(max(finite + [worst]))
    return [v if math.isfinite(v) else bad for v in values]


def _run_cma(study: _Study, x0, budget, popsize, sigma0, tol, seed) -> str:
    import cma

    opts = {
        "bounds": [0.0, 1.0],
        "maxfevals": budget,
        "verbose": -9,
        "seed": int(seed) + 1,  # cma treats seed 0 as "random"
        "tolfun": tol,
        "tolx": tol,
    }
    if popsize is not None:
        opts["popsize"] = int(popsize)
    if len(x0) == 1:
        opts["maxstd"] = math.inf  # cma 4.x fails to cap the std of a 1-D search (uninitialised vector)
    es = cma.CMAEvolutionStrategy(list(x0), sigma0, opts)
    while not es.stop():
        X = es.ask()
        f = _penalised(study.losses(X), study._worst())
        es.tell(X, f)
    return json.dumps({k: str(v) for k, v in es.stop().items()})


def _run_lbfgsb(study: _Study, x0, budget, tol) -> str:
    from scipy.optimize import minimize

    n = len(x0)

    def fun_grad(u):
        u = np.asarray(u, dtype=float)
        steps = np.where(u + _FD_STEP <= 1.0, _FD_STEP, -_FD_STEP)
        batch = [u] + [u + steps[i] * np.eye(n)[i] for i in range(n)]
        vals = _penalised(study.losses(batch), study._worst())
        grad = np.array([(vals[i + 1] - vals[0]) / steps[i] for i in range(n)])
        return vals[0], grad

    res = minimize(
        fun_grad,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * n,
        options={"maxfun": max(1, budget // (n + 1)), "ftol": tol, "gtol": tol},
    )
    return str(res.message)


def _run_scipy_local(study: _Study, method, x0, budget, tol) -> str:
    from scipy.optimize import minimize

    options = (
        {"maxfev": budget, "xatol": tol, "fatol": tol}
        if method == "Nelder-Mead"
        else {"maxfev": budget, "xtol": tol, "ftol": tol}
    )
    res = minimize(study.loss, x0, method=method, bounds=[(0.0, 1.0)] * len(x0), options=options)
    return str(res.message)


def _run_bounded(study: _Study, budget, tol) -> str:
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(
        lambda u: study.loss([u]), bounds=(0.0, 1.0), method="bounded", options={"xatol": tol, "maxiter": budget}
    )
    return str(res.message)


def check_arguments(
    variables: Sequence[Variable],
    *,
    method: str = "cma",
    x0: Mapping[str, float] | None = None,
    budget: int = 60,
    popsize: int | None = None,
    sigma0: float = 0.3,
    tol: float = 1e-6,
    seed: int = 0,
    run_seed: int | None = None,
    workers: int | None = None,
) -> None:
    """Refuse bad arguments of :func:`optimize` before any work, all at once: one ``ValueError``
    whose message lists every problem (``name must be ..., got value``), separated by ``; ``.

    Callers that start their own cluster (the CLI) call this first.
    """
    problems = []
    if method not in METHODS:
        problems.append(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    variables = list(variables)
    if not variables:
        problems.append("give at least one variable")
    if method == "bounded" and len(variables) > 1:
        problems.append(f"method 'bounded' optimises one variable, got {len(variables)}")
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        problems.append(f"variable names must be distinct, got {names}")

    def integer(name, value, low, allow_none=False):
        if value is None and allow_none:
            return
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            problems.append(f"{name} must be an integer >= {low}, got {value!r}")

    integer("budget", budget, 1)
    integer("popsize", popsize, 2, allow_none=True)
    integer("seed", seed, 0)
    integer("run_seed", run_seed, 0, allow_none=True)
    integer("workers", workers, 1, allow_none=True)
    if not (isinstance(sigma0, (int, float)) and 0 < sigma0 <= 1):
        problems.append(f"sigma0 (the initial CMA-ES step in the unit cube) must lie in (0, 1], got {sigma0!r}")
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        problems.append(f"tol must lie in (0, 1), got {tol!r}")
    x0 = dict(x0 or {})
    unknown = sorted(set(x0) - set(names))
    if unknown:
        problems.append(f"x0 names unknown variables {unknown} (variables: {', '.join(names)})")
    for v in variables:
        value = x0.get(v.name)
        if value is not None and not (isinstance(value, (int, float)) and v.lower <= value <= v.upper):
            problems.append(f"x0[{v.name!r}] = {value!r} lies outside [{v.lower}, {v.upper}]")
    if problems:
        raise ValueError("; ".join(problems))


def optimize(
    scenario,
    variables: Sequence[Variable],
    objective: Objective,
    *,
    method: str = "cma",
    x0: Mapping[str, float] | None = None,
    budget: int = 60,
    popsize: int | None = None,
    sigma0: float = 0.3,
    tol: float = 1e-6,
    seed: int = 0,
    also: Sequence[Objective] = (),
    run_seed: int | None = None,
    gradient: Mapping | None = None,
    settings: RunSettings | None = None,
    **run,
) -> xr.Dataset:
    r"""Find the variables that optimise ``objective`` (its sense: max or min).

    variables : :class:`Variable` s with bounds; x0 : start ``{name: value}`` (default: centre).
    budget : most model evaluations (approximately, for CMA-ES a whole generation more).
    popsize, sigma0 : CMA-ES population and initial step in the unit cube; seed : its RNG seed.
    tol : stopping tolerance on the objective and the unit-cube position.
    also : further objectives recorded at every evaluation; run_seed : the seed of each run.
    settings : :class:`RunSettings` (model, default "macro", options, ties, constraints, cache,
    client, scheduler, workers, processes, progress), or its fields as keywords.

    gradient : options of ``method="gradient"`` (``solver``, ``limits``, ``smoothness``, ``fv``,
    ``checkpoint``, ``resume``), which takes :class:`adrswarm.adjoint.Controls` as ``variables``
    and runs no cluster.

    Every argument is checked (:func:`check_arguments`) and the first point built before a
    cluster is started.
    """
    run = RunSettings.resolve(settings, run, "optimize", "macro")
    model, progress = run.model, run.progress
    if method == "gradient":
        from adrswarm.design.optimal_control import optimize_controls

        return optimize_controls(
            scenario, variables, objective, budget=budget, tol=tol, progress=progress, **dict(gradient or {})
        )
    if gradient:
        raise ValueError(f"gradient options apply to method='gradient' only, not {method!r}")
    variables = list(variables)
    check_arguments(
        variables,
        method=method,
        x0=x0,
        budget=budget,
        popsize=popsize,
        sigma0=sigma0,
        tol=tol,
        seed=seed,
        run_seed=run_seed,
        workers=run.workers,
    )
    template = as_template(scenario)
    problems = template.check_names([t for v in variables for t in v.targets])
    if problems:
        raise ValueError("; ".join(problems))
    x0 = dict(x0 or {})
    u0 = [0.5 if x0.get(v.name) is None else v.to_unit(x0[v.name]) for v in variables]
    objectives = (objective,) + tuple(o for o in also if o.name != objective.name)
    evaluator = run.evaluator(template, objectives, run_seed)
    start = _time.perf_counter()
    evaluator.prepare([_Study(evaluator, variables, objective, None).assignment(u0)])  # errors before any work
    with (
        run.open_client() as c,
        progress_bar(progress, budget, f"optimize ({method}, {model})", unit="run") as bar,
    ):
        study = _Study(evaluator, variables, objective, c, bar)
        if method == "cma":
            message = _run_cma(study, u0, budget, popsize, sigma0, tol, seed)
        elif method == "L-BFGS-B":
            message = _run_lbfgsb(study, u0, budget, tol)
        elif method == "bounded":
            message = _run_bounded(study, budget, tol)
        else:
            message = _run_scipy_local(study, method, u0, budget, tol)
        address = c.scheduler.address if c.scheduler is not None else "?"
    wall = _time.perf_counter() - start
    return _history_dataset(study, variables, objectives, method, message, run, wall, address, template)


def _history_dataset(study, variables, objectives, method, message, run, wall, address, template):
    outs = [o for _, o in study.history]
    data = {
        var_name(v.name): ("evaluation", np.array([o.assignment[v.name] for o in outs]), {"long_name": v.name})
        for v in variables
    }
    for obj in objectives:
        data[var_name(obj.name)] = (
            "evaluation",
            np.array([o.values.get(obj.name, math.nan) for o in outs]),
            {"long_name": obj.name, "sense": obj.sense},
        )
    data["feasible"] = ("evaluation", np.array([o.feasible for o in outs]))
    data["reason"] = ("evaluation", np.array([o.reason for o in outs], dtype=object))
    data["from_cache"] = ("evaluation", np.array([o.from_cache for o in outs]))
    data["batch"] = ("evaluation", np.array([b for b, _ in study.history]))
    for key in sorted({k for o in outs for k in o.derived}):
        data[key] = ("evaluation", np.array([o.derived.get(key, math.nan) for o in outs]))
    ds = xr.Dataset(data, coords={"evaluation": np.arange(len(outs))})
    ds.attrs.update(
        {
            "kind": "optimization",
            "method": method,
            "message": message,
            **run.attrs(),
            "template": template.describe(),
            "objective": objectives[0].name,
            "sense": objectives[0].sense,
            "objectives": json.dumps({o.name: o.sense for o in objectives}),
            "variables": json.dumps({v.name: [v.lower, v.upper] for v in variables}),
            "n_evaluations": len(outs),
            "n_cached": int(sum(o.from_cache for o in outs)),
            "scheduler": address,
            "wall_time_s": wall,
        }
    )
    try:
        ds.attrs["best"] = json.dumps(best_point(ds))
    except ValueError:
        ds.attrs["best"] = "none (no feasible evaluation)"
    return ds


def best_point(ds: xr.Dataset) -> dict:
    """The best feasible evaluation of an optimization Dataset: ``{variable: value, objective: value}``."""
    name, sense = ds.attrs["objective"], ds.attrs["sense"]
    values = ds[var_name(name)].where(ds["feasible"]).values
    if not np.isfinite(values).any():
        raise ValueError("no feasible evaluation")
    finite = np.where(np.isfinite(values), values, -np.inf if sense == "max" else np.inf)
    i = int(np.argmax(finite) if sense == "max" else np.argmin(finite))
    out = {
        ds[v].attrs["long_name"]: float(ds[v].values[i])
        for v in ds.data_vars
        if ds[v].attrs.get("long_name") in json.loads(ds.attrs["variables"])
    }
    out[name] = float(values[i])
    out["evaluation"] = i
    return out
