"""The micro step's probability limit (docs/model.md 2.4), for stationary partners
(:mod:`adrswarm.micro.plan`) and robot partners (:mod:`adrswarm.micro.interactions`) alike: the
reactions by actor and partner species as the kernels' CSR, the most one partner can add to a
step probability, and the messages refusing a reaction whose probability for one partner in
one step exceeds 1 or whose search radius is 0."""

from __future__ import annotations

import numpy as np

from adrswarm.numerics import min_sensing_radius

__all__ = ["species_csr", "largest_per_partner", "coarse_step_problem", "zero_radius_problem"]


def species_csr(by_species: dict, n_s: int) -> tuple[np.ndarray, np.ndarray]:
    """``by_species`` {(actor, partner) species: [reactions]} as ``(start int64 [n_s^2 + 1], reac
    int64)``: the reactions of species index ``ab = actor * n_s + partner`` are
    ``reac[start[ab]:start[ab + 1]]``."""
    start = np.zeros(n_s * n_s + 1, dtype=np.int64)
    reac: list[int] = []
    for ab in range(n_s * n_s):
        reac.extend(by_species.get((ab // n_s, ab % n_s), []))
        start[ab + 1] = len(reac)
    return start, np.array(reac, dtype=np.int64)


def largest_per_partner(by_species: dict, coef: np.ndarray, n_s: int) -> np.ndarray:
    """float64 [n_s]: the most one partner can add to an actor species' step probability (the
    sum of coef [n_r] over the reactions of one partner species, at its largest)."""
    top = np.zeros(n_s)
    for (a, _b), rs in by_species.items():
        top[a] = max(top[a], float(sum(coef[r] for r in rs)))
    return top


def coarse_step_problem(
    scenario,
    r: int,
    coef: float,
    shortcut: bool,
    lead: str = "one reactant at distance 0 gives",
    width: str = "sigma",
    variable: bool = False,
) -> str:
    """The message refusing reaction r, whose probability factor for one candidate is coef > 1
    (``variable``: k is an expression, and coef is at its largest k)."""
    eq = scenario.reactions[r].reaction.equation
    eq += f", at its largest k = {scenario.network.k[r]:.6g}" if variable else ""
    if shortcut:
        return (
            f"reactions[{r}] ({eq!r}): {lead} P = k m dt / (2 pi {width}^2)^(d/2) = {coef:.3g} > 1; the "
            "step is too coarse: reduce time.dt"
        )
    need = min_sensing_radius(scenario.network.k[r], scenario.mass, scenario.time.dt, scenario.dim)
    return (
        f"reactions[{r}] ({eq!r}): c_d dt = k m dt / V_e = {coef:.3g} > 1, so the policy is not realizable; "
        f"use r_e >= {need:.3g} or reduce time.dt"
    )


def zero_radius_problem(scenario, r: int, actor: str, shortcut: bool) -> str:
    """The message refusing reaction r, whose actor species has D = 0 and so no search radius
    (:func:`adrswarm.encounter.encounter_rule`)."""
    eq = scenario.reactions[r].reaction.equation
    if shortcut:
        return (
            f"reactions[{r}] ({eq!r}): species {actor!r} (and its partner) have D = 0, so the shortcut's "
            "radius r_sim * sigma is 0: give a motion D > 0, or use encounter='policy' with r_e > 0"
        )
    return (
        f"reactions[{r}] ({eq!r}): species {actor!r} has D = 0, so the default sensing radius r_e = sigma "
        "is 0: set the option r_e > 0 [length]"
    )
