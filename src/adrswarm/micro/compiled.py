r"""The micro model's numba-compiled code: one time step of every element, and binning.

Kernel contract (arrays only; nothing here imports the friendly API)
--------------------------------------------------------------------
Robot state, structure of arrays over n robots: ``pos`` float64 [n, d] [length], ``spc`` int8
[n] species index, ``status`` uint8 [n] (ACTIVE, LEFT through an open side, CONSUMED by a
reaction), and per-step scratch ``choice`` int32 [n] (reaction chosen, -1 none) and ``target``
int32 [n] (stationary element chosen, -1 for a unimolecular switch).
Stationary state over n_st elements: ``spos`` float64 [n_st, d], ``sspc`` int8 [n_st] (-1:
consumed), in the cell list of :mod:`adrswarm.neighbors` built once, with each cell's
neighbourhood listed by ``stencil_lists``. Created inert products: ``created_counts`` int64
[n_s, n_cells] on the output grid.

One step (``advance``), in this order:

1. stationary unimolecular switches (sequential, only if the network has any);
2. robots in parallel chunks (runs of fewer than 20 000 robots stay serial; see the
   simulator), each chunk in blocks of ``BLOCK`` robots: the block's non-uniform velocities are
   evaluated first (``field_block``: one pass of the velocity block program per instruction
   over the block), then each robot reads only its own state, its velocity and the stationary
   species, draws its random numbers from its own counter-based stream
   (:mod:`adrswarm.micro.random`, draw order: one uniform, then the normals), moves and chooses
   at most one reaction (unimolecular, or with a stationary element: :func:`encounters`);
2b. only with reactions between two robots (docs/model.md 2.6, :mod:`adrswarm.micro.interactions`):
   the cell list of the robots of partner species is rebuilt from their new positions, and each
   actor, in parallel, adds its pair probabilities from the top of the unit interval with the
   same uniform ``u`` (:func:`pair_search`): the pair whose interval ``[1 - cum, 1)`` first
   contains ``u`` is chosen, so one draw still chooses at most one reaction;
3. choices resolved sequentially in increasing robot index: first the robot pairs
   (:func:`resolve_pairs`), then the rest (:func:`resolve`). **Conflict rule:** a later robot
   sees the species an earlier robot left its chosen element in (details in ``resolve``), so no
   result depends on the number of threads.

Both searches (stationary elements and robot partners) visit their candidates with one
function, :func:`visit_candidates`, over :class:`Candidates`: reactions by ``actor * n_s +
partner`` species index, with a squared radius and a Gaussian weight per such index.

Features a scenario does not use cost neither compile time nor time per step: their argument
is ``None`` (``fields``: every velocity uniform; ``rates``: every k constant; ``static_uni``: no
stationary element switches spontaneously; ``deferred``: the policy's order of a step, not the
shortcut's; ``pairs`` and ``pair_cells``: no robot-robot reaction; ``walls``: no obstacle,
outline or map), and numba removes the
branches under ``x is not None`` when it compiles for a None argument, so each scenario
compiles the one specialisation it uses.

Kernel arguments are grouped in named tuples (below), built by :func:`adrswarm.micro.plan.make_plan`.
Errors inside kernels are not raised: ``Errors.code`` int64 [3] gets ``(code, robot, step)``
and ``Errors.value`` float64 [1] the offending total probability; the caller raises.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from adrswarm._jit import jit, prange
from adrswarm.environment.compiled import near_walls, near_walls3, wall_step, wall_step3
from adrswarm.expression import N_AXES
from adrswarm.interpreter import eval_block, eval_program
from adrswarm.micro.random import mix64, next_normal, next_uniform, step_key, stream_start
from adrswarm.numerics import OPEN, PERIODIC, REFLECTING
from adrswarm.rates import rate_at, rate_of

ACTIVE, LEFT, CONSUMED = 0, 1, 2
BLOCK = 256  # robots whose non-uniform velocities are evaluated together (field_block)
ERR_PROBABILITY = 1


class Robots(NamedTuple):
    """The robots' state (see the module docstring for shapes)."""

    pos: np.ndarray
    spc: np.ndarray
    status: np.ndarray
    choice: np.ndarray
    target: np.ndarray


class Stationary(NamedTuple):
    """Stationary elements: species ``sspc`` int8 [n_st] (-1 consumed), positions ``spos`` [n_st, d]."""

    sspc: np.ndarray
    spos: np.ndarray


class Motion(NamedTuple):
    """Per robot species (n_s): motion index ``motion_id`` int64 (-1 stationary), ``sigma`` =
    sqrt(2 D dt) [length], drift of a uniform motion ``vdt`` = v dt float64 [n_s, d] [length];
    per motion: ``mot_uniform`` bool [n_m]; the step ``dt`` [time]. A D that varies in space
    (docs/model.md 1.2): ``noise_var`` bool [n_s] marks the species whose sigma is
    ``sqrt(2 D(q, t) dt)`` at the step's start (Ito), D the postfix program of row s of
    ``noise_ops``, ``noise_args`` int64 [n_s, L], ``noise_consts`` float64 [n_s, C],
    ``noise_lengths`` int64 [n_s] (:func:`adrswarm.expression.padded_programs`)."""

    motion_id: np.ndarray
    sigma: np.ndarray
    vdt: np.ndarray
    mot_uniform: np.ndarray
    dt: float
    noise_var: np.ndarray
    noise_ops: np.ndarray
    noise_args: np.ndarray
    noise_consts: np.ndarray
    noise_lengths: np.ndarray


class Fields(NamedTuple):
    """The velocities of the non-uniform motions as one block program
    (:class:`adrswarm.expression.BlockProgram` ``code``, ``start``, ``consts``, ``reads``: motion
    m's component a is its expression N_AXES m + a), ``rows`` of its register file, and
    ``n_fields`` the number of non-uniform motions (> 0; None instead of a Fields when 0)."""

    code: np.ndarray
    start: np.ndarray
    consts: np.ndarray
    reads: np.ndarray
    rows: int
    n_fields: int


class Candidates(NamedTuple):
    """Reactions of an actor (robot) with a partner (stationary element or robot), by the
    species index ``ab = actor * n_s + partner``: CSR ``start`` int64 [n_s^2 + 1] of ``reac``
    int64 and ``coef`` float64 (the probability one partner at distance 0 adds; for a rate
    that depends on position, per unit k); per ab the squared search radius ``r2``
    [length^2] and the Gaussian weight's ``g`` = 1 / (2 s^2) [1/length^2] (0: a step function,
    the policy's); per actor species the search ``radius`` [length] (0: no such reaction)
    and ``coef_max``, the most one partner can add (from the largest k)."""

    start: np.ndarray
    reac: np.ndarray
    coef: np.ndarray
    r2: np.ndarray
    g: np.ndarray
    radius: np.ndarray
    coef_max: np.ndarray


class Switches(NamedTuple):
    """Unimolecular reactions per species: ``uni_start`` [n_s + 1] ranges of ``uni_reac`` and
    ``uni_p`` (the step probability of each reaction, ``(1 - exp(-K dt)) k_r / K``)."""

    uni_start: np.ndarray
    uni_reac: np.ndarray
    uni_p: np.ndarray


