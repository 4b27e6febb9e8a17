r"""Top-down design: objectives, decision variables, sweeps, optimizers and Monte Carlo ensembles.

Every study evaluates a model (any of ``simulate``'s, by name) through ``dask.distributed`` and
caches each run on disk by scenario hash, model, options and seed; see
``docs/top-down-design.md``.

    >>> from adrswarm import design
    >>> ds = design.sweep("pollination", {"k": range(1, 16)}, [design.objectives.ratio(6.2)])
"""

from adrswarm.design import objectives
from adrswarm.design.cache import ResultCache, cache_key, default_cache_dir
from adrswarm.design.campaign import campaign
from adrswarm.design.ensemble import confidence_interval, ensemble
from adrswarm.design.objectives import Objective, parse_objective
from adrswarm.design.optimize import best_point, optimize
from adrswarm.design.settings import RunSettings
from adrswarm.design.sweep import best, sweep
from adrswarm.design.variables import FlightSpeedTie, InfeasibleDesign, ScenarioTemplate, Variable

__all__ = [
    "objectives",
    "Objective",
    "parse_objective",
    "RunSettings",
    "Variable",
    "ScenarioTemplate",
    "FlightSpeedTie",
    "InfeasibleDesign",
    "sweep",
    "best",
    "optimize",
    "best_point",
    "ensemble",
    "confidence_interval",
    "campaign",
    "ResultCache",
    "cache_key",
    "default_cache_dir",
]
