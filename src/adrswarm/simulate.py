"""The one entry point: ``simulate(scenario, model=...)`` checks, then runs any model.

Every model is a module with ``check(scenario, options) -> list[str]`` (every reason it cannot
run, empty when it can) and ``run(scenario, *, seed, progress, options, ...) -> Result``.
:data:`MODELS` maps each model name to a function that imports its module on first use.
"""

from __future__ import annotations

import xarray as xr

from adrswarm.scenario import Scenario, ScenarioError

__all__ = ["simulate", "MODELS", "model_module", "check"]


def _micro():
    from adrswarm.micro import run as module

    return module


def _macro():
    from adrswarm.macro import run as module

    return module


def _wellmixed():
    from adrswarm import wellmixed as module

    return module


#: model name -> loader of the module that implements it (``check`` and ``run``)
MODELS = {"micro": _micro, "macro": _macro, "wellmixed": _wellmixed}


def model_module(model: str):
    """The module of ``model`` ("micro", "macro" or "wellmixed")."""
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    return MODELS[model]()


def check(scenario: Scenario, model: str = "macro", *, allow_large: bool = False, **options) -> list[str]:
    """Every reason ``model`` cannot run ``scenario`` with ``options`` (empty: it can), including
    a memory or step estimate beyond this machine (:mod:`adrswarm.resources`) unless ``allow_large``."""
    try:
        scenario = _with_options(scenario, model, options)
    except ScenarioError as exc:
        return exc.problems
    model_options = scenario.options.for_model(model)
    found = [] if allow_large else _resource_problems(scenario, model, model_options, steps=False)
    if found:
        return found
    found = model_module(model).check(scenario, model_options)
    if not found and not allow_large:
        found = _resource_problems(scenario, model, model_options, steps=True)
    return found


def _resource_problems(scenario: Scenario, model: str, model_options, *, steps: bool) -> list[str]:
    from adrswarm import resources

    return resources.problems(resources.estimate(scenario, model, model_options, steps=steps))


def _refuse_large(scenario: Scenario, model: str, model_options, *, steps: bool) -> None:
    found = _resource_problems(scenario, model, model_options, steps=steps)
    if found:
        from adrswarm.resources import ResourceError

        raise ResourceError(found)


def _with_options(scenario: Scenario, model: str, options: dict) -> Scenario:
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be an adrswarm Scenario, got {type(scenario).__name__}")
    if not options:
        return scenario
    try:
        changed = scenario.with_options(model, **options)
    except ScenarioError as exc:
        raise ScenarioError([p.replace("options.", "option ", 1) for p in exc.problems]) from None
    if model == "macro" and "particle_sets" in options and changed.options.macro.method == "fv":
        # asked for in this very call, so not a setting the scenario keeps for its SPH runs
        raise ScenarioError(
            [
                'option particle_sets applies to the SPH methods (method = "sph" or "paper"); the finite-volume '
                'method (method = "fv", the default) does not read it: add method="sph" or drop particle_sets'
            ]
        )
    return changed


def simulate(
    scenario: Scenario,
    model: str = "macro",
    seed: int | None = None,
    progress: bool = False,
    *,
    checkpoint=None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    allow_large: bool = False,
    initial=None,
    keep_stationary: bool = False,
    **options,
) -> xr.Dataset:
    """Run ``model`` ("micro", "macro" or "wellmixed") on ``scenario``.

    ``options`` override the scenario's ``[options.<model>]`` table for this run. The model's
    ``check`` runs first: every problem (unknown or out-of-range options, a configuration the
    model cannot run) is raised together as one :class:`ScenarioError` before any work starts.
    The scenario is never modified. Returns the Result Dataset described in :mod:`adrswarm.result`.

    Run control (micro model only; not numerical options, so not part of the scenario):
    ``checkpoint`` a file path, ``checkpoint_every`` steps between checkpoints, ``resume`` to
    continue from the checkpoint to the same Result as an uninterrupted run.

    ``initial``: a :class:`adrswarm.flight_state.FlightState` (or a previous Result, read
    by ``FlightState.from_result``) to start from: the scenario's stationary species start where
    that flight left them (every flower keeps its own state in the micro model when the state
    holds elements), the robots start afresh (docs/campaigns.md). ``keep_stationary`` (micro
    model): add the final stationary elements to the Result, so a later flight can start from them.

    ``allow_large``: run even when the estimated memory exceeds this machine's or the steps
    exceed :data:`adrswarm.resources.MAX_STEPS` (refused by default, with the estimate, as a
    :class:`adrswarm.resources.ResourceError`, a ScenarioError). Memory is estimated before the
    model's ``check`` (which may read the initial fields), steps after it.
    """
    module = model_module(model)
    control = {}
    if initial is not None:
        from adrswarm.flight_state import FlightState

        state = initial if isinstance(initial, FlightState) else FlightState.from_result(initial)
        scenario = state.start(scenario)
        if model == "micro" and state.elements is not None:
            control["stationary"] = state.elements
    if keep_stationary:
        if model != "micro":
            raise ValueError(f"keep_stationary applies to the micro model only (the fields are the state of {model!r})")
        control["keep_stationary"] = True
    scenario = _with_options(scenario, model, options)
    if checkpoint is not None or checkpoint_every is not None or resume:
        if model != "micro":
            raise ValueError(f"checkpoint, checkpoint_every and resume apply to the micro model only, not {model!r}")
        control.update(checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume)
    model_options = scenario.options.for_model(model)
    if not allow_large:
        _refuse_large(scenario, model, model_options, steps=False)
    problems = module.check(scenario, model_options)
    if problems:
        raise ScenarioError(problems)
    if not allow_large:
        _refuse_large(scenario, model, model_options, steps=True)
    return module.run(scenario, seed=seed, progress=progress, options=model_options, **control)
