"""The cross-field rules of a scenario: each takes the parsed scenario and returns one line per
broken rule (:func:`_semantic_problems` runs them all; the Scenario calls it on construction).

The rules between a scenario and a model's options are here too, run by that model's check
before any work (a scenario is valid for every model, each refuses what it cannot run):
:func:`fv_option_problems` (the finite-volume method) and :func:`particle_set_problems` (SPH).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from adrswarm import probe
from adrswarm.environment.checks import environment_problems, has_environment
from adrswarm.expression import Expression, ExpressionError
from adrswarm.geometry import AXES
from adrswarm.motion import VelocityField
from adrswarm.network import NetworkError, parse_equation
from adrswarm.scenario.messages import _dimension_problem, _fmt, _vec
from adrswarm.scenario.parts import (
    MAX_OUTPUT_CELLS,
    MAX_OUTPUT_TIMES,
    MAX_STEPS,
    Motion,
    ReactionSpec,
    Rectangle,
    TimeSpec,
    bound_tables,
)
from adrswarm.tables import use_problems

if TYPE_CHECKING:
    from adrswarm.scenario.core import Scenario

# k x^order t_end at the largest initial concentration: beyond it no float64 integrator resolves
# the reaction (its time scale is 1e-15 of the run) and rates near the float64 limit overflow.
_MAX_REACTION_EVENTS = 1e15


def _velocity_problems(s: Scenario, name: str, motion: Motion) -> list[str]:
    """A motion's velocity: parseable, of the domain's coordinates, and finite (with its
    divergence, which the macro model uses) over the whole domain and the whole run."""
    d, where = s.dim, f"motions.{name}.velocity"
    out, exprs = [], []
    for a, comp in enumerate(motion.velocity):
        try:
            expr = VelocityField.from_spec([comp], bound_tables(motion)).components[0]
        except (ExpressionError, ArithmeticError, RecursionError, TypeError) as exc:
            out.append(f"{where}[{a}]: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
            continue
        if q := use_problems(f"{where}[{a}]", expr, (1, -1)):
            out += q
            continue
        bad = expr.variables() - set(AXES[:d]) - {"t"}
        if bad:
            out.append(f"{where}[{a}] uses {', '.join(sorted(bad))}, not a coordinate of a {d}-D domain")
        elif expr.is_constant and not math.isfinite(expr.constant):
            out.append(f"{where}[{a}] must be finite, got {comp!r} = {_fmt(expr.constant)}")
        else:
            exprs.append((a, comp, expr))
    if out or all(expr.is_constant for _, _, expr in exprs):
        return out
    points = probe.points(s, motion.field)
    for a, comp, expr in exprs:
        at = None if expr.is_constant else probe.first_nonfinite(expr, points, probe.times(s, expr))
        if at is not None:
            q, t = at
            out.append(
                f"{where}[{a}] = {comp!r} must be finite everywhere in the domain during the run, but is not "
                f"at ({', '.join(AXES[:d])}) = ({', '.join(_fmt(c) for c in q)}), t = {_fmt(t)}"
            )
    if not out and len(exprs) == d:
        try:
            div = motion.field.divergence_expression()
        except (ExpressionError, ArithmeticError, RecursionError, TypeError):
            div = None
        at = (points[0], 0.0) if div is None else probe.first_nonfinite(div, points, probe.times(s, motion.field))
        if at is not None:
            q, t = at
            out.append(
                f"{where}: the divergence of {list(motion.velocity)!r} must be finite everywhere in the domain "
                f"during the run, but is not at ({', '.join(AXES[:d])}) = ({', '.join(_fmt(c) for c in q)}), "
                f"t = {_fmt(t)}"
            )
    return out


def _rate_samples(s: Scenario, expr: Expression, every_step: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where and when a rate expression is checked and bounded: the probe's points [n, d] and
    times [n_t] (:mod:`adrswarm.probe`, with every step for short runs: a rate is integrated
    step by step; a D with ``every_step`` False, as a velocity), and the values there [n_t, n]."""
    points, times = probe.points(s, expr), probe.times(s, expr, every_step=every_step)
    values = np.empty((len(times), len(points)))
    # an expression that reads tables: by the kernels' block code (the same values, faster)
    f = VelocityField((expr,)) if expr.tables() else None
    for j, t in enumerate(times):
        values[j] = f(points, float(t))[:, 0] if f is not None else expr(points, float(t))
    return points, times, values


