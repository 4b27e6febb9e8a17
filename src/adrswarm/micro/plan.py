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

from adrswarm.micro.limits import coarse_step_problem
from adrswarm.numerics import PERIODIC, ball_volume, boundary_codes
from adrswarm.options.micro import MicroOptions
from adrswarm.rates import RatePrograms, rate_programs
from adrswarm.scenario import ScenarioError

if TYPE_CHECKING:
    from adrswarm.micro.interactions import PairPlan

__all__ = ["Plan", "make_plan", "captured_fraction"]

MAX_SPECIES = 127  # species are stored as int8



def captured_fraction(r_sim: float, d: int) -> float:
    """Mass of the standard d-dimensional Gaussian within ``r_sim`` standard deviations (chi_d CDF)."""
    return float(gammainc(d / 2, r_sim**2 / 2))


@dataclass(frozen=True)
class Plan:
    """Kernel arrays of one micro run (n_s species, n_r reactions, n_m motions, d axes).

    Per species: ``motion_id`` int64 [n_s] (-1 stationary), ``sigma`` float64 [n_s] [length],
    ``vdt`` float64 [n_s, d] drift per step of a uniform field [length], ``radius`` float64 [n_s]
    candidate search radius (0: no bimolecular reaction) [length], ``inv_2s2`` float64 [n_s].
    Per motion: ``mot_uniform`` bool [n_m]; postfix programs ``ops``/``args`` int64 [n_m, d, L],
    ``consts`` float64 [n_m, d, C], ``lengths`` int64 [n_m, d].
    Unimolecular CSR by reactant species: ``uni_start`` [n_s + 1], ``uni_reac``, ``uni_p`` (the
    step probability of each reaction, ``(1 - exp(-K dt)) k_r / K``).
    Bimolecular CSR by ``robot * n_s + stationary`` species: ``pair_start`` [n_s^2 + 1],
    ``pair_reac``, ``pair_coef`` (``k m dt / V_e`` for the policy, ``k m dt (2 pi sigma^2)^(-d/2)``
    for the shortcut, to be multiplied by ``exp(-r^2 / (2 sigma^2))``); ``coef_max`` float64
    [n_s], the most one candidate can add to a robot species' step probability.
    Outcomes per reaction: ``new_mobile``, ``new_static`` int64 [n_r] (-1: consumed) and created
    products in CSR ``created_start`` [n_r + 1], ``created``; ``static_of`` int64 [n_r] the
    stationary reactant (-1 if none) and ``k`` float64 [n_r] the rate constants.
    Rates that depend on position and time: ``rates`` (their programs; ``k`` holds their
    largest values), ``uni_var`` bool [n_s] (the species' switch probabilities are computed per
    element and step; its ``uni_p`` entries are unused), ``pair_var`` bool [n_s] (the robot
    species' ``pair_coef`` entries are per unit k; ``coef_max`` holds the bound from the
    largest k, checked like a constant k).
    """

    dim: int
    dt: float
    mass: float
    shortcut: bool
    mobile: np.ndarray
    motion_id: np.ndarray
    sigma: np.ndarray
    vdt: np.ndarray
    radius: np.ndarray
    inv_2s2: np.ndarray
    mot_uniform: np.ndarray
    ops: np.ndarray
    args: np.ndarray
    consts: np.ndarray
    lengths: np.ndarray
    stack_size: int
    uni_start: np.ndarray
    uni_reac: np.ndarray
    uni_p: np.ndarray
    pair_start: np.ndarray
    pair_reac: np.ndarray
    pair_coef: np.ndarray
    coef_max: np.ndarray
    new_mobile: np.ndarray
    new_static: np.ndarray
    new_partner: np.ndarray
    created_start: np.ndarray
    created: np.ndarray
    static_of: np.ndarray
    k: np.ndarray
    rates: RatePrograms
    uni_var: np.ndarray
    pair_var: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    kind_lo: np.ndarray
    kind_hi: np.ndarray
    any_periodic: bool
    static_unimolecular: bool
    max_radius: float
    captured: float
    r_e: tuple[float, ...]
    pairs: PairPlan | None = None  # robot-robot reactions (adrswarm.micro.interactions), None: none

    @property
    def n_species(self) -> int:
        return len(self.mobile)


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

    motion_names = list(scenario.motions)
    motion_id = np.full(n_s, -1, dtype=np.int64)
    sigma = np.zeros(n_s)
    vdt = np.zeros((n_s, d))
    for s in range(n_s):
        spec = scenario.species[s]
        if spec.motion is None:
            continue
        motion = scenario.motions[spec.motion]
        motion_id[s] = motion_names.index(spec.motion)
        sigma[s] = math.sqrt(2.0 * motion.D * dt)
        if motion.field.is_uniform:
            vdt[s] = motion.field.vector * dt
    n_m = max(1, len(motion_names))
    programs = [scenario.motions[n].field.compile() for n in motion_names]
    n_ops = max([p.ops.shape[1] for p in programs] + [1])
    n_consts = max([p.consts.shape[1] for p in programs] + [1])
    ops = np.zeros((n_m, d, n_ops), dtype=np.int64)
    args = np.zeros((n_m, d, n_ops), dtype=np.int64)
    consts = np.zeros((n_m, d, n_consts))
    lengths = np.zeros((n_m, d), dtype=np.int64)
    mot_uniform = np.ones(n_m, dtype=np.bool_)
    for i, p in enumerate(programs):
        ops[i, :, : p.ops.shape[1]] = p.ops
        args[i, :, : p.args.shape[1]] = p.args
        consts[i, :, : p.consts.shape[1]] = p.consts
        lengths[i] = p.lengths
        mot_uniform[i] = p.uniform

    uni: list[list[int]] = [[] for _ in range(n_s)]
    pairs: dict[tuple[int, int], list[int]] = {}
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
            pairs.setdefault((a, b), []).append(r)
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
    pair_var = np.zeros(n_s, dtype=np.bool_)
    for (a, _b), rs in pairs.items():
        pair_var[a] |= any(var[r] for r in rs)
    uni_start = np.zeros(n_s + 1, dtype=np.int64)
    uni_reac, uni_p = [], []
    for s in range(n_s):
        ks = np.array([net.k[r] for r in uni[s]])
        total = float(ks.sum()) if len(ks) else 0.0
        for r, k in zip(uni[s], ks):
            uni_reac.append(r)
            uni_p.append(-math.expm1(-total * dt) * k / total if total > 0 else 0.0)
        uni_start[s + 1] = len(uni_reac)

    shortcut = options.encounter == "shortcut"
    radius = np.zeros(n_s)
    coef = np.zeros(n_r)
    per_k = np.zeros(n_r)  # coef per unit k
    r_e_used = []
    for (a, _b), rs in sorted(pairs.items()):
        if shortcut:
            if sigma[a] <= 0:
                problems.append(
                    f"species {names[a]!r} has D = 0, so the shortcut's radius r_sim * sigma is 0 for "
                    f"reactions[{rs[0]}]: give its motion D > 0, or use encounter='policy' with r_e > 0"
                )
                continue
            radius[a] = options.r_sim * sigma[a]
            norm = (2.0 * math.pi * sigma[a] ** 2) ** (-d / 2)
        else:
            r_e = options.r_e if options.r_e is not None else sigma[a]
            if r_e <= 0:
                problems.append(
                    f"species {names[a]!r} has D = 0, so the default sensing radius r_e = sigma is 0 for "
                    f"reactions[{rs[0]}]: set the option r_e > 0 [length]"
                )
                continue
            radius[a] = r_e
            norm = 1.0 / ball_volume(r_e, d)
            r_e_used.append(r_e)
        for r in rs:
            per_k[r] = m * dt * norm
            coef[r] = net.k[r] * per_k[r]
            if coef[r] > 1.0:
                problems.append(coarse_step_problem(scenario, r, coef[r], shortcut, variable=bool(var[r])))
    pair_start = np.zeros(n_s * n_s + 1, dtype=np.int64)
    pair_reac = []
    for key in range(n_s * n_s):
        pair_reac.extend(pairs.get((key // n_s, key % n_s), []))
        pair_start[key + 1] = len(pair_reac)
    pair_reac = np.array(pair_reac, dtype=np.int64)
    # Largest probability one candidate can add for a robot of each species (all its reactions).
    coef_max = np.zeros(n_s)
    for (a, _b), rs in pairs.items():
        coef_max[a] = max(coef_max[a], float(sum(coef[r] for r in rs)))
    # a variable rate's coefficient per unit k: the kernel multiplies by k where the robot is
    unit = np.where(var, per_k, coef)

    from adrswarm.micro.interactions import plan_pairs  # it reads this module's messages

    pair_plan, pair_problems = plan_pairs(scenario, options, robot_pairs, sigma)
    problems += pair_problems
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
    with np.errstate(divide="ignore"):
        inv_2s2 = np.where(sigma > 0, 1.0 / (2.0 * sigma**2), 0.0)
    return Plan(
        dim=d,
        dt=dt,
        mass=m,
        shortcut=shortcut,
        mobile=mobile,
        motion_id=motion_id,
        sigma=sigma,
        vdt=vdt,
        radius=radius,
        inv_2s2=inv_2s2,
        mot_uniform=mot_uniform,
        ops=ops,
        args=args,
        consts=consts,
        lengths=lengths,
        stack_size=int(n_ops) + 1,
        uni_start=uni_start,
        uni_reac=np.array(uni_reac, dtype=np.int64),
        uni_p=np.array(uni_p, dtype=np.float64),
        pair_start=pair_start,
        pair_reac=pair_reac,
        pair_coef=unit[pair_reac] if len(pair_reac) else np.zeros(0),
        coef_max=coef_max,
        new_mobile=new_mobile,
        new_static=new_static,
        new_partner=new_partner,
        created_start=created_start,
        created=np.array(flat_created, dtype=np.int64),
        static_of=np.where(net.order == 2, net.reactants[:, 1], -1).astype(np.int64),
        k=net.k.astype(np.float64),
        rates=rate_programs(net),
        uni_var=uni_var,
        pair_var=pair_var,
        lower=np.asarray(scenario.domain.lower, dtype=np.float64),
        upper=np.asarray(scenario.domain.upper, dtype=np.float64),
        kind_lo=kind_lo,
        kind_hi=kind_hi,
        any_periodic=bool(np.any(kind_lo == PERIODIC)),
        static_unimolecular=any(uni[s] for s in range(n_s) if not mobile[s]),
        max_radius=float(radius.max()) if n_s else 0.0,
        captured=captured_fraction(options.r_sim, d) if shortcut else 1.0,
        r_e=tuple(sorted(set(r_e_used) | set(pair_plan.r_e if pair_plan else ()))),
        pairs=pair_plan,
    )
