"""The one entry point: ``simulate(scenario, model=...)`` runs any model and returns a Result."""

from __future__ import annotations

import importlib

import xarray as xr

from adrswarm.options import MODEL_NAMES
from adrswarm.scenario import Scenario, ScenarioError

__all__ = ["simulate"]

# Each model module exposes ``run(scenario, *, seed, progress, options) -> xr.Dataset``.
_RUNNERS = {"micro": "adrswarm.micro.simulator", "macro": "adrswarm.macro.solver", "wellmixed": "adrswarm.wellmixed"}


def simulate(
    scenario: Scenario,
    model: str = "macro",
    seed: int | None = None,
    progress: bool = False,
    *,
    checkpoint=None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    **options,
) -> xr.Dataset:
    """Run ``model`` ("micro", "macro" or "wellmixed") on ``scenario``.

    ``options`` override the scenario's ``[options.<model>]`` table for this run; unknown or
    out-of-range options raise :class:`ScenarioError` before any work starts. The scenario is
    never modified. Returns the Result Dataset described in :mod:`adrswarm.result`.

    Run control (micro model only; not numerical options, so not part of the scenario):
    ``checkpoint`` a file path, ``checkpoint_every`` steps between checkpoints, ``resume`` to
    continue from the checkpoint to the same Result as an uninterrupted run.
    """
    if model not in MODEL_NAMES:
        raise ValueError(f"model must be one of {', '.join(MODEL_NAMES)}, got {model!r}")
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be an adrswarm Scenario, got {type(scenario).__name__}")
    if options:
        try:
            scenario = scenario.with_options(model, **options)
        except ScenarioError as exc:
            raise ScenarioError([p.replace("options.", "option ", 1) for p in exc.problems]) from None
    control = {}
    if checkpoint is not None or checkpoint_every is not None or resume:
        if model != "micro":
            raise ValueError(f"checkpoint, checkpoint_every and resume apply to the micro model only, not {model!r}")
        control = {"checkpoint": checkpoint, "checkpoint_every": checkpoint_every, "resume": resume}
    runner = importlib.import_module(_RUNNERS[model])
    return runner.run(scenario, seed=seed, progress=progress, options=scenario.options.for_model(model), **control)