def _rate_problems(s: Scenario, i: int, rs: ReactionSpec) -> list[str]:
    """A rate given as an expression: parseable, of the domain's coordinates and t, finite and
    >= 0 over the whole domain and the whole run."""
    try:
        order = len(parse_equation(rs.equation)[0])
    except NetworkError:
        order = 1  # the equation's own problem is reported with it
    where = f"reactions[{i}].k"
    return _nonnegative_field_problems(s, where, rs.k, bound_tables(rs), (s.dim * (order - 1), -1), True)


def _diffusion_problems(s: Scenario, name: str, motion: Motion) -> list[str]:
    """A D_act given as an expression or a table: as a rate (:func:`_rate_problems`), in
    [length^2/time]."""
    return _nonnegative_field_problems(s, f"motions.{name}.D_act", motion.D_act, bound_tables(motion), (2, -1), False)


def _nonnegative_field_problems(s: Scenario, where: str, text: str, tables, dimension, every_step) -> list[str]:
    """An expression ``text`` of a field that must be finite and >= 0 over the domain and the
    run (a rate constant, a D): parseable, its tables in ``dimension`` (length, time powers),
    sampled as :func:`_rate_samples` with ``every_step``."""
    d = s.dim
    try:
        expr = Expression.parse(text, tables)
    except ExpressionError as exc:
        return [f"{where}: {str(exc).splitlines()[0]}"]
    if q := use_problems(where, expr, dimension, nonnegative=True):
        return q
    bad = expr.variables() - set(AXES[:d]) - {"t"}
    if bad:
        return [f"{where} = {text!r} uses {', '.join(sorted(bad))}, not a coordinate of a {d}-D domain (or t)"]
    if expr.is_constant:
        value = expr.constant
        return [] if value >= 0 else [f"{where} = {text!r} must be >= 0, got {_fmt(value)}"]
    points, times, values = _rate_samples(s, expr, every_step)
    names = ", ".join(AXES[:d])
    for test, what in ((~np.isfinite(values), "finite"), (values < 0, ">= 0")):
        if np.any(test):
            j, n = np.unravel_index(int(np.argmax(test)), test.shape)
            q = points[n]
            return [
                f"{where} = {text!r} must be {what} everywhere in the domain {_vec(s.domain.lower)} .. "
                f"{_vec(s.domain.upper)} during the run [0, {_fmt(s.time.t_end)}], but is {_fmt(values[j, n])} at "
                f"({names}) = ({', '.join(_fmt(c) for c in q)}), t = {_fmt(times[j])}"
            ]
    return []


def _time_problems(t: TimeSpec) -> list[str]:
    p = []
    ratio = t.t_end / t.dt
    if t.dt > t.t_end:
        p.append(f"time.dt must be <= time.t_end ({_fmt(t.t_end)}), got {_fmt(t.dt)}")
    elif not ratio <= MAX_STEPS:
        p.append(
            f"time.t_end / time.dt must be at most {MAX_STEPS:.0e} steps, got {_fmt(t.t_end)} / {_fmt(t.dt)} "
            f"= {ratio:.3g} steps"
        )
    elif abs(ratio - round(ratio)) > 1e-6:
        p.append(f"time.t_end ({_fmt(t.t_end)}) must be a whole number of steps of time.dt ({_fmt(t.dt)})")
    if t.output_times is not None:
        if t.output_every is not None:
            p.append("time: give output_times or output_every, not both")
        for j, value in enumerate(t.output_times):
            if not 0 <= value <= t.t_end * (1 + 1e-12):
                p.append(f"time.output_times[{j}] must lie in [0, t_end = {_fmt(t.t_end)}], got {_fmt(value)}")
        if list(t.output_times) != sorted(t.output_times):
            p.append("time.output_times must be in increasing order")
        if len(set(t.output_times)) != len(t.output_times):
            p.append("time.output_times must not repeat a time")
    elif t.output_every is not None and not t.n_outputs <= MAX_OUTPUT_TIMES:
        p.append(
            f"time.output_every = {_fmt(t.output_every)} gives {t.n_outputs:.3g} output times over t_end = "
            f"{_fmt(t.t_end)}; at most {MAX_OUTPUT_TIMES:.0e} are allowed (make output_every larger)"
        )
    return p


