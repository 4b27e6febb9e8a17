r"""Reactions between two robots in the micro model (docs/model.md 2.6): ``S + C -> C + C``.

The robot of the reaction's first reactant species is the *actor*, the other the *partner*. Every
ordered pair (actor i, partner j != i) within the search radius adds ``k m dt / V_e`` (policy) or
``k m dt (2 pi s^2)^(-d/2) exp(-r^2 / (2 s^2))`` with ``s^2 = sigma_i^2 + sigma_j^2`` (shortcut, the
Gaussian of the two robots' relative step) to the actor's step probability. For ``A + A`` both
orders of a pair count, so the event rate per unit volume is ``k x_A^2``: the macro model's
``k x_A x_B`` with ``B = A`` (network.py), whose stoichiometry removes two A per event.

The kernels are phases 2b and 3a of the one micro step (:mod:`adrswarm.micro.compiled`, its
module docstring): after every robot moved, the cell list of the robots of partner species is
rebuilt from their new positions, each actor adds its pair probabilities from the top of the
unit interval with its one uniform ``u`` (bottom: unimolecular and stationary reactions; the
two are disjoint while the total is <= 1, so one draw chooses at most one reaction; an actor's
bottom total is kept from phase 2, so a total above 1 raises the probability error on the step
it happens, wherever the draw lands), and pairs are resolved in increasing
actor index (:data:`PAIR_RULE`) before the stationary choices left.

Every phase reads only the state the previous one left, so results do not depend on threads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrswarm.encounter import encounter_rule
from adrswarm.micro.compiled import Candidates, PairCells
from adrswarm.micro.limits import coarse_step_problem, largest_per_partner, species_csr, zero_radius_problem

__all__ = ["PairPlan", "PAIR_RULE", "plan_pairs", "pair_arguments"]

PAIR_RULE = (
    "robot pairs are applied first, in increasing actor index; a pair fires only if neither robot has "
    "already reacted in this step, and a robot taken as a partner drops its own choice"
)
# The robot cell list has at most max(MIN_CELLS, CELLS_PER_ROBOT n) cells: it is zeroed and
# scattered into every step, and fewer, fuller cells cost less than one robot per cell (measured:
# 12 % less per robot-step at 1e6 robots with 0.5 than with 2) while the actors' bound test
# still skips most of them.
MIN_CELLS = 1024
CELLS_PER_ROBOT = 0.5


@dataclass(frozen=True)
class PairPlan:
    """The robot-robot reactions of a plan: the kernel ``arrays`` (by actor and partner species;
    ``g`` 0: the policy's step function), ``listed`` bool [n_s] the partner species (kept in
    the robots' cell list), the largest search radius ``max_radius`` [length] and the policy's
    sensing radii ``r_e`` [length]."""

    arrays: Candidates
    listed: np.ndarray
    max_radius: float
    r_e: tuple[float, ...]


def plan_pairs(scenario, options, pairs: dict, sigma: np.ndarray):
    """Compile the robot-robot reactions ``pairs`` {(actor, partner) species: [reactions]}:
    ``(PairPlan or None, problems)``; sigma float64 [n_s] is each species' step sqrt(2 D dt)."""
    if not pairs:
        return None, []
    net, d = scenario.network, scenario.dim
    names, n_s = net.species, net.n_species
    dt, m = scenario.time.dt, scenario.mass
    shortcut = options.encounter == "shortcut"
    problems: list[str] = []
    coef = np.zeros(net.n_reactions)
    r2 = np.zeros(n_s * n_s)
    g = np.zeros(n_s * n_s)
    actor_radius = np.zeros(n_s)
    listed = np.zeros(n_s, dtype=np.bool_)
    r_e_used = []
    for (a, b), rs in sorted(pairs.items()):
        rule = encounter_rule(shortcut, d, float(sigma[a]), float(sigma[b]), r_e=options.r_e, r_sim=options.r_sim)
        if rule.radius <= 0:
            problems.append(zero_radius_problem(scenario, rs[0], names[a], shortcut))
            continue
        if not shortcut:
            r_e_used.append(rule.radius)
        ab = a * n_s + b
        r2[ab] = rule.radius * rule.radius
        g[ab] = rule.g
        actor_radius[a] = max(actor_radius[a], rule.radius)
        listed[b] = True
        for r in rs:
            coef[r] = rule.probability(net.k[r], m, dt)
            if coef[r] > 1.0:
                problems.append(
                    coarse_step_problem(scenario, r, coef[r], shortcut, "two robots at distance 0 give", "s")
                )
    if problems:
        return None, problems
    start, reac = species_csr(pairs, n_s)
    coef_max = largest_per_partner(pairs, coef, n_s)
    arrays = Candidates(start=start, reac=reac, coef=coef[reac], r2=r2, g=g, radius=actor_radius, coef_max=coef_max)
    plan = PairPlan(
        arrays=arrays, listed=listed, max_radius=float(actor_radius.max()), r_e=tuple(sorted(set(r_e_used)))
    )
    return plan, []


def pair_arguments(pairs: PairPlan, plan, n_robots: int) -> tuple[Candidates, PairCells]:
    """Kernel tuples and scratch of a run with robot pairs (built once per run)."""
    d = plan.dim
    extent = plan.box.upper - plan.box.lower
    max_cells = max(MIN_CELLS, CELLS_PER_ROBOT * n_robots)
    # 1e-6 wider than the radius, as in state.build_cells: a neighbour within the radius stays in
    # the 3^d cells around the actor's whatever the rounding of the cell index.
    size = max(pairs.max_radius * (1.0 + 1e-6), (float(np.prod(extent)) / max_cells) ** (1.0 / d))
    shape = np.maximum(1, np.ceil(extent / size).astype(np.int64))
    cells = PairCells(
        lower=np.ascontiguousarray(plan.box.lower, dtype=np.float64),
        inv_size=1.0 / size,
        shape=shape,
        starts=np.zeros(int(np.prod(shape)) + 1, dtype=np.int64),
        order=np.zeros(n_robots, dtype=np.int32),
        listed=pairs.listed,
        pair_choice=np.full(n_robots, -1, dtype=np.int32),
        partner=np.full(n_robots, -1, dtype=np.int32),
        busy=np.zeros(n_robots, dtype=np.uint8),
        actor=pairs.arrays.radius > 0.0,
        bottom=np.zeros(n_robots),
    )
    return pairs.arrays, cells
