r"""Driver of the SPH method of the macro model: ``check`` then ``run`` solve eq. (7) by SPH.

``options.method``: ``"paper"`` is the paper's scheme (docs/model.md 5.5: cubic spline, lattices
of spacing ``dr = h / h0``, explicit Euler at the scenario's dt); ``"sph"`` is the same
discretisation with the chosen ``integrator`` and ``dt``.

Boundaries. ``open``: the particles are a Lagrangian discretisation of the problem on the
whole space: a set's particles follow their field wherever it takes them and keep their mass
(the paper's scheme is kept as it is); the domain fixes the output grid (and the default
lattices). ``mass`` counts the particles inside the domain and ``left`` those past an open side,
the meaning every model gives them (docs/model.md 10).
``periodic`` (both sides of an axis): every set's lattice tiles the period on that axis
(``[lower, upper - dr]``, so ``upper - lower`` must be a whole number of ``dr``), positions are
taken modulo the period, and neighbours, cross-set sums and outputs see the periodic images;
fields that depend on position (re-meshed sets) are refused there. ``reflecting`` is not
implemented for SPH (it needs mirror particles): a scenario with it raises
:class:`ScenarioError`.

Output: at each output time, each species is sampled at the output cell centres from its set by
SPH interpolation (13), except at cells whose centre carries a particle of the set, which take
that particle's value (the paper's ``x_macro`` at the F particles on the cell centres).
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from adrswarm.environment.checks import has_environment
from adrswarm.macro.sph.particles import ParticleSet
from adrswarm.macro.sph.smoothing import CubicSpline
from adrswarm.macro.sph.system import SPHSystem
from adrswarm.numerics import steps_to_cover
from adrswarm.options.macro import STATIONARY, MacroOptions
from adrswarm.progress import progress_bar
from adrswarm.result import left_variable, make_result
from adrswarm.scenario import ScenarioError
from adrswarm.scenario.rules import particle_set_problems, varying_diffusion_problems

__all__ = ["check", "run", "build_system", "particle_regions"]


def _velocity_key(motion) -> tuple:
    return tuple(c.text if not c.is_constant else repr(float(c.constant)) for c in motion.field.components)


def _groups(scenario) -> list[tuple[str, list[int], object, set[str]]]:
    """Species grouped by velocity field, one group per particle set:
    ``[(set name, species indices, VelocityField | None, motion names)]``; the stationary group
    (stationary species and any motion with v = 0) first. Motions with the same velocity
    expressions share a set, whatever their D; the set is named after the first one."""
    names = scenario.species_names
    groups: dict[tuple, list] = {}
    for i, name in enumerate(names):
        motion = scenario.motion_of(name)
        if motion is None or all(c.is_constant and c.constant == 0.0 for c in motion.field.components):
            key = ("stationary",)
            label, field = STATIONARY, None
        else:
            key = _velocity_key(motion)
            label = scenario.species[i].motion
            field = motion.field
        entry = groups.setdefault(key, [label, [], field, set()])
        entry[1].append(i)
        if motion is not None:
            entry[3].add(scenario.species[i].motion)
    ordered = sorted(groups.values(), key=lambda g: g[0] != STATIONARY)
    return [(g[0], g[1], g[2], g[3]) for g in ordered]


def particle_regions(scenario, options: MacroOptions) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The initial lattice box of every set, ``{set name: (lower [d], upper [d])}`` [length]."""
    d = scenario.dim
    lower_dom, upper_dom = np.asarray(scenario.domain.lower), np.asarray(scenario.domain.upper)
    dr = options.h / options.h0
    groups = _groups(scenario)
    problems = particle_set_problems(scenario, options, [(label, motions) for label, _, _, motions in groups])
    if problems:
        raise ScenarioError(problems)
    net = scenario.network
    out = {}
    for label, species, field, motions in groups:
        given = [options.particle_sets[k] for k in sorted(({label} | motions) & set(options.particle_sets))]
        if given:
            out[label] = (np.array(given[0].lower, dtype=float), np.array(given[0].upper, dtype=float))
            continue
        if field is None:
            out[label] = (lower_dom.copy(), upper_dom.copy())
            continue
        lo, hi = np.full(d, np.inf), np.full(d, -np.inf)
        for ic in scenario.initial:
            if scenario.species_names.index(ic.species) in species:
                for region in ic.regions:
                    rlo, rhi = region.bounds()
                    lo, hi = np.minimum(lo, rlo), np.maximum(hi, rhi)
        created_elsewhere = any(
            np.any(net.stoich[r, species] > 0) and not any(x in species for x in net.reactants[r] if x >= 0)
            for r in range(net.n_reactions)
        )
        if not np.all(np.isfinite(lo)) or created_elsewhere:
            lo, hi = np.minimum(lo, lower_dom), np.maximum(hi, upper_dom)
        D = max(scenario.motions[m].D for m in motions)
        # Two supports: the Laplacian conserves mass only where n is uniform, i.e. one support
        # inside the lattice for a particle and all its neighbours.
        margin = 2.0 * options.kappa * options.h + 4.0 * math.sqrt(2.0 * D * scenario.time.t_end)
        # Snap to the lattice through the domain's lower corner so lattices of all sets line up.
        lo = lower_dom + dr * np.floor((lo - margin - lower_dom) / dr + 1e-9)
        hi = lower_dom + dr * np.ceil((hi + margin - lower_dom) / dr - 1e-9)
        out[label] = (lo, hi)
    # Periodic axes: every set tiles the period, [lower, upper - dr] (upper is lower's image;
    # particle_set_problems checked the period and the sets given).
    for a in np.flatnonzero(_periodic_axes(scenario)):
        for label in out:
            out[label][0][a], out[label][1][a] = lower_dom[a], upper_dom[a] - dr
    return out