def _reaction_problems(s: Scenario, names: dict[str, int], sampled: bool) -> list[str]:
    """Each equation parses and names known species; a rate expression is valid (checked on
    the domain and run when ``sampled``, i.e. they are valid themselves); no reaction is stated
    twice (the rates of two copies would add up silently: state one reaction with the summed k
    instead)."""
    p: list[str] = []
    first: dict[tuple, int] = {}
    for i, rs in enumerate(s.reactions):
        if isinstance(rs.k, str):
            if q := _rate_problems(s, i, rs) if sampled else _rate_problems_unsampled(s, i, rs):
                p += q
                continue
        try:
            reaction = rs.reaction
        except NetworkError as exc:
            p.append(f"reactions[{i}].equation: {exc}")
            continue
        for sp in sorted(set(reaction.reactants + reaction.products)):
            if sp not in names:
                p.append(f"reactions[{i}].equation names unknown species {sp!r}")
        key = (tuple(sorted(reaction.reactants)), tuple(sorted(reaction.products)))
        if key in first:
            j = first[key]
            p.append(
                f"reactions[{i}].equation {rs.equation!r} repeats reactions[{j}] ({s.reactions[j].equation!r}); "
                f"state it once with the summed rate constant (k = {_summed(s.reactions[j].k, rs.k)})"
            )
        else:
            first[key] = i
    return p


def _rate_problems_unsampled(s: Scenario, i: int, rs: ReactionSpec) -> list[str]:
    q = _unparsed(f"reactions[{i}].k", rs.k, bound_tables(rs))
    return [q] if q else []


def _unparsed(where: str, text: str, tables) -> str | None:
    """The parse error of an expression ``text`` as one line naming ``where``, or None."""
    try:
        Expression.parse(text, tables)
    except ExpressionError as exc:
        return f"{where}: {str(exc).splitlines()[0]}"
    return None


def _summed(a: float | str, b: float | str) -> str:
    if isinstance(a, str) or isinstance(b, str):
        return repr(f"({a}) + ({b})")
    return _fmt(a + b)


def _semantic_problems(s: Scenario) -> list[str]:
    """Every cross-field rule; returns one message per broken rule."""
    p: list[str] = []
    d = s.domain.dim
    lower, upper = np.asarray(s.domain.lower), np.asarray(s.domain.upper)
    if len(s.domain.upper) != d:
        p.append(_dimension_problem("domain.upper", s.domain.upper, d))
        return p
    for a in range(d):
        if not lower[a] < upper[a]:
            p.append(f"domain.lower[{a}] must be < domain.upper[{a}], got {_fmt(lower[a])} >= {_fmt(upper[a])}")
    if not isinstance(s.domain.boundary, str) and len(s.domain.boundary) != d:
        p.append(_dimension_problem("domain.boundary", s.domain.boundary, d))
    else:
        for a, (lo, hi) in enumerate(s.domain.boundaries()):
            if (lo == "periodic") != (hi == "periodic"):
                p.append(f"domain.boundary[{a}]: periodic must apply to both sides of axis {AXES[a]}")
    if (q := _dimension_problem("output.cells", s.output.cells, d)) is not None:
        p.append(q)
    elif not p:
        n_cells = math.prod(s.output.cells)
        with np.errstate(all="ignore"):
            volume, cell_volume = s.domain.volume, s.grid.cell_volume
        if n_cells > MAX_OUTPUT_CELLS:
            p.append(f"output.cells = {list(s.output.cells)} gives {n_cells:.3g} cells; at most {MAX_OUTPUT_CELLS:.0e}")
        elif not (math.isfinite(volume) and cell_volume > 0 and math.isfinite(cell_volume)):
            p.append(
                f"domain {_vec(lower)} .. {_vec(upper)} with output.cells = {list(s.output.cells)}: the domain "
                f"and cell volumes must be finite and positive in float64, got {volume:.3g} and {cell_volume:.3g}"
            )
    grid_ok = not p
    if grid_ok and (q := _time_problems(s.time)):
        p += q
    time_ok = not p

    for name, motion in s.motions.items():
        if (q := _dimension_problem(f"motions.{name}.velocity", motion.velocity, d)) is not None:
            p.append(q)
        elif grid_ok and time_ok:
            p += _velocity_problems(s, name, motion)
        if isinstance(motion.D_act, str):
            if grid_ok and time_ok:
                p += _diffusion_problems(s, name, motion)
            elif q := _unparsed(f"motions.{name}.D_act", motion.D_act, bound_tables(motion)):
                p.append(q)

    names: dict[str, int] = {}
    for i, sp in enumerate(s.species):
        if sp.name in names:
            p.append(f"species[{i}].name {sp.name!r} duplicates species[{names[sp.name]}]")
        else:
            names[sp.name] = i
        if sp.motion is not None and sp.motion not in s.motions:
            p.append(f"species[{i}].motion {sp.motion!r} is not defined in motions ({', '.join(s.motions) or 'none'})")
    if not s.species:
        p.append("species must list at least one species")

    p += _reaction_problems(s, names, grid_ok and time_ok)
    if grid_ok:  # before anything reads the free cells
        p += environment_problems(s)

    for i, ic in enumerate(s.initial):
        where = f"initial[{i}]"
        if ic.species not in names:
            p.append(f"{where}.species {ic.species!r} is not a declared species")
        if (ic.concentration is None) == (ic.count is None):
            p.append(f"{where} must give exactly one of concentration or count")
        for j, region in enumerate(ic.regions):
            rw = f"{where}.region" + (f"[{j}]" if isinstance(ic.region, list) else "")
            vec = region.lower if isinstance(region, Rectangle) else region.center
            if (q := _dimension_problem(rw, vec, d)) is not None:
                p.append(q)
                continue
            if isinstance(region, Rectangle):
                if len(region.upper) != d:
                    p.append(_dimension_problem(f"{rw}.upper", region.upper, d))
                    continue
                if np.any(np.asarray(region.lower) >= np.asarray(region.upper)):
                    p.append(
                        f"{rw}.lower must be < upper on every axis, got {_vec(region.lower)} and {_vec(region.upper)}"
                    )
            with np.errstate(all="ignore"):
                lo, hi = region.bounds()
                tol = 1e-9 * (upper - lower)
            finite = np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
            if not finite or np.any(lo < lower - tol) or np.any(hi > upper + tol):
                p.append(f"{rw} reaches outside the domain {_vec(lower)} .. {_vec(upper)}")
        if not p and ic.count is not None and s._cells_in(ic) == 0:
            p.append(f"{where}.region contains no output cell centre, so its {ic.count} elements have nowhere to go")

    pop = s.population
    if (pop.n_robots is None) == (pop.mass is None):
        p.append("population must give exactly one of n_robots or mass")
    elif pop.n_robots is not None and not p:
        counted = sum(ic.count for ic in s.initial if ic.count is not None and s.motion_of(ic.species))
        robot_ics = [ic for ic in s.initial if ic.concentration is not None and s.motion_of(ic.species)]
        if pop.n_robots - counted <= 0:
            p.append(f"population.n_robots ({pop.n_robots}) must exceed the robots placed by count ({counted})")
        elif not robot_ics or s.mass <= 0:
            p.append(
                "population.n_robots needs a mobile species with a positive initial concentration "
                "to fix the element mass"
            )
    if not p:
        p += _magnitude_problems(s)
    return [q for q in p if q]


