r"""The objectives the design page shows for a scenario, read from a Result at a time.

A scenario with the pollination species gets Fig. 6's three numbers
(:mod:`adrswarm.design.objectives`): the pollinated fraction ``eta_poll``, the waste
``eta_waste`` and their ratio. Any other scenario gets the mass of each stationary species (what
the swarm works on: items picked up, delivered), or of every species when none is stationary.
"""

from __future__ import annotations

from collections.abc import Callable

import xarray as xr

from adrswarm.design import objectives as obj
from adrswarm.metrics import POLLINATED, UNPOLLINATED, WASTE
from adrswarm.scenario import Scenario

__all__ = ["objective_makers", "objectives_at", "values_at"]

_POLLINATION_SPECIES = set(POLLINATED + UNPOLLINATED + WASTE)


def objective_makers(scenario: Scenario) -> list[Callable[[float | None], obj.Objective]]:
    """Functions ``t -> Objective`` of the objectives shown for ``scenario``."""
    if _POLLINATION_SPECIES <= set(scenario.species_names):
        return [obj.eta_poll, obj.eta_waste, obj.ratio]
    mobile = set(scenario.mobile_species)
    names = [s for s in scenario.species_names if s not in mobile] or list(scenario.species_names)
    return [lambda t, s=s: obj.mass_of(s, t) for s in names]


def objectives_at(scenario: Scenario, t: float | None = None) -> list[obj.Objective]:
    """The page's objectives of ``scenario`` read at output time ``t`` [time] (None: the last)."""
    return [make(t) for make in objective_makers(scenario)]


def values_at(result: xr.Dataset, scenario: Scenario, t: float | None = None) -> dict[str, float]:
    """``{objective name without @t: value}`` of ``result`` at output time ``t`` (None: the last)."""
    return {o.name.split("@")[0]: o(result) for o in objectives_at(scenario, t)}
