r"""The Scenario: everything a user states about a swarm, as inert, validated, serialisable data.

A scenario is read from TOML (:func:`load_scenario`), built in Python (``Scenario(...)`` or
:meth:`Scenario.from_dict`) or taken from :mod:`adrswarm.scenarios`; it is checked completely
before any model runs, and every problem is reported at once with its location, e.g.
``reactions[3].k must be >= 0, got -1.0``. Running a model never changes a scenario.

Units are the scenario's own (``units.length``, ``units.time``): concentrations are mass per
``length^d``, with the element mass ``m`` of docs/model.md 5.4.

The package's files say which part is which: :mod:`~adrswarm.scenario.parts` (the data model:
domain, regions, motions, species, reactions, ...), :mod:`~adrswarm.scenario.core` (the
:class:`Scenario`, its construction and derived views), :mod:`~adrswarm.scenario.rules` (the
cross-field rules), :mod:`~adrswarm.scenario.messages` (the wording of problems) and
:mod:`~adrswarm.scenario.toml` (files).
"""

from __future__ import annotations

from adrswarm.scenario.core import Scenario, load_scenario
from adrswarm.scenario.messages import ScenarioError, format_validation_error
from adrswarm.scenario.parts import (
    MAX_OUTPUT_CELLS,
    MAX_OUTPUT_TIMES,
    MAX_STEPS,
    BoundaryKind,
    Disc,
    Domain,
    InitialCondition,
    Motion,
    OutputSpec,
    Population,
    ReactionSpec,
    Rectangle,
    Region,
    SpeciesSpec,
    TimeSpec,
    Units,
)
from adrswarm.tables import TableSpec

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "Domain",
    "Rectangle",
    "Disc",
    "Motion",
    "SpeciesSpec",
    "ReactionSpec",
    "InitialCondition",
    "Population",
    "TimeSpec",
    "OutputSpec",
    "Units",
    "TableSpec",
    "Region",
    "BoundaryKind",
    "format_validation_error",
    "MAX_OUTPUT_TIMES",
    "MAX_OUTPUT_CELLS",
    "MAX_STEPS",
]