def _magnitude_problems(s: Scenario) -> list[str]:
    """Values each finite alone whose products are not: the element mass, the concentrations a
    count sets, and the fastest reaction's rate over the run (which must stay a float64)."""
    p = []
    with np.errstate(all="ignore"):
        mass = s.mass
        if not (math.isfinite(mass) and mass > 0):
            if s.population.mass is not None:
                return [f"population.mass must be finite and positive in float64, got {mass:.3g}"]
            feeds = [
                f"initial[{i}]"
                for i, ic in enumerate(s.initial)
                if ic.concentration is not None and s.motion_of(ic.species)
            ]
            return [
                f"the element mass m = robot mass of {', '.join(feeds)} / population.n_robots must be finite and "
                f"positive in float64, got {mass:.3g}"
            ]
        top = 0.0
        for i, ic in enumerate(s.initial):
            value = s.initial_value(ic)
            if not math.isfinite(value):
                p.append(f"initial[{i}] sets a concentration that overflows float64 ({value:.3g})")
            top = max(top, value)
        if p:
            return p
        for i, (rs, k) in enumerate(zip(s.reactions, s.rate_bounds)):
            order = len(rs.reaction.reactants)
            # rate k x^order and its integral over the run, at the largest initial concentration
            rate = k * top**order
            if not math.isfinite(rate * s.time.t_end * max(top, 1.0)) or rate * s.time.t_end > _MAX_REACTION_EVENTS:
                largest = "" if isinstance(rs.k, (int, float)) else f" = {rs.k!r}, up to {_fmt(k)} in the domain,"
                p.append(
                    f"reactions[{i}].k{largest or ' = ' + _fmt(k)} is too large: at the largest initial concentration "
                    f"({_fmt(top)}) it gives {rate * s.time.t_end:.3g} reactions per unit concentration over the run; "
                    f"at most {_MAX_REACTION_EVENTS:.0e}"
                )
    return p


def varying_diffusion_problems(s: Scenario, model: str, *, time: bool = False, instead: str = "") -> list[str]:
    """One line per motion whose D varies in a way ``model`` cannot run: in space or time, or
    (``time`` True: a D of t alone runs) in space; ``instead`` says what can."""
    out = []
    for name in s.varying_diffusion:
        motion = s.motions[name]
        space = sorted(motion.D_expression.variables() - {"t"})
        if time and not space:
            continue
        how = f"varies in {', '.join(space)}" if space else "varies in time"
        out.append(f"motions.{name}.D_act = {motion.D_act!r} {how}; {model}{instead} (docs/model.md 1.2)")
    return out