class Rates(NamedTuple):
    """Rates that depend on position and time (None instead when every k is constant): the
    fields of :class:`adrswarm.rates.RatePrograms` (flat: parallel loop bodies take no nested
    tuples), ``uni_var`` bool [n_s] a species with such a unimolecular reaction (its switch
    probabilities are computed per element and step instead of read from ``uni_p``),
    ``enc_var`` bool [n_s] a robot species with such an encounter with a stationary element
    (its ``Candidates.coef`` entries are then per unit k)."""

    uni_var: np.ndarray
    enc_var: np.ndarray
    k: np.ndarray
    var: np.ndarray
    ops: np.ndarray
    args: np.ndarray
    consts: np.ndarray
    lengths: np.ndarray
    stack: int


class Outcomes(NamedTuple):
    """What each reaction does (n_r): the robot's new species ``new_mobile``, the stationary
    reactant's ``new_static``, the partner robot's ``new_partner`` (all int64, -1: consumed),
    created inert products (``created_start`` ranges of ``created``), the stationary partner's
    species ``static_of`` (-1 none), the rate constants ``k`` (their largest value for a rate
    that depends on position) and the step ``dt`` [time] (such rates are read mid-step)."""

    new_mobile: np.ndarray
    new_static: np.ndarray
    new_partner: np.ndarray
    created_start: np.ndarray
    created: np.ndarray
    static_of: np.ndarray
    k: np.ndarray
    dt: float


class Box(NamedTuple):
    """The domain: ``lower``, ``upper`` [d] and the boundary codes of each side (the obstacles'
    walls are their own argument, :class:`adrswarm.environment.arrays.Walls` or None)."""

    lower: np.ndarray
    upper: np.ndarray
    kind_lo: np.ndarray
    kind_hi: np.ndarray


class OutputGrid(NamedTuple):
    """The output grid: ``lower`` [d], ``spacing`` [d], ``cells`` int64 [d]."""

    lower: np.ndarray
    spacing: np.ndarray
    cells: np.ndarray


class StationaryCells(NamedTuple):
    """The stationary elements' cell list: positions, lower corner, cell size, shape, and each
    cell's 3^d neighbourhood (``nb_start`` ranges of ``nb_list``)."""

    spos: np.ndarray
    lower: np.ndarray
    cell_size: float
    shape: np.ndarray
    nb_start: np.ndarray
    nb_list: np.ndarray


class PairCells(NamedTuple):
    """The cell list of the robots of partner species, rebuilt every step, and per-step pair
    scratch (n robots): ``lower`` [d], ``inv_size`` 1 / cell edge [1/length], ``shape`` int64
    [d]; ``starts`` int64 [n_cells + 1] and ``order`` int32 [n] as in :mod:`adrswarm.neighbors`
    (robots of a cell in increasing index); ``listed`` bool [n_s] the partner species;
    ``pair_choice`` int32 [n] (reaction, -1 none), ``partner`` int32 [n], ``busy`` uint8 [n]
    (took part in a pair this step); ``actor`` bool [n_s] the actor species and ``bottom``
    float64 [n] each robot's unimolecular and stationary probability total in this step
    (phase 2 writes it, exact for actors, so phase 2b checks the whole total against 1)."""

    lower: np.ndarray
    inv_size: float
    shape: np.ndarray
    starts: np.ndarray
    order: np.ndarray
    listed: np.ndarray
    pair_choice: np.ndarray
    partner: np.ndarray
    busy: np.ndarray
    actor: np.ndarray
    bottom: np.ndarray


class Settings(NamedTuple):
    """Per-run switches of :func:`advance` (read at run time; the choices that change the code
    compiled are its None-or-array arguments)."""

    any_periodic: bool
    chunk: int
    parallel: bool


class Errors(NamedTuple):
    """Error flag ``code`` int64 [3] = (code, robot, step) and ``value`` float64 [1]."""

    code: np.ndarray
    value: np.ndarray


_STATIC_STREAM = np.uint64(0x5DEECE66DA3B1F27)


@jit(inline=True)
def fold(x, lo, hi, kind_lo, kind_hi):
    """One coordinate folded back into ``[lo, hi)`` through reflecting and periodic sides:
    ``(x', True)``; ``(x, False)`` (x unchanged) if it crosses an open side."""
    if lo <= x < hi:
        return x, True
    return _fold_outside(x, lo, hi, kind_lo, kind_hi)


@jit
def _fold_outside(x, lo, hi, kind_lo, kind_hi):
    """:func:`fold` for a coordinate outside ``[lo, hi)`` (a call: it is rare and long)."""
    x0 = x
    for _ in range(64):
        if x < lo:
            if kind_lo == OPEN:
                return x0, False
            x = 2.0 * lo - x if kind_lo == REFLECTING else lo + (x - lo) % (hi - lo)
        elif x >= hi:
            if kind_hi == OPEN:
                return x0, False
            x = 2.0 * hi - x if kind_hi == REFLECTING else lo + (x - lo) % (hi - lo)
        else:
            break
    # A point exactly on the upper side (or a pathological step) is put just inside.
    if x >= hi:
        x = np.nextafter(hi, lo)
    elif x < lo:
        x = lo
    return x, True


# The robot loop keeps a position in three scalars (x0, x1, x2) with d = 1, 2 or 3 of them in
# use, not in a small array: LLVM keeps scalars in registers, while the per-robot loads and
# stores of scratch arrays made a step 29 instead of 21 ns (Par 1, 1e6 robots, one thread).
# Branches on d are the same for every robot and cost nothing. Rare, long paths (a coordinate
# outside the box, a ziggurat rejection) are calls, not inlined: that keeps compilation short.


@jit(inline=True)
def load_point(pos, i, d):
    """``(x0, x1, x2)``: row i of pos [n, d], zeros beyond d."""
    return pos[i, 0], pos[i, 1] if d > 1 else 0.0, pos[i, 2] if d > 2 else 0.0


@jit(inline=True)
def store_point(pos, i, d, x0, x1, x2):
    """Row i of pos [n, d] = the first d of (x0, x1, x2)."""
    pos[i, 0] = x0
    if d > 1:
        pos[i, 1] = x1
    if d > 2:
        pos[i, 2] = x2


@jit(inline=True)
def fold_point(d, x0, x1, x2, lower, upper, kind_lo, kind_hi):
    """``(x0, x1, x2, inside)``: the point folded back into the box axis by axis; inside is
    False if it crossed an open side (the axes from that one on are then left as they were)."""
    x0, inside = fold(x0, lower[0], upper[0], kind_lo[0], kind_hi[0])
    if inside and d > 1:
        x1, inside = fold(x1, lower[1], upper[1], kind_lo[1], kind_hi[1])
    if inside and d > 2:
        x2, inside = fold(x2, lower[2], upper[2], kind_lo[2], kind_hi[2])
    return x0, x1, x2, inside


