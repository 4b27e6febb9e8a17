r"""Reactions between two robots in the micro model (docs/model.md 2.6): ``S + C -> C + C``.

The robot of the reaction's first reactant species is the *actor*, the other the *partner*. Every
ordered pair (actor i, partner j != i) within the search radius adds ``k m dt / V_e`` (policy) or
``k m dt (2 pi s^2)^(-d/2) exp(-r^2 / (2 s^2))`` with ``s^2 = sigma_i^2 + sigma_j^2`` (shortcut, the
Gaussian of the two robots' relative step) to the actor's step probability. For ``A + A`` both
orders of a pair count, so the event rate per unit volume is ``k x_A^2``: the macro model's
``k x_A x_B`` with ``B = A`` (network.py), whose stoichiometry removes two A per event.

One step with robot pairs (``advance``): phases 1 and 2 of :func:`adrswarm.micro.compiled.choose`
(robots move and choose unimolecular or stationary reactions with their one uniform ``u``), then

2b. the cell list of the active robots of partner species is rebuilt from their new positions
    (a counting sort, :func:`build_robot_cells`), and each actor, in parallel, adds its pair
    probabilities from the top of the unit interval: the pair whose interval ``[1 - cum, 1)``
    first contains ``u`` is chosen. Bottom (unimolecular, stationary) and top intervals are
    disjoint while the robot's total probability is <= 1, so one draw still chooses at most one
    reaction; a draw in both, or pair probabilities above 1, raises the probability error;
3a. pairs resolved sequentially in increasing actor index (:func:`resolve_pairs`, see
    :data:`PAIR_RULE`), then 3b. the stationary choices left (:func:`adrswarm.micro.compiled.resolve`).

Every phase reads only the state the previous one left, so results do not depend on threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from adrswarm._jit import jit, prange
from adrswarm.micro.compiled import (
    ACTIVE,
    CONSUMED,
    ERR_PROBABILITY,
    LEFT,
    add_noise,
    axis_cell,
    choose,
    create_products,
    image_axis,
    load_point,
    resolve,
    settle,
    store_point,
)
from adrswarm.micro.limits import coarse_step_problem
from adrswarm.micro.random import next_uniform, step_key, stream_start
from adrswarm.numerics import PERIODIC, ball_volume

__all__ = ["PairPlan", "RobotPairs", "PairCells", "PAIR_RULE", "plan_pairs", "pair_arguments", "advance"]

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


class RobotPairs(NamedTuple):
    """The robot-robot reactions as the kernels read them (n_s species): CSR by ``actor * n_s +
    partner`` key ``key_start`` int64 [n_s^2 + 1] of ``key_reac``, ``key_coef`` (the probability
    factor of one pair); per key the squared search radius ``key_r2`` and the shortcut's ``key_g``
    = 1 / (2 s^2) (0: the policy's step function) [1/length^2]; per actor species
    ``actor_radius`` [length] (0: not an actor) and ``coef_max`` (the most one candidate adds);
    ``listed`` bool [n_s], the partner species (kept in the cell list); ``new_partner`` int64
    [n_r] the partner's new species (-1: consumed)."""

    key_start: np.ndarray
    key_reac: np.ndarray
    key_coef: np.ndarray
    key_r2: np.ndarray
    key_g: np.ndarray
    actor_radius: np.ndarray
    coef_max: np.ndarray
    listed: np.ndarray
    new_partner: np.ndarray


@dataclass(frozen=True)
class PairPlan:
    """The robot-robot reactions of a plan: the kernel ``arrays``, the largest search radius
    ``max_radius`` [length] and the policy's sensing radii ``r_e`` [length]."""

    arrays: RobotPairs
    max_radius: float
    r_e: tuple[float, ...]


class PairCells(NamedTuple):
    """The robots' cell list, rebuilt every step, and per-step pair scratch (n robots).

    ``lower`` [d], ``inv_size`` 1 / cell edge [1/length], ``shape`` int64 [d]; ``starts`` int64
    [n_cells + 1] and ``order`` int32 [n] as in :mod:`adrswarm.neighbors` (robots of a cell in
    increasing index); ``pair_choice`` int32 [n] (reaction, -1 none), ``partner`` int32 [n],
    ``busy`` uint8 [n] (took part in a pair this step).
    """

    lower: np.ndarray
    inv_size: float
    shape: np.ndarray
    starts: np.ndarray
    order: np.ndarray
    pair_choice: np.ndarray
    partner: np.ndarray
    busy: np.ndarray


def plan_pairs(scenario, options, pairs: dict, new_partner: np.ndarray, sigma: np.ndarray):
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
    key_r2 = np.zeros(n_s * n_s)
    key_g = np.zeros(n_s * n_s)
    actor_radius = np.zeros(n_s)
    listed = np.zeros(n_s, dtype=np.bool_)
    r_e_used = []
    for (a, b), rs in sorted(pairs.items()):
        eq = scenario.reactions[rs[0]].reaction.equation
        if shortcut:
            s2 = sigma[a] ** 2 + sigma[b] ** 2
            if s2 <= 0:
                problems.append(
                    f"reactions[{rs[0]}] ({eq!r}): both robots have D = 0, so the shortcut's radius "
                    "r_sim * sqrt(sigma_a^2 + sigma_b^2) is 0; give a motion D > 0, or use encounter='policy'"
                )
                continue
            radius = options.r_sim * math.sqrt(s2)
            norm = (2.0 * math.pi * s2) ** (-d / 2)
            key_g[a * n_s + b] = 1.0 / (2.0 * s2)
        else:
            radius = options.r_e if options.r_e is not None else sigma[a]
            if radius <= 0:
                problems.append(
                    f"species {names[a]!r} has D = 0, so the default sensing radius r_e = sigma is 0 for "
                    f"reactions[{rs[0]}] ({eq!r}): set the option r_e > 0 [length]"
                )
                continue
            norm = 1.0 / ball_volume(radius, d)
            r_e_used.append(radius)
        key_r2[a * n_s + b] = radius**2
        actor_radius[a] = max(actor_radius[a], radius)
        listed[b] = True
        for r in rs:
            coef[r] = net.k[r] * m * dt * norm
            if coef[r] > 1.0:
                problems.append(coarse_step_problem(scenario, r, coef[r], shortcut, "two robots at distance 0 give",
                                                    "s"))
    if problems:
        return None, problems
    key_start = np.zeros(n_s * n_s + 1, dtype=np.int64)
    key_reac: list[int] = []
    for key in range(n_s * n_s):
        key_reac.extend(pairs.get((key // n_s, key % n_s), []))
        key_start[key + 1] = len(key_reac)
    coef_max = np.zeros(n_s)
    for (a, _b), rs in pairs.items():
        coef_max[a] = max(coef_max[a], float(sum(coef[r] for r in rs)))
    key_reac = np.array(key_reac, dtype=np.int64)
    arrays = RobotPairs(
        key_start=key_start, key_reac=key_reac, key_coef=coef[key_reac], key_r2=key_r2, key_g=key_g,
        actor_radius=actor_radius, coef_max=coef_max, listed=listed, new_partner=new_partner.astype(np.int64),
    )
    return PairPlan(arrays=arrays, max_radius=float(actor_radius.max()), r_e=tuple(sorted(set(r_e_used)))), []


def pair_arguments(pairs: PairPlan, plan, n_robots: int) -> tuple[RobotPairs, PairCells]:
    """Kernel tuples and scratch of a run with robot pairs (built once per run)."""
    d = plan.dim
    extent = plan.upper - plan.lower
    max_cells = max(MIN_CELLS, CELLS_PER_ROBOT * n_robots)
    # 1e-6 wider than the radius, as in state.build_cells: a neighbour within the radius stays in
    # the 3^d cells around the actor's whatever the rounding of the cell index.
    size = max(pairs.max_radius * (1.0 + 1e-6), (float(np.prod(extent)) / max_cells) ** (1.0 / d))
    shape = np.maximum(1, np.ceil(extent / size).astype(np.int64))
    cells = PairCells(
        lower=np.ascontiguousarray(plan.lower, dtype=np.float64),
        inv_size=1.0 / size,
        shape=shape,
        starts=np.zeros(int(np.prod(shape)) + 1, dtype=np.int64),
        order=np.zeros(n_robots, dtype=np.int32),
        pair_choice=np.full(n_robots, -1, dtype=np.int32),
        partner=np.full(n_robots, -1, dtype=np.int32),
        busy=np.zeros(n_robots, dtype=np.uint8),
    )
    return pairs.arrays, cells


@jit(inline=True)
def robot_cell(d, x0, x1, x2, lower, inv_size, shape):
    """Flat cell (axis 0 fastest) of point x in the robot cell list, clipped to the grid."""
    flat = axis_cell(x0, lower[0], inv_size, shape[0])
    if d > 1:
        flat += shape[0] * axis_cell(x1, lower[1], inv_size, shape[1])
    if d > 2:
        flat += shape[0] * shape[1] * axis_cell(x2, lower[2], inv_size, shape[2])
    return flat


@jit
def build_robot_cells(pos, spc, status, listed, cells):
    """Counting sort of the active robots of listed species into ``cells.starts``/``cells.order``
    (robots of a cell in increasing index); two passes over the robots and one over the cells."""
    lower, inv_size, shape, starts, order = cells.lower, cells.inv_size, cells.shape, cells.starts, cells.order
    d = pos.shape[1]
    n_cells = starts.shape[0] - 1
    for c in range(n_cells + 1):
        starts[c] = 0
    for i in range(pos.shape[0]):
        if status[i] == ACTIVE and listed[spc[i]]:
            x0, x1, x2 = load_point(pos, i, d)
            starts[robot_cell(d, x0, x1, x2, lower, inv_size, shape)] += 1
    total = 0
    for c in range(n_cells):
        total += starts[c]
        starts[c] = total  # the end of cell c; the fill below walks it back to its start
    starts[n_cells] = total
    for i in range(pos.shape[0] - 1, -1, -1):
        if status[i] == ACTIVE and listed[spc[i]]:
            x0, x1, x2 = load_point(pos, i, d)
            c = robot_cell(d, x0, x1, x2, lower, inv_size, shape)
            starts[c] -= 1
            order[starts[c]] = i


@jit(inline=True)
def neighbour_cell(m, d, c0, c1, c2, shape):
    """Flat index of neighbour m (base-3 offsets, axis 0 first) of cell (c0, c1, c2); -1 outside."""
    k0 = c0 + m % 3 - 1
    if k0 < 0 or k0 >= shape[0]:
        return -1
    flat = k0
    if d > 1:
        k1 = c1 + (m // 3) % 3 - 1
        if k1 < 0 or k1 >= shape[1]:
            return -1
        flat += shape[0] * k1
    if d > 2:
        k2 = c2 + m // 9 - 1
        if k2 < 0 or k2 >= shape[2]:
            return -1
        flat += shape[0] * shape[1] * k2
    return flat


@jit(inline=True)
def pair_search(i, s, d, x0, x1, x2, v, count_only, pos, spc, key_start, key_reac, key_coef, key_r2, key_g, r,
                n_s, lower_c, inv_size, shape, starts, order, lower, upper, kind_lo, any_periodic):
    """Visit the partners of actor i (species s) at x: ``(candidates, cum, reaction, partner)``.

    Candidates (robots in the cells searched) are counted when ``count_only``; otherwise the
    probability of every (partner, reaction) within its radius is added to cum in a fixed order
    (periodic image, neighbour cell, robot index, reaction order) and the first whose cumulative
    sum exceeds v is chosen. Arrays as in :class:`RobotPairs`, :class:`PairCells` and the box;
    r is the actor's search radius, n_s the number of species.
    """
    n_img = 3**d if any_periodic else 1
    n_cand = 0
    cum = 0.0
    r_sel = -1
    j_sel = -1
    for img in range(n_img):
        y0, ok = image_axis(img % 3, x0, r, lower[0], upper[0], kind_lo[0] == PERIODIC)
        y1, y2 = x1, x2
        if ok and d > 1:
            y1, ok = image_axis((img // 3) % 3, x1, r, lower[1], upper[1], kind_lo[1] == PERIODIC)
        if ok and d > 2:
            y2, ok = image_axis(img // 9, x2, r, lower[2], upper[2], kind_lo[2] == PERIODIC)
        if not ok:
            continue
        c0 = axis_cell(y0, lower_c[0], inv_size, shape[0])
        c1 = axis_cell(y1, lower_c[1], inv_size, shape[1]) if d > 1 else 0
        c2 = axis_cell(y2, lower_c[2], inv_size, shape[2]) if d > 2 else 0
        for m in range(3**d):
            c = neighbour_cell(m, d, c0, c1, c2, shape)
            if c < 0:
                continue
            if count_only:
                n_cand += starts[c + 1] - starts[c]
                continue
            for p in range(starts[c], starts[c + 1]):
                j = order[p]
                if j == i:
                    continue
                key = s * n_s + np.int64(spc[j])
                if key_start[key] == key_start[key + 1]:
                    continue
                diff = pos[j, 0] - y0
                dist2 = diff * diff
                if d > 1:
                    diff = pos[j, 1] - y1
                    dist2 += diff * diff
                if d > 2:
                    diff = pos[j, 2] - y2
                    dist2 += diff * diff
                if dist2 >= key_r2[key]:
                    continue
                g = key_g[key]
                w = math.exp(-dist2 * g) if g > 0.0 else 1.0
                for e in range(key_start[key], key_start[key + 1]):
                    cum += key_coef[e] * w
                    if r_sel < 0 and v < cum:
                        r_sel = key_reac[e]
                        j_sel = j
    return n_cand, cum, r_sel, j_sel


@jit(parallel=True)
def choose_pairs_range(lo, hi, step, key, pos, spc, status, choice, pairs, cells, box, any_periodic, err,
                       err_value):
    """Phase 2b for actors ``lo .. hi - 1`` in the calling thread (``parallel=True`` for the
    same reason as :func:`adrswarm.micro.compiled.robot_range`)."""
    # Tuples are unpacked once here, not per robot (see compiled.robot_range).
    d = pos.shape[1]
    kstep = step_key(key, step)
    key_start, key_reac, key_coef, key_r2, key_g = pairs.key_start, pairs.key_reac, pairs.key_coef, pairs.key_r2, \
        pairs.key_g
    actor_radius, coef_max = pairs.actor_radius, pairs.coef_max
    n_s = actor_radius.shape[0]
    lower_c, inv_size, shape, starts, order = cells.lower, cells.inv_size, cells.shape, cells.starts, cells.order
    pair_choice, partner = cells.pair_choice, cells.partner
    lower, upper, kind_lo = box.lower, box.upper, box.kind_lo
    for i in range(lo, hi):
        pair_choice[i] = -1
        if status[i] != ACTIVE:
            continue
        s = np.int64(spc[i])
        if actor_radius[s] <= 0.0:
            continue
        u, _ = next_uniform(stream_start(kstep, i))  # the robot's one uniform (phase 2 drew it first)
        v = 1.0 - u
        x0, x1, x2 = load_point(pos, i, d)
        r = actor_radius[s]
        n_cand, _, _, _ = pair_search(i, s, d, x0, x1, x2, v, True, pos, spc, key_start, key_reac, key_coef, key_r2,
                                      key_g, r, n_s, lower_c, inv_size, shape, starts, order, lower, upper, kind_lo,
                                      any_periodic)
        # Most actors draw v above this bound on their pair probabilities: nothing can be chosen
        # and the pairs alone stay <= 1, so they are not visited (same outcome as visiting them).
        if v >= n_cand * coef_max[s]:
            continue
        _, cum, r_sel, j_sel = pair_search(i, s, d, x0, x1, x2, v, False, pos, spc, key_start, key_reac, key_coef,
                                           key_r2, key_g, r, n_s, lower_c, inv_size, shape, starts, order, lower, upper,
                                           kind_lo, any_periodic)
        if cum > 1.0 or (r_sel >= 0 and choice[i] >= 0):
            # Pairs above 1, or u in both the bottom and the top interval: the total exceeds 1
            # (reported: cum, or u + cum, a lower bound on the total).
            err[0] = ERR_PROBABILITY
            err[1] = i
            err[2] = step
            err_value[0] = cum if cum > 1.0 else u + cum
        pair_choice[i] = r_sel
        partner[i] = j_sel


@jit(parallel=True)
def choose_pairs_parallel(step, key, pos, spc, status, choice, pairs, cells, box, any_periodic, chunk, err,
                          err_value):
    """Phase 2b over chunks of ``chunk`` actors in parallel (the partition does not change results)."""
    n = pos.shape[0]
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        choose_pairs_range(c * chunk, min(n, (c + 1) * chunk), step, key, pos, spc, status, choice, pairs, cells,
                           box, any_periodic, err, err_value)


@jit
def resolve_pairs(step, key, robots, pairs, cells, outcome, grid, created_counts, box, sigma, shortcut):
    """Phase 3a: apply the chosen pairs in increasing actor index (:data:`PAIR_RULE`); returns
    the conflicts met (pairs that did not fire because a robot had already reacted).

    The actor becomes the reaction's mobile product, the partner its own (``new_partner``; -1:
    consumed), created products appear at the actor. A partner that had chosen a reaction of its
    own drops it; under the shortcut, where such a robot has not taken its diffusive step yet,
    it takes it now (the normals after its one uniform), as in a conflict of ``resolve``.
    """
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    pair_choice, partner, busy = cells.pair_choice, cells.partner, cells.busy
    new_mobile, new_partner = outcome.new_mobile, pairs.new_partner
    kstep = step_key(key, step)
    d = pos.shape[1]
    for i in range(busy.shape[0]):
        busy[i] = 0
    conflicts = 0
    for i in range(pos.shape[0]):
        r = pair_choice[i]
        if r < 0:
            continue
        j = partner[i]
        if busy[i] or busy[j]:
            conflicts += 1
            continue
        busy[i] = 1
        busy[j] = 1
        if choice[j] >= 0:
            if shortcut and target[j] >= 0:
                x0, x1, x2 = load_point(pos, j, d)
                p0, p1 = x0, x1
                _, st = next_uniform(stream_start(kstep, j))
                x0, x1, x2, st = add_noise(d, x0, x1, x2, sigma[spc[j]], st)
                x0, x1, x2, inside = settle(d, p0, p1, x0, x1, x2, box)
                if not inside:
                    status[j] = LEFT
                store_point(pos, j, d, x0, x1, x2)
            choice[j] = -1
        create_products(r, pos[i], outcome, grid, created_counts)
        if new_mobile[r] < 0:
            status[i] = CONSUMED
        else:
            spc[i] = new_mobile[r]
        if new_partner[r] < 0:
            status[j] = CONSUMED
        else:
            spc[j] = new_partner[r]
    return conflicts


@jit
def advance(first_step, n_steps, key, robots, stationary, motion, reactions, uni, outcome, cells, box, grid,
            created_counts, settings, errors, pairs, pair_cells):
    """:func:`adrswarm.micro.compiled.advance` with robot pairs (phases 2b and 3a of the module
    docstring); the same arguments plus ``pairs`` (:class:`RobotPairs`) and ``pair_cells``
    (:class:`PairCells`). Returns the conflicts met (pairs and stationary)."""
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    err, err_value = errors.code, errors.value
    shortcut, sigma = settings.shortcut, motion.sigma
    conflicts = 0
    for step in range(first_step, first_step + n_steps):
        choose(step, key, robots, stationary, motion, reactions, uni, outcome, cells, box, grid, created_counts,
               settings, errors)
        if err[0] != 0:
            return conflicts
        build_robot_cells(pos, spc, status, pairs.listed, pair_cells)
        if settings.parallel:
            choose_pairs_parallel(step, key, pos, spc, status, choice, pairs, pair_cells, box, settings.any_periodic,
                                  settings.chunk, err, err_value)
        else:
            choose_pairs_range(0, pos.shape[0], step, key, pos, spc, status, choice, pairs, pair_cells, box,
                               settings.any_periodic, err, err_value)
        if err[0] != 0:
            return conflicts
        conflicts += resolve_pairs(step, key, robots, pairs, pair_cells, outcome, grid, created_counts, box, sigma,
                                   shortcut)
        conflicts += resolve(step, key, pos, spc, status, choice, target, stationary.sspc, stationary.spos, outcome,
                             reactions, grid, created_counts, box, sigma, shortcut)
    return conflicts