def fv_option_problems(s: Scenario, fv) -> list[str]:
    """The finite-volume options ``fv`` (:class:`~adrswarm.options.fv.FiniteVolumeOptions`)
    against the scenario's boundaries and walls; the first rule broken stops the check (the
    next ones assume it holds)."""
    if any(lo != hi for lo, hi in s.domain.boundaries()):
        return ["domain.boundary: the finite-volume method needs the same boundary kind on both sides of each axis"]
    walls = has_environment(s)
    p = []
    if walls and fv.advection == "comoving":
        p.append(
            "options.macro.fv.advection = 'comoving' cannot model obstacles, an outline or a map (a moving grid "
            "has no fixed walls); use 'flux' or 'auto'"
        )
    if walls and fv.diffusion == "split":
        p.append(
            "options.macro.fv.diffusion = 'split' cannot model obstacles (the lattice heat kernel crosses walls); "
            "use 'coupled' or 'auto'"
        )
    if fv.advection == "comoving":
        p += varying_diffusion_problems(
            s, "the co-moving scheme takes one D per motion", instead="; use fv advection 'flux' or 'auto'"
        )
    if fv.diffusion == "split":
        p += varying_diffusion_problems(
            s, "split diffusion (the lattice heat kernel) takes one D", instead="; use 'coupled' or 'auto'"
        )
    if p:
        return p
    flux = fv.advection == "flux" or (fv.advection == "auto" and (walls or s.varying_diffusion))
    if flux and fv.courant is not None and fv.courant > 1.0:
        return [f"options.macro.fv.courant must be <= 1 for the flux scheme, got {fv.courant:g}"]
    return []


def particle_set_problems(s: Scenario, options, groups) -> list[str]:
    """The SPH particle sets ``options.particle_sets`` (:class:`~adrswarm.options.macro.MacroOptions`)
    against the scenario: keys that name a motion or "stationary", boxes of the domain's
    dimension, one region per set (``groups``: ``[(set name, motion names)]``, the motions that
    share a velocity field share a set), and on a periodic axis a lattice that tiles the period
    (``[lower, upper - dr]`` with ``dr = h / h0``)."""
    from adrswarm.options.macro import STATIONARY

    d = s.dim
    sets = options.particle_sets
    known = {STATIONARY} | set(s.motions)
    p = [
        f"options.macro.particle_sets.{key}: not a motion name or 'stationary' (known: {', '.join(sorted(known))})"
        for key in sets
        if key not in known
    ]
    for key, reg in sets.items():
        if len(reg.lower) != d or len(reg.upper) != d:
            p.append(f"options.macro.particle_sets.{key} must have {d} components in lower and upper")
        elif np.any(np.asarray(reg.lower) > np.asarray(reg.upper)):
            p.append(f"options.macro.particle_sets.{key}.lower must be <= upper on every axis")
    for label, motions in groups:
        given = [sets[k] for k in sorted(({label} | set(motions)) & set(sets))]
        if len({(g.lower, g.upper) for g in given}) > 1:
            p.append(
                f"options.macro.particle_sets: motions {', '.join(sorted(motions))} share one velocity field "
                "(one particle set) but are given different regions"
            )
    earlier = bool(p)  # a set's box is then not read on the periodic axes
    lower, upper = np.asarray(s.domain.lower), np.asarray(s.domain.upper)
    dr = options.h / options.h0
    for a, (lo, _) in enumerate(s.domain.boundaries()):
        if lo != "periodic":
            continue
        length = upper[a] - lower[a]
        if abs(length / dr - round(length / dr)) > 1e-9 * length / dr:
            p.append(
                f"domain: the periodic axis {a} (length {length:g}) must hold a whole number of lattice "
                f"spacings h / h0 = {dr:g}"
            )
            continue
        for label, _motions in groups if not earlier else ():
            user = sets.get(label)
            if user is not None and not (
                np.isclose(user.lower[a], lower[a]) and np.isclose(user.upper[a], upper[a] - dr)
            ):
                p.append(
                    f"options.macro.particle_sets.{label}: on the periodic axis {a} a set must span "
                    f"[{lower[a]:g}, {upper[a] - dr:g}] (the period less one spacing), got "
                    f"[{user.lower[a]:g}, {user.upper[a]:g}]"
                )
    return p
