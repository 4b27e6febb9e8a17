r"""The micro model's plan: a Scenario and MicroOptions turned into the arrays its kernels read.

Everything that can be wrong with a micro run is found here, before any work starts, and
reported with the reaction it concerns and what would fix it: ``c_d dt > 1`` (policy), a single
candidate with ``P > 1`` (shortcut), a zero search radius, and the reactions outside the model's
scope (two stationary reactants, products that would have to join the robots or the stationary
cell list mid-run). Reactions between two robots are compiled by :mod:`adrswarm.micro.interactions`.

How products map onto reactants (docs/model.md 2.4): the robot (mobile reactant) becomes the mobile
product (the one of its own species if listed, else the first mobile one; none: the robot is
consumed); the stationary reactant likewise becomes a stationary product (none: consumed). Every
other product is *created* where the reaction happens; created products must be stationary and
take part in no reaction (like ``W``), so they are kept as counts per output cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import gammainc

from adrswarm.encounter import encounter_rule, switch_probabilities
from adrswarm.expression import padded_programs
from adrswarm.micro.compiled import Box, Candidates, Fields, Motion, Outcomes, Rates, Switches
from adrswarm.micro.limits import coarse_step_problem, largest_per_partner, species_csr, zero_radius_problem
from adrswarm.motion import block_program
from adrswarm.numerics import PERIODIC, boundary_codes
from adrswarm.options.micro import MicroOptions
from adrswarm.rates import rate_programs
from adrswarm.scenario import ScenarioError
from adrswarm.scenario.rules import varying_diffusion_problems

if TYPE_CHECKING:
    from adrswarm.environment.arrays import Walls
    from adrswarm.micro.interactions import PairPlan

__all__ = ["Plan", "make_plan", "captured_fraction", "output_step_problems"]

MAX_SPECIES = 127  # species are stored as int8


def captured_fraction(r_sim: float, d: int) -> float:
    """Mass of the standard d-dimensional Gaussian within ``r_sim`` standard deviations (chi_d CDF)."""
    return float(gammainc(d / 2, r_sim**2 / 2))


@dataclass(frozen=True)
class Plan:
    """One micro run compiled (n_s species, d axes): the kernels' named tuples of
    :mod:`adrswarm.micro.compiled` (their fields are documented there) and what the driver reads.

    ``motion``, ``fields`` (None: every velocity uniform), ``reactions`` (encounters with
    stationary elements), ``uni``, ``rates`` (None: every k constant), ``outcome``, ``box``,
    ``walls`` (:class:`adrswarm.environment.arrays.Walls`; None: no obstacle); ``pairs`` the
    robot-robot reactions (None: none). ``mobile`` bool [n_s]; ``any_periodic``,
    ``static_unimolecular`` (stationary elements switch spontaneously); ``max_radius``
    [length] the largest search radius for stationary partners; ``captured`` the shortcut's
    Gaussian mass within its radius (1 for the policy); ``r_e`` the policy's sensing radii.
    """

    dim: int
    dt: float
    mass: float
    shortcut: bool
    mobile: np.ndarray
    motion: Motion
    fields: Fields | None
    reactions: Candidates
    uni: Switches
    rates: Rates | None
    outcome: Outcomes
    box: Box
    walls: Walls | None
    any_periodic: bool
    static_unimolecular: bool
    max_radius: float
    captured: float
    r_e: tuple[float, ...]
    pairs: PairPlan | None = None
    noise: tuple = ()

    def set_noise(self, step: int) -> None:
        """Before step ``step``: ``motion.sigma`` of each species whose D varies in time, from
        D at the step's start (the Ito step, docs/model.md 1.2)."""
        for s, expr in self.noise:
            self.motion.sigma[s] = step_sigma(expr, step * self.dt, self.dt, self.dim)

    @property
    def n_species(self) -> int:
        return len(self.mobile)


def step_sigma(expr, t: float, dt: float, d: int) -> float:
    """``sqrt(2 D(t) dt)`` [length] of a D that is an expression of t alone."""
    return math.sqrt(2.0 * max(float(np.asarray(expr(np.zeros((1, d)), t)).ravel()[0]), 0.0) * dt)


