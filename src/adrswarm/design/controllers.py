"""The controllers of a campaign (docs/campaigns.md), which pick each flight's decision values:
:class:`FixedPolicy` (the same every flight) and :class:`RecedingHorizon` (optimised on the
planning model from the state the last flight left)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from adrswarm.design.campaign_ties import CarryOver
from adrswarm.design.objectives import Objective
from adrswarm.design.settings import RunSettings
from adrswarm.design.variables import ScenarioTemplate, Variable
from adrswarm.flight_state import FlightState

__all__ = ["FixedPolicy", "RecedingHorizon"]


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
        common = {
            "settings": RunSettings(model=self.model, options=self.options, ties=all_ties, cache=False, workers=1)
        }
        if self.method == "grid":
            axes = {v.targets[0]: list(np.linspace(v.lower, v.upper, self.budget)) for v in self.variables}
            study = sweep(start, axes, [self.objective], **common)
            found = best(study, self.objective.name)
            values = {v.name: found[v.targets[0]] for v in self.variables}
            runs = int(np.prod([len(a) for a in axes.values()]))
        else:
            study = optimize(
                start,
                self.variables,
                self.objective,
                method=self.method,
                budget=self.budget,
                x0=self.x0,
                seed=self.seed,
                **common,
            )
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
        return (
            f"receding horizon: {self.method} ({self.budget} {self.model} runs) over {names} for {self.objective.name}"
        )