@jit(inline=True)
def fly(d, p0, p1, p2, x0, x1, x2, walls):
    """``(x0, x1, x2, absorbed, near)``: the flight from p to x off the walls (2-D or 3-D);
    near is False if it cannot meet a wall (it was not tested)."""
    absorbed = False
    near = near_walls3(walls, p0, p1, p2, x0, x1, x2) if d == 3 else near_walls(walls, p0, p1, x0, x1)
    if near:
        if d == 3:
            x0, x1, x2, absorbed = wall_step3(walls, p0, p1, p2, x0, x1, x2)
        else:
            x0, x1, absorbed = wall_step(walls, p0, p1, x0, x1)
    return x0, x1, x2, absorbed, near


@jit(inline=True)
def settle(d, p0, p1, p2, x0, x1, x2, lower, upper, kind_lo, kind_hi, walls):
    """``(x0, x1, x2, inside)``: the flight from p to x off the obstacles' walls (if any:
    ``walls`` None compiles no wall code; :func:`adrswarm.environment.compiled.wall_step`), then
    folded into the box; inside is False if it crossed an open side or stopped at an absorbing
    wall (both count as left)."""
    absorbed = False
    if walls is not None:
        x0, x1, x2, absorbed, _ = fly(d, p0, p1, p2, x0, x1, x2, walls)
    x0, x1, x2, inside = fold_point(d, x0, x1, x2, lower, upper, kind_lo, kind_hi)
    return x0, x1, x2, inside and not absorbed


@jit(inline=True)
def add_noise(d, x0, x1, x2, sig, st):
    """``(x + sig Z, stream)``: one normal per axis, in axis order, from stream position st."""
    for a in range(d):
        z, st = next_normal(st)
        if a == 0:
            x0 += sig * z
        elif a == 1:
            x1 += sig * z
        else:
            x2 += sig * z
    return x0, x1, x2, st


@jit
def field_block(b0, n, pos, spc, motion_id, mot_uniform, n_fields, code, code_start, consts, reads, t, regs, present):
    """Velocities of robots ``b0 .. b0 + n - 1`` under the non-uniform motions: motion m's
    component a for robot b0 + j goes to ``regs[N_AXES (1 + m) + a, j]``.

    regs : float64 [field_rows, >= n], the block's register file (rows 0 .. d-1 get the
    positions the code reads, see ``reads``; rows of axes beyond d stay 0); n_fields : number of non-uniform motions;
    present : bool [n_m] scratch. One :func:`eval_block` call per motion and block (not per
    robot) keeps the interpreter's dispatch off the per-robot cost. With one non-uniform motion
    it is evaluated for every robot of the block (lanes of other motions are unused); with
    several, only those some robot of the block follows.
    """
    d = pos.shape[1]
    for a in range(d):
        if reads[a]:
            row = regs[a]
            for j in range(n):
                row[j] = pos[b0 + j, a]
    for m in range(present.shape[0]):
        present[m] = n_fields == 1
    if n_fields > 1:
        for j in range(n):
            m = motion_id[spc[b0 + j]]
            if m >= 0:
                present[m] = True
    for m in range(present.shape[0]):
        if present[m] and not mot_uniform[m]:
            eval_block(code, code_start[N_AXES * m], code_start[N_AXES * m + N_AXES], consts, t, regs, n)


@jit(inline=True)
def uniform_drift(s, d, x0, x1, x2, vdt):
    """``x + v_s dt`` for a uniform velocity, the deterministic part of eq. (1)."""
    x0 += vdt[s, 0]
    if d > 1:
        x1 += vdt[s, 1]
    if d > 2:
        x2 += vdt[s, 2]
    return x0, x1, x2


@jit(inline=True)
def field_drift(m, d, x0, x1, x2, regs, j, dt):
    """``x + v(x, t) dt`` for non-uniform motion m, its velocity read from lane j of the block's
    register file (see :func:`field_block`)."""
    row = N_AXES + N_AXES * m
    v0 = regs[row, j]
    v1 = regs[row + 1, j] if d > 1 else 0.0
    v2 = regs[row + 2, j] if d > 2 else 0.0
    return x0 + v0 * dt, x1 + v1 * dt, x2 + v2 * dt


@jit(inline=True)
def image_axis(c, x, r, lo, hi, periodic):
    """Coordinate of image c (0: x itself, 1: shifted down, 2: up) of x on a periodic axis, and
    whether that image can have a neighbour within r."""
    if c == 0:
        return x, True
    if periodic and c == 1 and hi - x < r:
        return x - (hi - lo), True
    if periodic and c == 2 and x - lo < r:
        return x + (hi - lo), True
    return x, False


