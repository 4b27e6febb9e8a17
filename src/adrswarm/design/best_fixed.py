"""The fixed policy a feedback campaign is compared with: :func:`best_fixed_policy` flies each
candidate as a whole campaign on the planning model and keeps the best."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import xarray as xr

from adrswarm.design.campaign import campaign, flights_to_target
from adrswarm.design.controllers import FixedPolicy
from adrswarm.design.objectives import Objective
from adrswarm.design.settings import RunSettings

__all__ = ["best_fixed_policy"]


def best_fixed_policy(
    plan,
    candidates: Sequence[Mapping[str, float]],
    *,
    flights: int,
    progress_objective: Objective,
    waste_objective: Objective | None = None,
    target: float | None = None,
    lost_fraction: float = 0.0,
    settings: RunSettings | None = None,
    **run,
) -> tuple[dict, list[xr.Dataset]]:
    """The best of ``candidates`` (fixed assignments) flown as whole campaigns on the model of
    ``settings`` (:class:`~adrswarm.design.settings.RunSettings` or its fields as keywords;
    default "macro"): fewest flights to ``target``, then the best final progress, then the least
    total waste. Returns ``(assignment, summaries)``, one summary per candidate."""
    run = RunSettings.resolve(settings, run, "best_fixed_policy", "macro").in_process("best_fixed_policy")
    if not candidates:
        raise ValueError("give at least one candidate fixed policy")
    summaries, keys = [], []
    sign = 1.0 if progress_objective.sense == "max" else -1.0
    for candidate in candidates:
        ds = campaign(
            plan,
            FixedPolicy(dict(candidate)),
            flights=flights,
            progress_objective=progress_objective,
            waste_objective=waste_objective,
            target=None,
            lost_fraction=lost_fraction,
            settings=run,
        )
        values = ds["progress"].values
        reached = flights_to_target(values, target, progress_objective.sense) if target is not None else None
        waste = float(ds["total_waste"].values[(reached or len(values)) - 1]) if waste_objective else 0.0
        keys.append((reached if reached is not None else math.inf, -sign * float(values[-1]), waste))
        summaries.append(ds)
    best = min(range(len(candidates)), key=lambda j: keys[j])
    return dict(candidates[best]), summaries
