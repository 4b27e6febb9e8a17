"""The finite-volume method's plan: scheme, cell size and step, chosen and checked before work."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from adrswarm import probe
from adrswarm.environment.checks import has_environment
from adrswarm.numerics import TABLEAUX, loss_rates
from adrswarm.scenario import ScenarioError
from adrswarm.scenario.rules import fv_option_problems

__all__ = ["Plan", "plan", "check", "uniform_velocity"]


@dataclass(frozen=True)
class Plan:
    """What the solver will do: scheme, grid and step, decided before any work starts."""

    scheme: str  # "comoving" (one moving grid per motion) or "flux" (one fixed grid)
    reason: str
    cell_size: tuple[float, ...]  # [length] per axis
    dt_max: float  # [time], the step (comoving) or its upper bound (flux)
    velocity: tuple[float, ...] | None  # the one uniform velocity every mobile species shares, if any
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
    fv = options.fv
    problems = fv_option_problems(scenario, fv)  # the options against the boundaries and walls
    if problems:
        return None, problems
    h = tuple(float(s) / fv.refine for s in scenario.grid.spacing)
    v = uniform_velocity(scenario)
    scheme = fv.advection
    walls = has_environment(scenario)
    varying = bool(scenario.varying_diffusion)
    if walls and scheme == "auto":
        scheme, reason = "flux", "obstacles: fluxes on a fixed grid whose cells inside obstacles are closed"
    elif varying and scheme == "auto":
        scheme, reason = "flux", "a D that varies: the Ito fluxes of D x on a fixed grid"
    elif scheme == "auto":
        scheme = "comoving"
        reason = (
            "every mobile species shares one uniform, constant velocity"
            if v is not None
            else "co-moving grids (one per motion) with the residual velocity remapped"
        )
    else:
        reason = "requested"
    courant = fv.courant if fv.courant is not None else (2.0 if scheme == "comoving" else 0.4)
    fields = [scenario.motion_of(s).field for s in scenario.mobile_species]
    limits = []
    split = False
    if scheme == "comoving":
        # A frame moves at most ``courant`` cells per step (2: whole cells for a constant
        # velocity, so reactions pair cells one to one); the residual velocity left to the
        # remap, at most RESIDUAL_COURANT cells.
        frame_speed, residual = _frame_and_residual_speeds(scenario, fields)
        limits += [courant * h[a] / frame_speed[a] for a in range(scenario.dim) if frame_speed[a] > 0]
        limits += [RESIDUAL_COURANT * h[a] / residual[a] for a in range(scenario.dim) if residual[a] > 0]
    else:
        speeds = probe.max_speed_per_axis(scenario, fields)
        limits += [courant * h[a] / speeds[a] for a in range(scenario.dim) if speeds[a] > 0]
        D = float(np.max(scenario.diffusion(), initial=0.0))
        # Diffusion and advection together: the most negative eigenvalue of the semi-discrete
        # operator is about -(4 D sum 1/h_a^2 + 2 sum |v_a| / h_a) (central diffusion, upwinded
        # advection), and it must lie within the integrator's real stability interval (with a
        # 0.9 safety). Bounding the two terms apart let Heun's steps diverge.
        # With diffusion split off (solved exactly, any step is stable) only advection bounds it.
        diffusive = 4.0 * D * sum(1.0 / ha**2 for ha in h)
        advective = 2.0 * sum(speeds[a] / h[a] for a in range(scenario.dim))
        wanted = fv.diffusion == "split" or (fv.diffusion == "auto" and diffusive > advective)
        split = not walls and not varying and wanted
        rate = advective + (0.0 if split else diffusive)
        if rate > 0:
            limits.append(0.9 * TABLEAUX[fv.reaction_integrator].beta / rate)
    dt_max = min(limits) if limits else scenario.time.dt
    if fv.dt is not None:
        dt_max = min(dt_max, fv.dt) if scheme == "flux" else fv.dt
    problems += _reaction_step_problems(scenario, dt_max, fv.reaction_integrator)
    if problems:
        return None, problems
    return Plan(scheme, reason, h, float(dt_max), v if scheme == "comoving" else None, split), []


#: Cells the residual velocity may carry a robot in one co-moving step.
RESIDUAL_COURANT = 1.0


def _frame_and_residual_speeds(scenario, fields) -> tuple[np.ndarray, np.ndarray]:
    """Per axis: the largest frame speed and the largest residual speed over every motion
    [length/time], sampled over the domain and the run (exact for uniform fields).

    A frame moves only along axes without a reflecting side. A uniform field's frame carries it
    whole; a varying field's frame moves with a velocity the field takes somewhere, so the
    residual is at most the field's spread of values there; on a fixed axis it is the field.
    """
    d = scenario.dim
    moving = np.array([lo != "reflecting" for lo, _ in scenario.domain.boundaries()])
    frame, residual = np.zeros(d), np.zeros(d)
    pts = probe.points(scenario)
    for field in fields:
        uniform = field.is_uniform_in_space
        lo, hi = _extremes(field, pts[:1] if uniform else pts, probe.times(scenario, field))
        top = np.maximum(np.abs(lo), np.abs(hi))
        frame = np.maximum(frame, np.where(moving, top, 0.0))
        spread = np.zeros(d) if uniform else hi - lo
        residual = np.maximum(residual, np.where(moving, spread, top))
    return frame, residual


def _extremes(field, pts, times) -> tuple[np.ndarray, np.ndarray]:
    """Per axis the smallest and largest value of ``field`` over points ``pts`` [n, d] and
    ``times`` [n_t]: float64 [d] each. Kept on the field (frozen) for these points and times,
    since a run plans twice and estimates its resources once with the same probe."""
    key = hashlib.sha256(pts.tobytes() + b"|" + np.asarray(times, dtype=np.float64).tobytes()).hexdigest()
    cache = field.__dict__.setdefault("_fv_extremes", {})
    if key not in cache:
        d = pts.shape[1]
        lo, hi = np.full(d, np.inf), np.full(d, -np.inf)
        for t in times:
            values = np.ascontiguousarray(field(pts, t).T)  # [d, n]: each axis' reduction contiguous
            lo, hi = np.minimum(lo, values.min(axis=1)), np.maximum(hi, values.max(axis=1))
        cache[key] = (lo, hi)
    lo, hi = cache[key]
    return lo.copy(), hi.copy()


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