def _periodic_axes(scenario) -> np.ndarray:
    """bool [d]: axes whose boundary is periodic (the scenario enforces both sides)."""
    return np.array([lo == "periodic" for lo, _ in scenario.domain.boundaries()])


def build_system(scenario, options: MacroOptions) -> SPHSystem:
    """The particle sets of a scenario (docs/model.md 4 and 5.5) coupled by its network."""
    kernel = CubicSpline(options.h, scenario.dim, options.kappa)
    regions = particle_regions(scenario, options)
    dr = options.h / options.h0
    D_all = scenario.diffusion()
    sets = []
    for label, species, field, _ in _groups(scenario):
        lo, hi = regions[label]
        sets.append(
            ParticleSet.on_lattice(
                label,
                species,
                lo,
                hi,
                dr,
                lambda p, sp=species: scenario.initial_concentration(p)[sp].T,
                D_all[species],
                field,
            )
        )
    periodic = _periodic_axes(scenario)
    period = None
    if periodic.any():
        lower = np.asarray(scenario.domain.lower, dtype=np.float64)
        period = (lower, np.where(periodic, np.asarray(scenario.domain.upper) - lower, 0.0))
    try:
        return SPHSystem(sets, kernel, scenario.network, period=period)
    except ValueError as exc:
        raise ScenarioError([f"domain.boundary: {exc}"]) from None


def check(scenario, options: MacroOptions) -> list[str]:
    """Every reason the SPH method cannot run ``scenario`` with ``options`` (empty: it can)."""
    problems = []
    if has_environment(scenario):
        problems.append(
            "obstacles, outline and map are not implemented by the SPH solver (walls need mirror particles); "
            "use method='fv'"
        )
    for a, (lo, hi) in enumerate(scenario.domain.boundaries()):
        for side, kind in (("lower", lo), ("upper", hi)):
            if kind == "reflecting":
                problems.append(
                    f"domain.boundary: 'reflecting' on the {side} side of axis {a} is not implemented by the SPH "
                    "solver (it needs mirror particles); use 'open' or 'periodic', or method='fv'"
                )
    problems += varying_diffusion_problems(
        scenario, "SPH takes one D per particle set", instead="; use method='fv' (the flux scheme)"
    )
    for name, motion in scenario.motions.items():
        for table_name, table in motion.field.tables().items():
            steps = [a for a in table.axes if a != "t" and len(table.coordinate(a)) > 1]
            if table.interpolation == "constant" and steps:
                problems.append(
                    f"motions.{name}.velocity reads tables.{table_name}, piecewise constant in {', '.join(steps)}: "
                    "SPH moves mass with div v, which has no value at the table's jumps; use interpolation = "
                    "\"linear\" or method='fv' (whose fluxes through cell faces take jumps)"
                )
    if options.method == "paper":
        if options.integrator != "euler":
            problems.append(
                f"options.macro.integrator must be 'euler' with method='paper', got {options.integrator!r} "
                "(use method='sph' for other integrators)"
            )
        if options.dt is not None:
            problems.append("options.macro.dt must be unset with method='paper' (it uses time.dt); use method='sph'")
    return problems


