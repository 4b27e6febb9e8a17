"""The finite-volume method's plan: scheme, cell size and step, chosen and checked before work."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrswarm.numerics import TABLEAUX, loss_rates, max_speed_per_axis
from adrswarm.scenario import ScenarioError

__all__ = ["Plan", "plan", "check", "uniform_velocity"]


@dataclass(frozen=True)
class Plan:
    """What the solver will do: scheme, grid and step, decided before any work starts."""

    scheme: str  # "comoving" or "flux"
    reason: str
    cell_size: tuple[float, ...]  # [length] per axis
    dt_max: float  # [time], the step (comoving) or its upper bound (flux)
    velocity: tuple[float, ...] | None  # the shared uniform velocity (comoving)
    split_diffusion: bool = False  # flux scheme: diffusion by exact Strang half steps


def uniform_velocity(scenario):
    """The one constant velocity shared by every mobile species, or None."""
    vectors = []
    for name in scenario.mobile_species:
        field = scenario.motion_of(name).field
        if not field.is_uniform or field.is_time_dependent:
            return None
        vectors.append(tuple(field.vector))
    if not vectors:
        return (0.0,) * scenario.dim
    return vectors[0] if all(v == vectors[0] for v in vectors) else None


def plan(scenario, options) -> Plan:
    """Choose and check the scheme, cell size and step for ``scenario`` (``options``: MacroOptions).

    Raises :class:`ScenarioError` listing every reason the requested configuration cannot run.
    """
    chosen, problems = _plan(scenario, options)
    if problems:
        raise ScenarioError(problems)
    return chosen


def check(scenario, options) -> list[str]:
    """Every reason the finite-volume method cannot run ``scenario`` with ``options`` (empty: it can)."""
    return _plan(scenario, options)[1]


def _plan(scenario, options) -> tuple[Plan | None, list[str]]:
    problems: list[str] = []
    fv = options.fv
    h = tuple(float(s) / fv.refine for s in scenario.grid.spacing)
    v = uniform_velocity(scenario)
    bounds = scenario.domain.boundaries()
    comoving_ok, reason = v is not None, "every mobile species shares one uniform, constant velocity"
    if v is None:
        reason = "the mobile species do not share one uniform, constant velocity"
    else:
        for a, (lo, hi) in enumerate(bounds):
            if lo != hi:
                comoving_ok, reason = False, f"axis {a} has different boundary kinds on its two sides"
            elif lo == "reflecting" and v[a] != 0.0:
                comoving_ok, reason = False, f"a reflecting wall lies across the flow on axis {a}"
    net = scenario.network
    for r in range(net.n_reactions):
        reactants = [q for q in net.reactants[r] if q >= 0]
        products = [q for q in net.products[r] if q >= 0]
        if not any(net.mobile[q] for q in reactants) and any(net.mobile[q] for q in products):
            # the robot grid covers only where robots are; such a source may lie anywhere
            comoving_ok = False
            reason = f"reaction {r} makes a mobile species from stationary ones"
    scheme = fv.advection
    if scheme == "auto":
        scheme = "comoving" if comoving_ok else "flux"
    elif scheme == "comoving" and not comoving_ok:
        problems.append(f"options.macro.fv.advection = 'comoving' is not possible: {reason}; use 'flux' or 'auto'")
        return None, problems
    if scheme == "flux":
        if any(lo != hi for lo, hi in bounds):
            problems.append("domain.boundary: the flux scheme needs the same boundary kind on both sides of each axis")
        reason = reason if fv.advection == "auto" else "requested"

    courant = fv.courant if fv.courant is not None else (2.0 if scheme == "comoving" else 0.4)
    if scheme == "comoving":
        speeds = np.abs(np.asarray(v, dtype=np.float64))
    else:
        speeds = max_speed_per_axis(scenario, [scenario.motion_of(s).field for s in scenario.mobile_species])
    limits = [h[a] / speeds[a] for a in range(scenario.dim) if speeds[a] > 0]
    split = False
    if scheme == "flux":
        if courant > 1.0:
            problems.append(f"options.macro.fv.courant must be <= 1 for the flux scheme, got {courant:g}")
            return None, problems
        D = float(np.max(scenario.diffusion(), initial=0.0))
        # Diffusion and advection together: the most negative eigenvalue of the semi-discrete
        # operator is about -(4 D sum 1/h_a^2 + 2 sum |v_a| / h_a) (central diffusion, upwinded
        # advection), and it must lie within the integrator's real stability interval (with a
        # 0.9 safety). Bounding the two terms apart let Heun's steps diverge.
        # With diffusion split off (solved exactly, any step is stable) only advection bounds it.
        diffusive = 4.0 * D * sum(1.0 / ha**2 for ha in h)
        advective = 2.0 * sum(speeds[a] / h[a] for a in range(scenario.dim))
        split = fv.diffusion == "split" or (fv.diffusion == "auto" and diffusive > advective)
        rate = advective + (0.0 if split else diffusive)
        if rate > 0:
            limits.append(0.9 * TABLEAUX[fv.reaction_integrator].beta / rate / courant)
    dt_max = courant * min(limits) if limits else scenario.time.dt
    if fv.dt is not None:
        dt_max = min(dt_max, fv.dt) if scheme == "flux" else fv.dt
    problems += _reaction_step_problems(scenario, dt_max, fv.reaction_integrator)
    if problems:
        return None, problems
    return Plan(scheme, reason, h, float(dt_max), v if scheme == "comoving" else None, split), []


def _reaction_step_problems(scenario, dt: float, integrator: str) -> list[str]:
    """Steps past the explicit reaction update's stability bound at the initial concentrations.

    ``lambda`` is the largest loss rate of :func:`adrswarm.numerics.loss_rates`; the step is
    refused when ``lambda dt`` leaves the integrator's real stability interval ``beta`` (2 for
    Heun, 2.785 for classical RK4), where a decaying species also stays positive.
    """
    x0 = scenario.initial_concentration()
    top = x0.reshape(len(x0), -1).max(axis=1)
    worst = float(loss_rates(scenario.network, top).max(initial=0.0)) * dt
    beta = TABLEAUX[integrator].beta
    if worst > beta:
        return [
            f"options.macro.fv: the finite-volume step {dt:.4g} is too long for the reaction rates "
            f"(lambda dt = {worst:.3g} > {beta} for {integrator}); set options.macro.fv.dt or courant smaller"
        ]
    return []