@jit(inline=True)
def image_point(img, d, x0, x1, x2, r, lower, upper, kind_lo):
    """Periodic image ``img`` (base-3 code, axis 0 first; see :func:`image_axis`) of x:
    ``(ok, y0, y1, y2)``; ok is False if that image cannot have a neighbour within r."""
    y0, ok = image_axis(img % 3, x0, r, lower[0], upper[0], kind_lo[0] == PERIODIC)
    y1, y2 = x1, x2
    if ok and d > 1:
        y1, ok = image_axis((img // 3) % 3, x1, r, lower[1], upper[1], kind_lo[1] == PERIODIC)
    if ok and d > 2:
        y2, ok = image_axis(img // 9, x2, r, lower[2], upper[2], kind_lo[2] == PERIODIC)
    return ok, y0, y1, y2


@jit(inline=True)
def axis_cell(x, lo, inv_size, n):
    """Cell index of coordinate x on an axis of n cells, clipped to the grid."""
    return min(max(int(math.floor((x - lo) * inv_size)), 0), n - 1)


@jit(inline=True)
def point_cell(d, y0, y1, y2, lower, inv_size, shape):
    """Flat cell (axis 0 fastest) of point y in a cell list of the given shape, clipped to it."""
    flat = axis_cell(y0, lower[0], inv_size, shape[0])
    if d > 1:
        flat += shape[0] * axis_cell(y1, lower[1], inv_size, shape[1])
    if d > 2:
        flat += shape[0] * shape[1] * axis_cell(y2, lower[2], inv_size, shape[2])
    return flat


@jit(inline=True)
def visit_candidates(
    p0, p1, members, skip, s, n_s, d, y0, y1, y2, cand_pos, cand_spc, start, reac, coef, r2, g, v, cum, r_sel, j_sel
):
    """Add to ``cum`` the probability of every (partner, reaction) among ``members[p0:p1]``
    within its radius of y, in list then reaction order; the first whose cumulative sum exceeds
    v is chosen. Returns ``(cum, r_sel, j_sel)``.

    The one place a partner's probability is written: ``coef[e] w`` with ``w = exp(-r^2 g)``
    (the shortcut's Gaussian) or 1 (the policy's step) for squared distance ``r^2 < r2[ab]``,
    ``ab = s n_s + partner species``. Candidates: positions cand_pos [n, d], species cand_spc
    (-1: consumed, skipped); skip is a member never visited (the actor itself, or -1);
    ``start, reac, coef, r2, g`` as in :class:`Candidates`.
    """
    for p in range(p0, p1):
        j = members[p]
        if j == skip:
            continue
        sj = np.int64(cand_spc[j])
        if sj < 0:
            continue
        ab = s * n_s + sj
        if start[ab] == start[ab + 1]:
            continue
        diff = cand_pos[j, 0] - y0
        dist2 = diff * diff
        if d > 1:
            diff = cand_pos[j, 1] - y1
            dist2 += diff * diff
        if d > 2:
            diff = cand_pos[j, 2] - y2
            dist2 += diff * diff
        if dist2 >= r2[ab]:
            continue
        w = math.exp(-dist2 * g[ab]) if g[ab] > 0.0 else 1.0
        for e in range(start[ab], start[ab + 1]):
            cum += coef[e] * w
            if r_sel < 0 and v < cum:
                r_sel = reac[e]
                j_sel = j
    return cum, r_sel, j_sel


@jit(inline=True)
def candidate_count(s, d, x0, x1, x2, clo, inv_size, cshape, nb_start, radius, lower, upper, kind_lo, any_periodic):
    """The stationary elements in the cells a robot of species s at x searches (every
    periodic image); arrays as in :func:`encounters`."""
    n_img = 3**d if any_periodic else 1
    n_cand = 0
    for img in range(n_img):
        ok, y0, y1, y2 = image_point(img, d, x0, x1, x2, radius[s], lower, upper, kind_lo)
        if ok:
            flat = point_cell(d, y0, y1, y2, clo, inv_size, cshape)
            n_cand += nb_start[flat + 1] - nb_start[flat]
    return n_cand


#: Relative margin on a bound of a robot's reaction probability built from the largest rates
#: (rounding of the plan's and the kernel's sums may differ by a few ulps).
BOUND_MARGIN = 1e-9


@jit(inline=True)
def encounters(
    s,
    d,
    x0,
    x1,
    x2,
    u,
    cum,
    r_sel,
    j_sel,
    sspc,
    spos,
    clo,
    inv_size,
    cshape,
    nb_start,
    nb_list,
    start,
    reac,
    coef,
    r2,
    g,
    radius,
    coef_max,
    lower,
    upper,
    kind_lo,
    any_periodic,
    exact,
):
    """Add to ``cum`` the probability of every (stationary element, reaction) near x; returns
    ``(r_sel, j_sel, cum)``, the first whose cumulative interval contains ``u`` selected.

    Partners are visited in a fixed order (periodic image, then the cell's stencil list, then
    reaction order; :func:`visit_candidates`). Most robots draw a ``u`` above ``cum +
    (candidates) * coef_max[s]``, a bound on the total: then nothing can be selected nor exceed
    1, so the partners are skipped (same choice as visiting them; the returned ``cum`` is then
    only known to be <= 1), unless ``exact`` (the robot's total is needed: an actor of robot
    pairs). Arrays as in :class:`StationaryCells`, :class:`Candidates` and :class:`Box`.
    """
    n_s = radius.shape[0]
    r = radius[s]
    n_img = 3**d if any_periodic else 1
    n_cand = candidate_count(
        s, d, x0, x1, x2, clo, inv_size, cshape, nb_start, radius, lower, upper, kind_lo, any_periodic
    )
    bound = cum + n_cand * coef_max[s]
    if bound <= 1.0 and (r_sel >= 0 or u >= bound) and not exact:
        return r_sel, j_sel, cum
    for img in range(n_img):
        ok, y0, y1, y2 = image_point(img, d, x0, x1, x2, r, lower, upper, kind_lo)
        if not ok:
            continue
        flat = point_cell(d, y0, y1, y2, clo, inv_size, cshape)
        cum, r_sel, j_sel = visit_candidates(
            nb_start[flat],
            nb_start[flat + 1],
            nb_list,
            -1,
            s,
            n_s,
            d,
            y0,
            y1,
            y2,
            spos,
            sspc,
            start,
            reac,
            coef,
            r2,
            g,
            u,
            cum,
            r_sel,
            j_sel,
        )
    return r_sel, j_sel, cum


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
def pair_search(
    i,
    s,
    d,
    x0,
    x1,
    x2,
    v,
    count_only,
    pos,
    spc,
    start,
    reac,
    coef,
    r2,
    g,
    r,
    n_s,
    lower_c,
    inv_size,
    shape,
    starts,
    order,
    lower,
    upper,
    kind_lo,
    any_periodic,
):
    """Visit the robot partners of actor i (species s) at x: ``(candidates, cum, reaction, partner)``.

    Candidates (robots in the cells searched) are counted when ``count_only``; otherwise
    :func:`visit_candidates` adds the probability of every (partner, reaction) in a fixed order
    (periodic image, neighbour cell, robot index, reaction order). Arrays as in
    :class:`Candidates`, :class:`PairCells` and the box; r is the actor's search radius.
    """
    n_img = 3**d if any_periodic else 1
    n_cand = 0
    cum = 0.0
    r_sel = -1
    j_sel = -1
    for img in range(n_img):
        ok, y0, y1, y2 = image_point(img, d, x0, x1, x2, r, lower, upper, kind_lo)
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
            cum, r_sel, j_sel = visit_candidates(
                starts[c],
                starts[c + 1],
                order,
                i,
                s,
                n_s,
                d,
                y0,
                y1,
                y2,
                pos,
                spc,
                start,
                reac,
                coef,
                r2,
                g,
                v,
                cum,
                r_sel,
                j_sel,
            )
    return n_cand, cum, r_sel, j_sel


@jit(inline=True)
def switch_probabilities(s, uni_start, uni_reac, rates, q, t, dt, stack, p_out):
    """The step probabilities of species s's unimolecular reactions at q [3] and t (some rate
    depends on position or time; ``rates``: :class:`Rates`): ``(1 - exp(-K dt)) k_r / K`` into
    p_out [uni entries]."""
    total = 0.0
    for e in range(uni_start[s], uni_start[s + 1]):
        p_out[e] = rate_of(
            uni_reac[e], rates.k, rates.var, rates.ops, rates.args, rates.consts, rates.lengths, q, t, stack
        )
        total += p_out[e]
    scale = -math.expm1(-total * dt) / total if total > 0.0 else 0.0
    for e in range(uni_start[s], uni_start[s + 1]):
        p_out[e] *= scale


@jit(inline=True)
def encounter_coefficients(s, n_s, start, reac, coef, rates, q, t, stack, coef_out, max_out):
    """Robot species s's encounter coefficients at q [3] and t (some rate depends on position
    or time; ``rates``: :class:`Rates`): ``coef[e] k_r(q, t)`` into coef_out, and their largest
    sum over one partner species into ``max_out[s]`` (the bound :func:`encounters` skips with)."""
    top = 0.0
    for ab in range(s * n_s, (s + 1) * n_s):
        total = 0.0
        for e in range(start[ab], start[ab + 1]):
            coef_out[e] = coef[e] * rate_of(
                reac[e], rates.k, rates.var, rates.ops, rates.args, rates.consts, rates.lengths, q, t, stack
            )
            total += coef_out[e]
        top = max(top, total)
    max_out[s] = top


@jit(parallel=True)
def robot_range(
    lo,
    hi,
    step,
    key,
    pos,
    spc,
    status,
    choice,
    target,
    sspc,
    motion,
    fields,
    reactions,
    uni,
    rates,
    cells,
    box,
    walls,
    any_periodic,
    deferred,
    pair_cells,
    err,
    err_value,
):
    """Phase 2 of a step for robots ``lo .. hi - 1``, in the calling thread (see the module docstring).

    ``fields`` (:class:`Fields`) and ``rates`` (:class:`Rates`) may be None: their code is then
    not compiled; ``pair_cells`` (:class:`PairCells`, None without robot pairs) gets each
    robot's ``bottom`` total. ``deferred`` is ``motion.sigma`` under the shortcut, whose random part waits
    until no reaction fired, and None under the policy, whose robots take their whole step
    before they search (each run compiles only its own order). Compiled with ``parallel=True``
    although it has no parallel loop: numba's parallel pipeline makes this loop many times
    faster (measured: 21 against 380 ns per robot-step; again in this form, 44 against 511 ns
    at 1e5 robots), without waking any thread.
    """
    # Tuples are unpacked once here: unpacking them per robot costs reference counting.
    d = pos.shape[1]
    motion_id, sigma, vdt, mot_uniform, dt, noise_var, noise_ops, noise_args, noise_consts, noise_lengths = motion
    t = step * dt
    uni_start, uni_reac, uni_p = uni
    start, reac, coef, r2, g, radius, coef_max = reactions
    spos, clo, csize, cshape, nb_start, nb_list = cells
    # A product, not a division, per robot; the cell list's cells are a little larger than the
    # search radius (see state.build_cells), so rounding at a cell edge cannot hide a reactant.
    inv_size = 1.0 / csize
    lower, upper, kind_lo, kind_hi = box.lower, box.upper, box.kind_lo, box.kind_hi
    kstep = step_key(key, step)
    # Robots go in blocks of BLOCK: the non-uniform velocities of a block are evaluated first,
    # one interpreter pass per instruction over the whole block (field_block). np.empty and
    # explicit loops: in a parallel=True function np.zeros would become a parallel loop, and
    # this runs inside the caller's prange.
    regs = np.empty((fields.rows if fields is not None else 1, BLOCK if fields is not None else 1))
    for a in range(regs.shape[0]):
        for c in range(regs.shape[1]):
            regs[a, c] = 0.0
    present = np.empty(mot_uniform.shape[0], dtype=np.bool_)
    # Rates that depend on position and time: read at the middle of the step, where the robot
    # is when it decides (its start for a switch, after its move for an encounter); per-robot
    # copies of the probabilities.
    t_mid = t + 0.5 * dt
    q = np.empty(3)
    q_start = np.empty(3)  # where a robot whose D varies in space reads it
    noise_stack = np.empty(noise_ops.shape[1] + 1)
    stack = np.empty(rates.stack if rates is not None else 1)
    p_here = np.empty(uni_p.shape[0])
    coef_here = np.empty(coef.shape[0])
    max_here = np.empty(coef_max.shape[0])
    if rates is not None:
        for e in range(coef.shape[0]):
            coef_here[e] = coef[e]
        for e in range(coef_max.shape[0]):
            max_here[e] = coef_max[e]
    for b0 in range(lo, hi, BLOCK):
        b1 = min(b0 + BLOCK, hi)
        if fields is not None:
            field_block(
                b0,
                b1 - b0,
                pos,
                spc,
                motion_id,
                mot_uniform,
                fields.n_fields,
                fields.code,
                fields.start,
                fields.consts,
                fields.reads,
                t,
                regs,
                present,
            )
        for i in range(b0, b1):
            choice[i] = -1
            if status[i] != ACTIVE:
                continue
            s = np.int64(spc[i])
            st = stream_start(kstep, i)
            u, st = next_uniform(st)
            x0, x1, x2 = load_point(pos, i, d)
            p0, p1, p2 = x0, x1, x2  # where the flight starts (walls)
            uniform = True
            if fields is not None:
                m = motion_id[s]
                uniform = mot_uniform[m]
                if not uniform:
                    x0, x1, x2 = field_drift(m, d, x0, x1, x2, regs, i - b0, dt)
            if uniform:
                x0, x1, x2 = uniform_drift(s, d, x0, x1, x2, vdt)
            r_sel = -1
            j_sel = -1
            cum = 0.0
            exact = False
            if pair_cells is not None:
                exact = pair_cells.actor[s]
            # A rate that depends on position or time is read only where it can matter: its
            # switch waits (pending) until a bound from the largest rates (uni_p, coef_max)
            # shows whether u can select anything at all; most robots draw a u above it, and
            # then nothing is selected, as with the rates read (the same result, bit for bit).
            # An actor of robot pairs needs its exact total (bottom): it reads its rates.
            pending = rates is not None and rates.uni_var[s]
            for e in range(uni_start[s], uni_start[s + 1]):
                cum += uni_p[e]
                if not pending and r_sel < 0 and u < cum:
                    r_sel = uni_reac[e]
            inside = True
            if deferred is None:
                sig = sigma[s]
                if noise_var[s]:  # Ito: D where the robot stands at the step's start
                    q_start[0], q_start[1], q_start[2] = p0, p1, p2
                    n = noise_lengths[s]
                    D = eval_program(noise_ops[s, :n], noise_args[s, :n], noise_consts[s], q_start, t, noise_stack)
                    sig = math.sqrt(2.0 * D * dt) if D > 0.0 else 0.0
                x0, x1, x2, st = add_noise(d, x0, x1, x2, sig, st)
                x0, x1, x2, inside = settle(d, p0, p1, p2, x0, x1, x2, lower, upper, kind_lo, kind_hi, walls)
            elif walls is not None:  # the shortcut's drift: a flight
                x0, x1, x2, absorbed, near = fly(d, p0, p1, p2, x0, x1, x2, walls)
                if near:  # the rest of the step flies on from where the drift ended
                    inside = not absorbed
                    p0, p1, p2 = x0, x1, x2
            radius_skip = False
            if inside and radius[s] > 0.0 and rates is not None and (pending or rates.enc_var[s]) and not exact:
                n_cand = candidate_count(
                    s, d, x0, x1, x2, clo, inv_size, cshape, nb_start, radius, lower, upper, kind_lo, any_periodic
                )
                bound = (cum + n_cand * coef_max[s]) * (1.0 + BOUND_MARGIN)
                if u >= bound and bound <= 1.0:  # nothing can be selected: no rate is read
                    pending = False
                    cum = 0.0
                    radius_skip = True
            if pending and (exact or (inside and radius[s] > 0.0) or u < cum * (1.0 + BOUND_MARGIN)):
                pending = False  # the switch, read where the step starts
                cum = 0.0
                q[0], q[1], q[2] = load_point(pos, i, d)
                switch_probabilities(s, uni_start, uni_reac, rates, q, t_mid, dt, stack, p_here)
                for e in range(uni_start[s], uni_start[s + 1]):
                    cum += p_here[e]
                    if r_sel < 0 and u < cum:
                        r_sel = uni_reac[e]
            elif pending:  # u above every switch probability: none fires
                cum = 0.0
            if inside and radius[s] > 0.0 and not radius_skip:
                constant = True
                if rates is not None:
                    constant = not rates.enc_var[s]
                    if not constant:
                        q[0], q[1], q[2] = x0, x1, x2
                        encounter_coefficients(
                            s, radius.shape[0], start, reac, coef, rates, q, t_mid, stack, coef_here, max_here
                        )
                        r_sel, j_sel, cum = encounters(
                            s,
                            d,
                            x0,
                            x1,
                            x2,
                            u,
                            cum,
                            r_sel,
                            j_sel,
                            sspc,
                            spos,
                            clo,
                            inv_size,
                            cshape,
                            nb_start,
                            nb_list,
                            start,
                            reac,
                            coef_here,
                            r2,
                            g,
                            radius,
                            max_here,
                            lower,
                            upper,
                            kind_lo,
                            any_periodic,
                            exact,
                        )
                if constant:
                    r_sel, j_sel, cum = encounters(
                        s,
                        d,
                        x0,
                        x1,
                        x2,
                        u,
                        cum,
                        r_sel,
                        j_sel,
                        sspc,
                        spos,
                        clo,
                        inv_size,
                        cshape,
                        nb_start,
                        nb_list,
                        start,
                        reac,
                        coef,
                        r2,
                        g,
                        radius,
                        coef_max,
                        lower,
                        upper,
                        kind_lo,
                        any_periodic,
                        exact,
                    )
            if not inside:
                status[i] = LEFT
            else:
                if cum > 1.0:
                    err[0] = ERR_PROBABILITY
                    err[1] = i
                    err[2] = step
                    err_value[0] = cum
                choice[i] = r_sel
                target[i] = j_sel
                if pair_cells is not None:
                    pair_cells.bottom[i] = cum
                if deferred is not None:
                    if j_sel < 0:
                        x0, x1, x2, st = add_noise(d, x0, x1, x2, deferred[s], st)
                        x0, x1, x2, inside = settle(d, p0, p1, p2, x0, x1, x2, lower, upper, kind_lo, kind_hi, walls)
                        if not inside:
                            status[i] = LEFT
                            choice[i] = -1
            store_point(pos, i, d, x0, x1, x2)


@jit(parallel=True)
def robot_phase_parallel(
    step,
    key,
    pos,
    spc,
    status,
    choice,
    target,
    sspc,
    motion,
    fields,
    reactions,
    uni,
    rates,
    cells,
    box,
    walls,
    any_periodic,
    deferred,
    pair_cells,
    chunk,
    err,
    err_value,
):
    """Phase 2 over chunks of ``chunk`` robots in parallel (the partition does not change results)."""
    n = pos.shape[0]
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        robot_range(
            c * chunk,
            min(n, (c + 1) * chunk),
            step,
            key,
            pos,
            spc,
            status,
            choice,
            target,
            sspc,
            motion,
            fields,
            reactions,
            uni,
            rates,
            cells,
            box,
            walls,
            any_periodic,
            deferred,
            pair_cells,
            err,
            err_value,
        )


@jit
def build_robot_cells(pos, spc, status, cells):
    """Counting sort of the active robots of listed species (``cells``: :class:`PairCells`) into
    ``cells.starts``/``cells.order`` (robots of a cell in increasing index); two passes over the
    robots and one over the cells."""
    lower, inv_size, shape, starts, order, listed = (
        cells.lower,
        cells.inv_size,
        cells.shape,
        cells.starts,
        cells.order,
        cells.listed,
    )
    d = pos.shape[1]
    n_cells = starts.shape[0] - 1
    for c in range(n_cells + 1):
        starts[c] = 0
    for i in range(pos.shape[0]):
        if status[i] == ACTIVE and listed[spc[i]]:
            x0, x1, x2 = load_point(pos, i, d)
            starts[point_cell(d, x0, x1, x2, lower, inv_size, shape)] += 1
    total = 0
    for c in range(n_cells):
        total += starts[c]
        starts[c] = total  # the end of cell c; the fill below walks it back to its start
    starts[n_cells] = total
    for i in range(pos.shape[0] - 1, -1, -1):
        if status[i] == ACTIVE and listed[spc[i]]:
            x0, x1, x2 = load_point(pos, i, d)
            c = point_cell(d, x0, x1, x2, lower, inv_size, shape)
            starts[c] -= 1
            order[starts[c]] = i


@jit(parallel=True)
def choose_pairs_range(lo, hi, step, key, pos, spc, status, choice, pairs, cells, box, any_periodic, err, err_value):
    """Phase 2b for actors ``lo .. hi - 1`` in the calling thread (``parallel=True`` for the
    same reason as :func:`robot_range`); ``pairs``: :class:`Candidates`, ``cells``: :class:`PairCells`."""
    # Tuples are unpacked once here, not per robot (see robot_range).
    d = pos.shape[1]
    kstep = step_key(key, step)
    start, reac, coef, r2, g, actor_radius, coef_max = pairs
    n_s = actor_radius.shape[0]
    lower_c, inv_size, shape, starts, order = cells.lower, cells.inv_size, cells.shape, cells.starts, cells.order
    pair_choice, partner, bottom = cells.pair_choice, cells.partner, cells.bottom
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
        n_cand, _, _, _ = pair_search(
            i,
            s,
            d,
            x0,
            x1,
            x2,
            v,
            True,
            pos,
            spc,
            start,
            reac,
            coef,
            r2,
            g,
            r,
            n_s,
            lower_c,
            inv_size,
            shape,
            starts,
            order,
            lower,
            upper,
            kind_lo,
            any_periodic,
        )
        # Most actors draw v above this bound on their pair probabilities and their whole total
        # stays <= 1 with it: nothing can be chosen nor exceed 1, so the pairs are not visited
        # (same outcome as visiting them).
        top = n_cand * coef_max[s]
        if v >= top and bottom[i] + top <= 1.0:
            continue
        _, cum, r_sel, j_sel = pair_search(
            i,
            s,
            d,
            x0,
            x1,
            x2,
            v,
            False,
            pos,
            spc,
            start,
            reac,
            coef,
            r2,
            g,
            r,
            n_s,
            lower_c,
            inv_size,
            shape,
            starts,
            order,
            lower,
            upper,
            kind_lo,
            any_periodic,
        )
        if bottom[i] + cum > 1.0:
            # The whole total (phase 2's exact bottom, and the pairs) exceeds 1, wherever u is.
            err[0] = ERR_PROBABILITY
            err[1] = i
            err[2] = step
            err_value[0] = bottom[i] + cum
        pair_choice[i] = r_sel
        partner[i] = j_sel


@jit(parallel=True)
def choose_pairs_parallel(step, key, pos, spc, status, choice, pairs, cells, box, any_periodic, chunk, err, err_value):
    """Phase 2b over chunks of ``chunk`` actors in parallel (the partition does not change results)."""
    n = pos.shape[0]
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        choose_pairs_range(
            c * chunk,
            min(n, (c + 1) * chunk),
            step,
            key,
            pos,
            spc,
            status,
            choice,
            pairs,
            cells,
            box,
            any_periodic,
            err,
            err_value,
        )


@jit
def resolve_pairs(step, key, robots, cells, outcome, grid, created_counts, box, walls, sigma, deferred):
    """Phase 3a: apply the chosen pairs in increasing actor index (``interactions.PAIR_RULE``);
    returns the conflicts met (pairs that did not fire because a robot had already reacted).

    The actor becomes the reaction's mobile product, the partner its own (``new_partner``; -1:
    consumed), created products appear at the actor. A partner that had chosen a reaction of its
    own drops it; under the shortcut, where such a robot has not taken its diffusive step yet,
    it takes it now (the normals after its one uniform), as in a conflict of ``resolve``
    (``deferred``: see :func:`robot_range`).
    """
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    pair_choice, partner, busy = cells.pair_choice, cells.partner, cells.busy
    new_mobile, new_partner = outcome.new_mobile, outcome.new_partner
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
            if deferred is not None:
                if target[j] >= 0:
                    x0, x1, x2 = load_point(pos, j, d)
                    p0, p1, p2 = x0, x1, x2
                    _, st = next_uniform(stream_start(kstep, j))
                    x0, x1, x2, st = add_noise(d, x0, x1, x2, sigma[spc[j]], st)
                    x0, x1, x2, inside = settle(
                        d, p0, p1, p2, x0, x1, x2, box.lower, box.upper, box.kind_lo, box.kind_hi, walls
                    )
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


@jit(inline=True)
def grid_cell(q, grid):
    """Flat output-grid cell of q [d] (x fastest, C order of ``[nz, ny, nx]``), clipped to the grid."""
    glo, gsp, gcells = grid
    flat = 0
    stride = 1
    for a in range(q.shape[0]):
        c = int(math.floor((q[a] - glo[a]) / gsp[a]))
        c = min(max(c, 0), gcells[a] - 1)
        flat += c * stride
        stride *= gcells[a]
    return flat


@jit(inline=True)
def create_products(r, q, outcome, grid, created_counts):
    """Count the inert products created by reaction r at q [d]."""
    created_start, created = outcome.created_start, outcome.created
    if created_start[r] == created_start[r + 1]:
        return
    cell = grid_cell(q, grid)
    for e in range(created_start[r], created_start[r + 1]):
        created_counts[created[e], cell] += 1


@jit(inline=True)
def conflict_share(k_new, k_chosen):
    """The conflict rule's k_new / k_chosen; where the chosen rate is 0 at the element, a reaction
    with k_new > 0 takes the whole interval (inf) and one with k_new = 0 none (0, not 0 / 0)."""
    if k_chosen == 0.0:
        return math.inf if k_new > 0.0 else 0.0
    return k_new / k_chosen


@jit
def resolve(
    step, key, robots, stationary, outcome, reactions, rates, grid, created_counts, box, walls, sigma, deferred
):
    """Phase 3: apply the chosen reactions in robot-index order; returns the conflicts met.

    A conflict is a robot whose chosen stationary element was changed earlier in this step by a
    robot of lower index. It sees the element's new species: it fires reaction r' of (its
    species, the new species) with probability k_r' / k_r (cumulated over r', one more uniform
    from its stream, after its normals); otherwise, or if the element was consumed, it does not
    react and moves as if it had chosen nothing (``deferred``: see :func:`robot_range`). Having
    drawn r with probability p_r, it so fires r' with p_r k_r' / k_r = p_r', a fresh draw's
    probability, whenever the k_r' / k_r add up to at most 1 (equal rates, as in the
    pollination network); above that it fires with probability 1, less than a fresh draw would
    (the rule saturates: run.CONFLICT_RULE). A position-dependent k_r that is 0 where the
    element is counts as the limit k_r -> 0 (:func:`conflict_share`).
    """
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    sspc, spos = stationary.sspc, stationary.spos
    new_static, static_of, k = outcome.new_static, outcome.static_of, outcome.k
    t_mid = (step + 0.5) * outcome.dt
    q = np.zeros(3)
    stack = np.empty(rates.stack if rates is not None else 1)
    start, reac = reactions.start, reactions.reac
    n_s = sigma.shape[0]
    kstep = step_key(key, step)
    d = pos.shape[1]
    conflicts = 0
    for i in range(pos.shape[0]):
        r = choice[i]
        if r < 0:
            continue
        j = target[i]
        s = np.int64(spc[i])
        if j >= 0:
            cur = np.int64(sspc[j])
            if cur != static_of[r]:
                conflicts += 1
                # its diffusive step: the normals after its one uniform
                x0, x1, x2 = load_point(pos, i, d)
                p0, p1, p2 = x0, x1, x2
                _, st = next_uniform(stream_start(kstep, i))
                x0, x1, x2, st = add_noise(d, x0, x1, x2, sigma[s], st)
                r_new = -1
                if cur >= 0:
                    u2, st = next_uniform(st)
                    cum = 0.0
                    ab = s * n_s + cur
                    k_chosen = k[r]
                    if rates is not None:  # both rates where the element is, at this step
                        for a in range(d):
                            q[a] = spos[j, a]
                        k_chosen = rate_at(r, rates, q, t_mid, stack)
                    for e in range(start[ab], start[ab + 1]):
                        k_new = k[reac[e]]
                        if rates is not None:
                            k_new = rate_at(reac[e], rates, q, t_mid, stack)
                        cum += conflict_share(k_new, k_chosen)
                        if u2 < cum:
                            r_new = reac[e]
                            break
                if r_new < 0:
                    if deferred is not None:
                        x0, x1, x2, inside = settle(
                            d, p0, p1, p2, x0, x1, x2, box.lower, box.upper, box.kind_lo, box.kind_hi, walls
                        )
                        if not inside:
                            status[i] = LEFT
                        store_point(pos, i, d, x0, x1, x2)
                    continue
                r = r_new
            sspc[j] = new_static[r]
            if deferred is not None:
                for a in range(d):
                    pos[i, a] = spos[j, a]
            create_products(r, spos[j], outcome, grid, created_counts)
        else:
            create_products(r, pos[i], outcome, grid, created_counts)
        if outcome.new_mobile[r] < 0:
            status[i] = CONSUMED
        else:
            spc[i] = outcome.new_mobile[r]
    return conflicts


@jit
def static_phase(step, key, stationary, uni, rates, outcome, grid, created_counts):
    """Phase 1: unimolecular switches of stationary elements, in element order."""
    sspc, spos = stationary.sspc, stationary.spos
    uni_start, uni_reac, uni_p = uni
    new_static = outcome.new_static
    kstep = step_key(mix64(key ^ _STATIC_STREAM), step)
    t_mid = (step + 0.5) * outcome.dt
    q = np.zeros(3)
    stack = np.empty(rates.stack if rates is not None else 1)
    p_here = uni_p.copy()
    d = spos.shape[1]
    for j in range(sspc.shape[0]):
        s = np.int64(sspc[j])
        if s < 0 or uni_start[s] == uni_start[s + 1]:
            continue
        u, _ = next_uniform(stream_start(kstep, j))
        if rates is not None:
            if rates.uni_var[s]:
                for a in range(d):
                    q[a] = spos[j, a]
                switch_probabilities(s, uni_start, uni_reac, rates, q, t_mid, outcome.dt, stack, p_here)
        cum = 0.0
        for e in range(uni_start[s], uni_start[s + 1]):
            cum += p_here[e]
            if u < cum:
                r = uni_reac[e]
                sspc[j] = new_static[r]
                create_products(r, spos[j], outcome, grid, created_counts)
                break


@jit
def robot_phase(
    step,
    key,
    robots,
    stationary,
    motion,
    fields,
    reactions,
    uni,
    rates,
    cells,
    box,
    walls,
    settings,
    errors,
    deferred,
    pair_cells,
):
    """Phase 2 of one step: robots move and choose, in parallel chunks or serially."""
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    err, err_value = errors.code, errors.value
    any_periodic = settings.any_periodic
    # Small runs stay serial: waking every thread each step costs more than their work.
    if settings.parallel:
        robot_phase_parallel(
            step,
            key,
            pos,
            spc,
            status,
            choice,
            target,
            stationary.sspc,
            motion,
            fields,
            reactions,
            uni,
            rates,
            cells,
            box,
            walls,
            any_periodic,
            deferred,
            pair_cells,
            settings.chunk,
            err,
            err_value,
        )
    else:
        # np.int64(0), not 0: a literal 0 would make numba compile robot_range a second time
        robot_range(
            np.int64(0),
            pos.shape[0],
            step,
            key,
            pos,
            spc,
            status,
            choice,
            target,
            stationary.sspc,
            motion,
            fields,
            reactions,
            uni,
            rates,
            cells,
            box,
            walls,
            any_periodic,
            deferred,
            pair_cells,
            err,
            err_value,
        )


@jit
def pair_phase(
    step, key, robots, pairs, pair_cells, outcome, grid, created_counts, box, walls, sigma, settings, errors, deferred
):
    """Phases 2b and 3a of one step (robot pairs: rebuild their cell list, choose, resolve);
    returns the conflicts met, or -1 when ``errors`` was set (nothing resolved then)."""
    pos, spc, status, choice = robots.pos, robots.spc, robots.status, robots.choice
    err, err_value = errors.code, errors.value
    build_robot_cells(pos, spc, status, pair_cells)
    if settings.parallel:
        choose_pairs_parallel(
            step,
            key,
            pos,
            spc,
            status,
            choice,
            pairs,
            pair_cells,
            box,
            settings.any_periodic,
            settings.chunk,
            err,
            err_value,
        )
    else:
        choose_pairs_range(
            np.int64(0),
            pos.shape[0],
            step,
            key,
            pos,
            spc,
            status,
            choice,
            pairs,
            pair_cells,
            box,
            settings.any_periodic,
            err,
            err_value,
        )
    if err[0] != 0:
        return -1
    return resolve_pairs(step, key, robots, pair_cells, outcome, grid, created_counts, box, walls, sigma, deferred)


@jit
def advance(
    first_step,
    n_steps,
    key,
    robots,
    stationary,
    motion,
    fields,
    reactions,
    uni,
    rates,
    outcome,
    cells,
    box,
    walls,
    grid,
    created_counts,
    settings,
    errors,
    static_uni,
    deferred,
    pairs,
    pair_cells,
):
    """Run steps ``first_step .. first_step + n_steps - 1``; returns the conflicts met (see
    :func:`resolve` and :func:`resolve_pairs`).

    Arguments are the named tuples above; ``fields``, ``rates``, ``static_uni`` (``uni`` when
    stationary elements switch spontaneously), ``deferred`` (see :func:`robot_range`),
    ``walls`` (obstacles) and ``pairs``/``pair_cells`` (robot-robot reactions) may be None, and only the code of what is
    not None is compiled. Stops after the step in which ``errors.code`` is set.
    """
    err = errors.code
    conflicts = 0
    for step in range(first_step, first_step + n_steps):
        if static_uni is not None:
            static_phase(step, key, stationary, static_uni, rates, outcome, grid, created_counts)
        robot_phase(
            step,
            key,
            robots,
            stationary,
            motion,
            fields,
            reactions,
            uni,
            rates,
            cells,
            box,
            walls,
            settings,
            errors,
            deferred,
            pair_cells,
        )
        if err[0] != 0:
            return conflicts
        if pairs is not None:
            met = pair_phase(
                step,
                key,
                robots,
                pairs,
                pair_cells,
                outcome,
                grid,
                created_counts,
                box,
                walls,
                motion.sigma,
                settings,
                errors,
                deferred,
            )
            if met < 0:
                return conflicts
            conflicts += met
        conflicts += resolve(
            step,
            key,
            robots,
            stationary,
            outcome,
            reactions,
            rates,
            grid,
            created_counts,
            box,
            walls,
            motion.sigma,
            deferred,
        )
    return conflicts


@jit
def bin_elements(pos, spc, status, sspc, spos, grid, counts, left):
    """Add active robots and stationary elements to counts int64 [n_s, n_cells]; robots that
    left through an open side to left int64 [n_s]."""
    for i in range(pos.shape[0]):
        if status[i] == ACTIVE:
            counts[spc[i], grid_cell(pos[i], grid)] += 1
        elif status[i] == LEFT:
            left[spc[i]] += 1
    for j in range(sspc.shape[0]):
        if sspc[j] >= 0:
            counts[sspc[j], grid_cell(spos[j], grid)] += 1


@jit
def place_uniform(counts, grid, key, first, pos):
    """Put counts[c] elements uniformly in each output cell c, into pos [sum(counts), d].

    Element ``first + e`` draws its d uniforms from its own stream under ``key``.
    """
    glo, gsp, gcells = grid
    d = pos.shape[1]
    e = 0
    for c in range(counts.shape[0]):
        rest = c
        for _ in range(counts[c]):
            st = stream_start(key, first + e)
            rest = c
            for a in range(d):
                ia = rest % gcells[a]
                rest //= gcells[a]
                u, st = next_uniform(st)
                pos[e, a] = glo[a] + (ia + u) * gsp[a]
            e += 1


@jit
def stencil_lists(starts, order, shape):
    """For every cell of a cell list (see :mod:`adrswarm.neighbors`), the points of its 3^d
    neighbourhood concatenated in a fixed order: ``(nb_start int64 [n_cells + 1], nb_list int32)``.

    Stationary elements never move, so these lists are built once and a robot's candidate search
    is one contiguous loop.
    """
    d = shape.shape[0]
    n_cells = starts.shape[0] - 1
    nb_start = np.zeros(n_cells + 1, dtype=np.int64)
    ijk = np.empty(d, dtype=np.int64)
    for fill in range(2):
        if fill == 1:
            nb_start = np.cumsum(nb_start)
            nb_list = np.empty(nb_start[-1], dtype=np.int32)
        else:
            nb_list = np.empty(0, dtype=np.int32)
        for c in range(n_cells):
            rest = c
            for a in range(d):
                ijk[a] = rest % shape[a]
                rest //= shape[a]
            w = nb_start[c]
            for m in range(3**d):
                code = m
                cell = 0
                stride = 1
                inside = True
                for a in range(d):
                    k = ijk[a] + code % 3 - 1
                    code //= 3
                    if k < 0 or k >= shape[a]:
                        inside = False
                    cell += k * stride
                    stride *= shape[a]
                if not inside:
                    continue
                if fill == 0:
                    nb_start[c + 1] += starts[cell + 1] - starts[cell]
                else:
                    for p in range(starts[cell], starts[cell + 1]):
                        nb_list[w] = order[p]
                        w += 1
    return nb_start, nb_list