def run(scenario, *, seed=None, progress=False, options: MacroOptions):
    """Solve the scenario by SPH; returns a Result (see :mod:`adrswarm.result`)."""
    problems = check(scenario, options)
    if problems:
        raise ScenarioError(problems)
    start = _time.perf_counter()
    system = build_system(scenario, options)
    integrator = "euler" if options.method == "paper" else options.integrator
    dt = scenario.time.dt if options.dt is None else float(options.dt)
    bounds = system.bounds(integrator)
    if (msg := bounds.violation(dt)) is not None:
        raise ScenarioError([f"options.macro.dt (or time.dt): {msg}"])
    times = scenario.output_times()
    spans = np.diff(np.concatenate([[0.0], times]))
    steps = [steps_to_cover(span, dt) for span in spans]
    longest = max((span / n for span, n in zip(spans, steps) if n), default=dt)
    centers = scenario.grid.centers()
    state = system.initial_state()
    conc = np.empty((len(times), scenario.network.n_species) + scenario.grid.shape)
    mass = np.empty((len(times), scenario.network.n_species))
    left = np.empty_like(mass)
    lower, upper = scenario.domain.lower, scenario.domain.upper
    open_axis = [lo == "open" for lo, _ in scenario.domain.boundaries()]
    setup = _time.perf_counter() - start

    t, worst_rate = 0.0, bounds
    stepping = 0.0
    with progress_bar(progress, sum(steps), "macro (SPH)") as bar:
        for it, (n, t_out) in enumerate(zip(steps, times)):
            t0 = _time.perf_counter()
            state = system.advance(state, t, float(t_out), dt, integrator, tick=lambda: bar.update(1))
            stepping += _time.perf_counter() - t0
            t = float(t_out)
            if n:
                later = system.bounds(integrator, state)
                if (msg := later.violation(longest)) is not None:
                    raise ScenarioError([f"at t = {t:g}: {msg}; the concentrations grew past what the step allows"])
                if later.dt_max < worst_rate.dt_max:
                    worst_rate = later
            conc[it] = system.sample(state, centers).reshape((-1,) + scenario.grid.shape)
            mass[it], left[it] = system.masses_inside(state, lower, upper, open_axis)
    n_steps = sum(steps)
    wall = _time.perf_counter() - start

    kern = system.kernel
    sets_info = {
        s.name: {
            "species": [scenario.species_names[i] for i in s.species],
            "particles": int(s.n),
            "region": [list(map(float, s.region[0])), list(map(float, s.region[1]))],
            "rigid": bool(s.rigid),
            "moving": bool(s.moving),
            "divergent": bool(s.divergent),
        }
        for s in system.sets
    }
    config = {
        **options.model_dump(mode="json", exclude={"fv"}),  # the FV table does not apply to SPH
        "integrator_used": integrator,
        "dt_used": dt,
        "dr": options.h / options.h0,
        "support_radius": kern.radius,
    }
    attrs = {
        "macro_method": options.method,
        "integrator": integrator,
        "dt": dt,
        "h": options.h,
        "h0": options.h0,
        "kappa": options.kappa,
        "dr": options.h / options.h0,
        "n_steps": n_steps,
        "n_particles": int(sum(s.n for s in system.sets)),
        "particle_sets": sets_info,
        "stability": bounds.as_dict(),
        "stability_worst": worst_rate.as_dict(),
        "dt_max": bounds.dt_max,
        "setup_time_s": setup,
        "stepping_time_s": stepping,
        "time_per_step_s": stepping / n_steps if n_steps else 0.0,
        "boundary": "open: Lagrangian particles on the unbounded problem; mass inside the domain, left past it",
    }
    return make_result(
        scenario,
        "macro",
        times,
        conc,
        mass,
        options=config,
        seed=seed,
        wall_time=wall,
        attrs=attrs,
        extra_vars={"left": left_variable(left)},
    )