def _schedule_problems(scenario, options, schedule, encounters, robot_pairs, shortcut) -> list[str]:
    """A D that varies moves a robot's sigma; what is planned once from sigma must not read it:
    the shortcut's encounter kernel, the default sensing radius r_e = sigma, robot pairs."""
    varying = {s for s, _ in schedule}
    names = scenario.species_names
    out = []
    for (a, _b), rs in sorted(encounters.items()):
        if a in varying and (shortcut or options.r_e is None):
            what = "the shortcut's encounter kernel" if shortcut else "the default sensing radius r_e = sigma"
            out.append(
                f"reactions[{rs[0]}]: {names[a]}'s D varies, and {what} would vary with it; use "
                "encounter = 'policy' with options.micro.r_e given"
            )
    for (a, b), rs in sorted(robot_pairs.items()):
        if {a, b} & varying:
            out.append(f"reactions[{rs[0]}]: a robot pair with a D that varies in time is not run by the micro model")
    return out


def output_step_problems(times: np.ndarray, dt: float) -> list[str]:
    """The output times [time] that are not a whole number of steps dt: the micro model records
    its state at step boundaries, so such a time would be labelled with a state it never had."""
    steps = np.asarray(times, dtype=np.float64) / dt
    off = np.abs(steps - np.rint(steps)) > 1e-6 * np.maximum(1.0, np.abs(steps))
    if not off.any():
        return []
    t = float(np.asarray(times)[np.argmax(off)])
    below, above = math.floor(t / dt) * dt, math.ceil(t / dt) * dt
    return [
        f"time: output time {t:.10g} is not a multiple of time.dt = {dt:g} ({int(off.sum())} such output "
        f"time(s)); the micro model records at step boundaries: use {below:.10g} or {above:.10g}, or output "
        "times (output_every, t_end) that are whole numbers of steps"
    ]


def _outcome(reactant: int, products: list[int], mobile: np.ndarray) -> tuple[int, list[int]]:
    """The product the reactant turns into (-1: consumed) and the products left over."""
    same = [p for p in products if mobile[p] == mobile[reactant]]
    if not same:
        return -1, products
    pick = reactant if reactant in same else same[0]
    rest = list(products)
    rest.remove(pick)
    return pick, rest


