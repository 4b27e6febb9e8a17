"""The micro step's probability limit (docs/model.md 2.4): the message refusing a reaction whose
probability for one candidate partner in one step exceeds 1 (stationary partners in
:mod:`adrswarm.micro.plan`, robot partners in :mod:`adrswarm.micro.interactions`)."""

from __future__ import annotations

from adrswarm.numerics import min_sensing_radius

__all__ = ["coarse_step_problem"]


def coarse_step_problem(scenario, r: int, coef: float, shortcut: bool, lead: str = "one reactant at distance 0 "
                        "gives", width: str = "sigma", variable: bool = False) -> str:
    """The message refusing reaction r, whose probability factor for one candidate is coef > 1
    (``variable``: k is an expression, and coef is at its largest k)."""
    eq = scenario.reactions[r].reaction.equation
    eq += f", at its largest k = {scenario.network.k[r]:.6g}" if variable else ""
    if shortcut:
        return (f"reactions[{r}] ({eq!r}): {lead} P = k m dt / (2 pi {width}^2)^(d/2) = {coef:.3g} > 1; the "
                "step is too coarse: reduce time.dt")
    need = min_sensing_radius(scenario.network.k[r], scenario.mass, scenario.time.dt, scenario.dim)
    return (f"reactions[{r}] ({eq!r}): c_d dt = k m dt / V_e = {coef:.3g} > 1, so the policy is not realizable; "
            f"use r_e >= {need:.3g} or reduce time.dt")