def make_plan(scenario, options: MicroOptions) -> Plan:
    """Check the scenario for the micro model and compile it; raises ScenarioError listing problems."""
    net = scenario.network
    names = net.species
    n_s, n_r, d = net.n_species, net.n_reactions, scenario.dim
    dt, m = scenario.time.dt, scenario.mass
    mobile = net.mobile.copy()
    problems: list[str] = []
    if n_s > MAX_SPECIES:
        problems.append(f"the micro model supports at most {MAX_SPECIES} species, got {n_s}")
    problems += output_step_problems(scenario.output_times(), dt)
    if options.encounter == "shortcut":
        problems += varying_diffusion_problems(
            scenario, "the shortcut adds the noise after the drift", time=True, instead="; use encounter = 'policy'"
        )

    motion_names = list(scenario.motions)
    motion_id = np.full(n_s, -1, dtype=np.int64)
    sigma = np.zeros(n_s)
    schedule = []  # (species, D expression of t) for a D that varies in time alone
    noise = [None] * n_s  # the D expression of a species whose D varies in space
    vdt = np.zeros((n_s, d))
    for s in range(n_s):
        spec = scenario.species[s]
        if spec.motion is None:
            continue
        motion = scenario.motions[spec.motion]
        motion_id[s] = motion_names.index(spec.motion)
        if motion.D_varies and motion.D_expression.variables() - {"t"}:  # read per robot by the kernel
            noise[s] = motion.D_expression
            sigma[s] = math.sqrt(2.0 * scenario.diffusion_bounds[spec.motion] * dt)
        elif motion.D_varies:  # of t alone: the driver sets sigma before each step
            schedule.append((s, motion.D_expression))
            sigma[s] = step_sigma(motion.D_expression, 0.0, dt, d)
        else:
            sigma[s] = math.sqrt(2.0 * motion.D * dt)
        if motion.field.is_uniform:
            vdt[s] = motion.field.vector * dt
    n_m = max(1, len(motion_names))
    mot_uniform = np.ones(n_m, dtype=np.bool_)
    for i, name in enumerate(motion_names):
        mot_uniform[i] = scenario.motions[name].field.is_uniform
    n_fields = int(np.sum(~mot_uniform))
    fields = None
    if n_fields:
        # Motion m of the plan is the scenario's m-th motion (motion_id indexes them so).
        program = block_program([motion.field for motion in scenario.motions.values()])
        fields = Fields(
            code=program.code,
            start=program.start,
            consts=program.consts,
            reads=program.reads,
            rows=int(program.n_rows),
            n_fields=n_fields,
        )

    uni: list[list[int]] = [[] for _ in range(n_s)]
    encounters: dict[tuple[int, int], list[int]] = {}  # with a stationary partner
    robot_pairs: dict[tuple[int, int], list[int]] = {}
    new_partner = np.full(n_r, -1, dtype=np.int64)
    new_mobile = np.full(n_r, -1, dtype=np.int64)
    new_static = np.full(n_r, -1, dtype=np.int64)
    created: list[list[int]] = [[] for _ in range(n_r)]
    reactant_species = {int(x) for x in net.reactants.ravel() if x >= 0}
    for r in range(n_r):
        eq = scenario.reactions[r].reaction.equation
        a, b = (int(x) for x in net.reactants[r])
        products = [int(p) for p in net.products[r] if p >= 0]
        if b >= 0 and not mobile[a]:
            problems.append(
                f"reactions[{r}] ({eq!r}) has two stationary reactants, which never meet in the micro "
                "model; give one of them a motion or drop the reaction"
            )
            continue
        new_a, rest = _outcome(a, products, mobile)
        if b >= 0 and mobile[b] and net.variable[r]:
            problems.append(
                f"reactions[{r}] ({eq!r}) between two robots has a k that depends on position or time "
                f"({scenario.reactions[r].k!r}); the micro model supports only constant k for robot-robot "
                "reactions: give a number"
            )
            continue
        if b >= 0 and mobile[b]:
            new_partner[r], rest = _outcome(b, rest, mobile)
            new_mobile[r] = new_a
            robot_pairs.setdefault((a, b), []).append(r)
        elif b >= 0:
            new_b, rest = _outcome(b, rest, mobile)
            new_mobile[r], new_static[r] = new_a, new_b
            encounters.setdefault((a, b), []).append(r)
        else:
            uni[a].append(r)
            (new_mobile if mobile[a] else new_static)[r] = new_a
        for p in rest:
            if mobile[p]:
                problems.append(
                    f"reactions[{r}] ({eq!r}) creates a new mobile element {names[p]!r}; the micro model "
                    "keeps the number of robots fixed (a product may only replace its reactant)"
                )
            elif p in reactant_species:
                problems.append(
                    f"reactions[{r}] ({eq!r}) creates {names[p]!r}, which is itself a reactant; created "
                    "products must be inert markers (like W), since stationary elements are listed once"
                )
        created[r] = rest

    var = net.variable  # k of these depends on position or time; net.k holds the largest values
    uni_var = np.array([any(var[r] for r in uni[s]) for s in range(n_s)], dtype=np.bool_)
    enc_var = np.zeros(n_s, dtype=np.bool_)
    for (a, _b), rs in encounters.items():
        enc_var[a] |= any(var[r] for r in rs)
    uni_start = np.zeros(n_s + 1, dtype=np.int64)
    uni_reac, uni_p = [], []
    for s in range(n_s):
        uni_reac += uni[s]
        uni_p += list(switch_probabilities([net.k[r] for r in uni[s]], dt))
        uni_start[s + 1] = len(uni_reac)

    shortcut = options.encounter == "shortcut"
    radius = np.zeros(n_s)
    coef = np.zeros(n_r)
    per_k = np.zeros(n_r)  # coef per unit k
    r_e_used = []
    for (a, _b), rs in sorted(encounters.items()):
        rule = encounter_rule(shortcut, d, float(sigma[a]), r_e=options.r_e, r_sim=options.r_sim)
        if rule.radius <= 0:
            problems.append(zero_radius_problem(scenario, rs[0], names[a], shortcut))
            continue
        radius[a] = rule.radius
        if not shortcut:
            r_e_used.append(rule.radius)
        for r in rs:
            per_k[r] = rule.probability(1.0, m, dt)
            coef[r] = rule.probability(net.k[r], m, dt)
            if coef[r] > 1.0:
                problems.append(coarse_step_problem(scenario, r, coef[r], shortcut, variable=bool(var[r])))
    enc_start, enc_reac = species_csr(encounters, n_s)
    coef_max = largest_per_partner(encounters, coef, n_s)
    # a variable rate's coefficient per unit k: the kernel multiplies by k where the robot is
    unit = np.where(var, per_k, coef)

    from adrswarm.micro.interactions import plan_pairs  # it reads this module's messages

    pair_plan, pair_problems = plan_pairs(scenario, options, robot_pairs, sigma)
    problems += pair_problems
    varying = schedule + [(s, e) for s, e in enumerate(noise) if e is not None]
    problems += _schedule_problems(scenario, options, varying, encounters, robot_pairs, shortcut)
    largest_sigma = math.sqrt(2.0 * float(np.max(scenario.diffusion(), initial=0.0)) * dt)  # a D of t: its largest
    if problems:
        raise ScenarioError(problems)

    created_start = np.zeros(n_r + 1, dtype=np.int64)
    flat_created: list[int] = []
    for r in range(n_r):
        flat_created.extend(created[r])
        created_start[r + 1] = len(flat_created)

    bounds = scenario.domain.boundaries()
    kind_lo = boundary_codes([lo for lo, _ in bounds])
    kind_hi = boundary_codes([hi for _, hi in bounds])
    ab_actor = np.repeat(np.arange(n_s), n_s)
    g = np.zeros(n_s)
    if shortcut:
        with np.errstate(divide="ignore"):
            g = np.where(sigma > 0, 1.0 / (2.0 * sigma**2), 0.0)
    noise_ops, noise_args, noise_consts, noise_lengths, _ = padded_programs(noise)
    programs = rate_programs(net)
    rates = None
    if programs.any_var:
        rates = Rates(
            uni_var=uni_var,
            enc_var=enc_var,
            k=programs.k,
            var=programs.var,
            ops=programs.ops,
            args=programs.args,
            consts=programs.consts,
            lengths=programs.lengths,
            stack=programs.stack,
        )
    return Plan(
        dim=d,
        dt=dt,
        mass=m,
        shortcut=shortcut,
        mobile=mobile,
        motion=Motion(
            motion_id=motion_id,
            sigma=sigma,
            vdt=vdt,
            mot_uniform=mot_uniform,
            dt=float(dt),
            noise_var=np.array([e is not None for e in noise], dtype=np.bool_),
            noise_ops=noise_ops,
            noise_args=noise_args,
            noise_consts=noise_consts,
            noise_lengths=noise_lengths,
        ),
        fields=fields,
        reactions=Candidates(
            start=enc_start,
            reac=enc_reac,
            coef=unit[enc_reac] if len(enc_reac) else np.zeros(0),
            r2=radius[ab_actor] * radius[ab_actor],
            g=g[ab_actor],
            radius=radius,
            coef_max=coef_max,
        ),
        uni=Switches(
            uni_start=uni_start, uni_reac=np.array(uni_reac, dtype=np.int64), uni_p=np.array(uni_p, dtype=np.float64)
        ),
        rates=rates,
        outcome=Outcomes(
            new_mobile=new_mobile,
            new_static=new_static,
            new_partner=new_partner,
            created_start=created_start,
            created=np.array(flat_created, dtype=np.int64),
            static_of=np.where(net.order == 2, net.reactants[:, 1], -1).astype(np.int64),
            k=net.k.astype(np.float64),
            dt=float(dt),
        ),
        box=Box(
            lower=np.asarray(scenario.domain.lower, dtype=np.float64),
            upper=np.asarray(scenario.domain.upper, dtype=np.float64),
            kind_lo=kind_lo,
            kind_hi=kind_hi,
        ),
        # obstacles: binned in cells of at least two long steps (drift plus 4 sigma)
        walls=scenario.environment.walls(float(np.max(np.abs(vdt), initial=0.0) + 4 * largest_sigma)),
        any_periodic=bool(np.any(kind_lo == PERIODIC)),
        static_unimolecular=any(uni[s] for s in range(n_s) if not mobile[s]),
        max_radius=float(radius.max()) if n_s else 0.0,
        captured=captured_fraction(options.r_sim, d) if shortcut else 1.0,
        r_e=tuple(sorted(set(r_e_used) | set(pair_plan.r_e if pair_plan else ()))),
        noise=tuple(schedule),
        pairs=pair_plan,
    )
