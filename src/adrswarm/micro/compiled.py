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
   at most one reaction;
3. choices resolved sequentially in increasing robot index. **Conflict rule:** a later robot
   sees the species an earlier robot left its chosen element in (details in ``resolve``), so no
   result depends on the number of threads.

Kernel arguments are grouped in named tuples (below), built by keyword in
:mod:`adrswarm.micro.run`. Errors inside kernels are not raised: ``Errors.code`` int64 [3] gets
``(code, robot, step)`` and ``Errors.value`` float64 [1] the offending total probability; the
caller raises.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from adrswarm._jit import jit, prange
from adrswarm.environment.compiled import Walls, near_walls, wall_step
from adrswarm.expression import N_AXES, eval_block
from adrswarm.micro.random import mix64, next_normal, next_uniform, step_key, stream_start
from adrswarm.numerics import OPEN, PERIODIC, REFLECTING
from adrswarm.rates import RatePrograms, rate_at, rate_of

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
    """Per robot species: motion index, sigma [length], drift of a uniform motion v dt [n_s, d];
    per motion: uniform flag; the velocities of the other motions as one block program
    (:class:`adrswarm.expression.BlockProgram` ``code``, ``code_start``, ``code_consts``,
    ``code_reads``: motion m's component a is its expression N_AXES m + a); the step dt [time]."""

    motion_id: np.ndarray
    sigma: np.ndarray
    vdt: np.ndarray
    mot_uniform: np.ndarray
    code: np.ndarray
    code_start: np.ndarray
    code_consts: np.ndarray
    code_reads: np.ndarray
    dt: float


class Encounters(NamedTuple):
    """Bimolecular reactions by (robot species, stationary species) pair ``pair_start``/``pair_reac``;
    per reaction the probability factor, the Gaussian's 1 / (2 sigma^2) (shortcut), the search
    radius, and the largest single-candidate probability."""

    pair_start: np.ndarray
    pair_reac: np.ndarray
    pair_coef: np.ndarray
    inv_2s2: np.ndarray
    radius: np.ndarray
    coef_max: np.ndarray


class Switches(NamedTuple):
    """Unimolecular reactions per species: ``uni_start`` ranges of ``uni_reac`` and ``uni_p``
    (cumulative-ready per-step probabilities). Rates that depend on position and time
    (``rate_*``: the fields of :class:`adrswarm.rates.RatePrograms`, flat because parallel loop
    bodies take no nested tuples): ``uni_var`` bool [n_s], a species with such a unimolecular
    reaction, whose probabilities are computed per element and step instead of read from
    ``uni_p``; ``pair_var`` bool [n_s], a robot species with such an encounter reaction, whose
    ``pair_coef`` entries are then per unit k."""

    uni_start: np.ndarray
    uni_reac: np.ndarray
    uni_p: np.ndarray
    uni_var: np.ndarray
    pair_var: np.ndarray
    rate_k: np.ndarray
    rate_var: np.ndarray
    rate_ops: np.ndarray
    rate_args: np.ndarray
    rate_consts: np.ndarray
    rate_lengths: np.ndarray
    any_var: bool
    rate_stack: int


class Outcomes(NamedTuple):
    """What each reaction does: the robot's new species, the stationary reactant's new species,
    created inert products (``created_start`` ranges of ``created``), the stationary partner's
    species, and the rate constants."""

    new_mobile: np.ndarray
    new_static: np.ndarray
    created_start: np.ndarray
    created: np.ndarray
    static_of: np.ndarray
    k: np.ndarray
    rates: RatePrograms  # k of the reactions that depend on position and time
    dt: float  # the step [time]: such rates are read at the middle of a step


#: The domain: ``lower``, ``upper`` [d] and the boundary codes of each side; then the obstacles'
#: walls, the fields of :class:`adrswarm.environment.compiled.Walls` (2-D; ``wall_active`` False
#: without obstacles). One flat tuple: parallel loop bodies take no nested tuples.
Box = NamedTuple(
    "Box",
    [("lower", np.ndarray), ("upper", np.ndarray), ("kind_lo", np.ndarray), ("kind_hi", np.ndarray)]
    + list(Walls.__annotations__.items()),
)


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


class Settings(NamedTuple):
    """Per-run switches of :func:`advance`."""

    any_periodic: bool
    static_unimolecular: bool
    shortcut: bool
    chunk: int
    parallel: bool
    field_rows: int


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
def settle(d, p0, p1, x0, x1, x2, box):
    """``(x0, x1, x2, inside)``: the flight from (p0, p1) to x off the obstacles' walls (if any;
    :func:`adrswarm.environment.compiled.wall_step`), then folded into the box; inside is False
    if it crossed an open side or stopped at an absorbing wall (both count as left)."""
    absorbed = False
    if box.wall_active and near_walls(box, p0, p1, x0, x1):
        x0, x1, absorbed = wall_step(box, p0, p1, x0, x1)
    x0, x1, x2, inside = fold_point(d, x0, x1, x2, box.lower, box.upper, box.kind_lo, box.kind_hi)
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
def field_block(b0, n, pos, spc, motion_id, mot_uniform, n_fields, code, code_start, consts, reads, t, regs,
                present):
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
def drift(s, d, x0, x1, x2, motion_id, vdt, mot_uniform, regs, j, dt):
    """``x + v_s(x, t) dt``, the deterministic part of eq. (1); a non-uniform velocity is read
    from lane j of the block's register file (see :func:`field_block`)."""
    m = motion_id[s]
    if mot_uniform[m]:
        x0 += vdt[s, 0]
        if d > 1:
            x1 += vdt[s, 1]
        if d > 2:
            x2 += vdt[s, 2]
        return x0, x1, x2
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
def axis_cell(x, lo, inv_size, n):
    """Cell index of coordinate x on an axis of n cells, clipped to the grid."""
    return min(max(int(math.floor((x - lo) * inv_size)), 0), n - 1)


@jit(inline=True)
def image_cell(img, d, x0, x1, x2, r, lower, upper, kind_lo, clo, inv_size, cshape):
    """Periodic image ``img`` (base-3 code, axis 0 first; see :func:`image_axis`) of x:
    ``(flat cell, y0, y1, y2)``; flat cell -1 if that image cannot have a neighbour within r."""
    y0, ok0 = image_axis(img % 3, x0, r, lower[0], upper[0], kind_lo[0] == PERIODIC)
    flat = axis_cell(y0, clo[0], inv_size, cshape[0])
    y1, ok1, y2, ok2 = x1, True, x2, True
    if d > 1:
        y1, ok1 = image_axis((img // 3) % 3, x1, r, lower[1], upper[1], kind_lo[1] == PERIODIC)
        flat += cshape[0] * axis_cell(y1, clo[1], inv_size, cshape[1])
    if d > 2:
        y2, ok2 = image_axis(img // 9, x2, r, lower[2], upper[2], kind_lo[2] == PERIODIC)
        flat += cshape[0] * cshape[1] * axis_cell(y2, clo[2], inv_size, cshape[2])
    if not (ok0 and ok1 and ok2):
        flat = -1
    return flat, y0, y1, y2


@jit(inline=True)
def encounters(s, d, x0, x1, x2, u, cum, r_sel, j_sel, sspc, spos, clo, inv_size, cshape, nb_start, nb_list,
               pair_start, pair_reac, pair_coef, coef_max, inv_2s2, radius, lower, upper, kind_lo, any_periodic):
    """Add to ``cum`` the probability of every (reactant, reaction) pair near x.

    Pairs are visited in a fixed order (periodic image, then the cell's stencil list, then
    reaction order); the first whose cumulative interval contains ``u`` is selected. Returns
    ``(r_sel, j_sel, cum)``. Most robots draw a ``u`` above ``cum + (candidates) * coef_max[s]``,
    a bound on the total: then nothing can be selected nor exceed 1, so the pairs are skipped
    (same choice as visiting them; the returned ``cum`` is then only known to be <= 1).
    """
    n_s = inv_2s2.shape[0]
    r = radius[s]
    g = inv_2s2[s]
    r2 = r * r
    n_img = 3**d if any_periodic else 1
    n_cand = 0
    for img in range(n_img):
        flat, _, _, _ = image_cell(img, d, x0, x1, x2, r, lower, upper, kind_lo, clo, inv_size, cshape)
        if flat >= 0:
            n_cand += nb_start[flat + 1] - nb_start[flat]
    bound = cum + n_cand * coef_max[s]
    if bound <= 1.0 and (r_sel >= 0 or u >= bound):
        return r_sel, j_sel, cum
    for img in range(n_img):
        flat, y0, y1, y2 = image_cell(img, d, x0, x1, x2, r, lower, upper, kind_lo, clo, inv_size, cshape)
        if flat < 0:
            continue
        for p in range(nb_start[flat], nb_start[flat + 1]):
            j = nb_list[p]
            sj = sspc[j]
            if sj < 0:
                continue
            key = s * n_s + sj
            if pair_start[key] == pair_start[key + 1]:
                continue
            diff = spos[j, 0] - y0
            dist2 = diff * diff
            if d > 1:
                diff = spos[j, 1] - y1
                dist2 += diff * diff
            if d > 2:
                diff = spos[j, 2] - y2
                dist2 += diff * diff
            if dist2 >= r2:
                continue
            w = math.exp(-dist2 * g) if g > 0.0 else 1.0
            for e in range(pair_start[key], pair_start[key + 1]):
                cum += pair_coef[e] * w
                if r_sel < 0 and u < cum:
                    r_sel = pair_reac[e]
                    j_sel = j
    return r_sel, j_sel, cum


@jit(inline=True)
def switch_probabilities(s, uni, q, t, dt, stack, p_out):
    """The step probabilities of species s's unimolecular reactions (``uni``: Switches) at q [3]
    and t (some rate depends on position or time): ``(1 - exp(-K dt)) k_r / K`` into p_out
    [uni entries]."""
    uni_start, uni_reac = uni.uni_start, uni.uni_reac
    total = 0.0
    for e in range(uni_start[s], uni_start[s + 1]):
        p_out[e] = rate_of(uni_reac[e], uni.rate_k, uni.rate_var, uni.rate_ops, uni.rate_args, uni.rate_consts,
                           uni.rate_lengths, q, t, stack)
        total += p_out[e]
    scale = -math.expm1(-total * dt) / total if total > 0.0 else 0.0
    for e in range(uni_start[s], uni_start[s + 1]):
        p_out[e] *= scale


@jit(inline=True)
def encounter_coefficients(s, n_s, pair_start, pair_reac, pair_coef, uni, q, t, stack, coef_out, max_out):
    """Robot species s's encounter coefficients at q [3] and t (some rate depends on position
    or time; its programs in ``uni``, Switches): ``pair_coef[e] k_r(q, t)`` into coef_out, and
    their largest sum over one partner species into ``max_out[s]`` (the bound
    :func:`encounters` skips with)."""
    top = 0.0
    for key in range(s * n_s, (s + 1) * n_s):
        total = 0.0
        for e in range(pair_start[key], pair_start[key + 1]):
            coef_out[e] = pair_coef[e] * rate_of(pair_reac[e], uni.rate_k, uni.rate_var, uni.rate_ops, uni.rate_args,
                                                 uni.rate_consts, uni.rate_lengths, q, t, stack)
            total += coef_out[e]
        top = max(top, total)
    max_out[s] = top


@jit(parallel=True)
def robot_range(lo, hi, step, key, pos, spc, status, choice, target, sspc, motion, reactions, uni, cells, box,
                any_periodic, shortcut, field_rows, err, err_value):
    """Phase 2 of a step for robots ``lo .. hi - 1``, in the calling thread (see the module docstring).

    Compiled with ``parallel=True`` although it has no parallel loop: numba's parallel pipeline
    makes this loop many times faster (measured: 21 against 380 ns per robot-step), without
    waking any thread.
    """
    # Tuples are unpacked once here: unpacking them per robot costs reference counting.
    d = pos.shape[1]
    motion_id, sigma, vdt, mot_uniform, code, code_start, code_consts, code_reads, dt = motion
    t = step * dt
    uni_start, uni_reac, uni_p, uni_var, pair_var = uni.uni_start, uni.uni_reac, uni.uni_p, uni.uni_var, uni.pair_var
    pair_start, pair_reac, pair_coef, inv_2s2, radius, coef_max = reactions
    # Rates that depend on position and time: read at the middle of the step, where the robot
    # is when it decides (its start for a switch, after its move for an encounter); per-robot
    # copies of the probabilities (np.empty and loops: see regs below).
    any_var = uni.any_var
    t_mid = t + 0.5 * dt
    q = np.empty(3)
    stack = np.empty(uni.rate_stack)
    p_here = np.empty(uni_p.shape[0])
    coef_here = np.empty(pair_coef.shape[0])
    max_here = np.empty(coef_max.shape[0])
    if any_var:
        for e in range(pair_coef.shape[0]):
            coef_here[e] = pair_coef[e]
        for e in range(coef_max.shape[0]):
            max_here[e] = coef_max[e]
    spos, clo, csize, cshape, nb_start, nb_list = cells
    # A product, not a division, per robot; the cell list's cells are a little larger than the
    # search radius (see state.build_cells), so rounding at a cell edge cannot hide a reactant.
    inv_size = 1.0 / csize
    lower, upper, kind_lo = box.lower, box.upper, box.kind_lo
    kstep = step_key(key, step)
    # Robots go in blocks of BLOCK: the non-uniform velocities of a block are evaluated first,
    # one interpreter pass per instruction over the whole block (field_block).
    n_fields = np.int64(0)  # not a literal 0: numba would also compile field_block for Literal[int](0)
    for m in range(mot_uniform.shape[0]):
        n_fields += not mot_uniform[m]
    any_field = n_fields > 0
    # np.empty and explicit loops: in a parallel=True function np.zeros would become a parallel
    # loop, and this runs inside the caller's prange.
    regs = np.empty((field_rows, BLOCK if any_field else 1))
    for r in range(regs.shape[0]):
        for c in range(regs.shape[1]):
            regs[r, c] = 0.0
    present = np.empty(mot_uniform.shape[0], dtype=np.bool_)
    for b0 in range(lo, hi, BLOCK):
        b1 = min(b0 + BLOCK, hi)
        if any_field:
            field_block(b0, b1 - b0, pos, spc, motion_id, mot_uniform, n_fields, code, code_start, code_consts,
                        code_reads, t, regs, present)
        for i in range(b0, b1):
            choice[i] = -1
            if status[i] != ACTIVE:
                continue
            s = np.int64(spc[i])
            st = stream_start(kstep, i)
            u, st = next_uniform(st)
            x0, x1, x2 = load_point(pos, i, d)
            p0, p1 = x0, x1  # where the flight starts (walls)
            x0, x1, x2 = drift(s, d, x0, x1, x2, motion_id, vdt, mot_uniform, regs, i - b0, dt)
            r_sel = -1
            j_sel = -1
            cum = 0.0
            if any_var and uni_var[s]:
                q[0], q[1], q[2] = load_point(pos, i, d)
                switch_probabilities(s, uni, q, t_mid, dt, stack, p_here)
                for e in range(uni_start[s], uni_start[s + 1]):
                    cum += p_here[e]
                    if r_sel < 0 and u < cum:
                        r_sel = uni_reac[e]
            else:
                for e in range(uni_start[s], uni_start[s + 1]):
                    cum += uni_p[e]
                    if r_sel < 0 and u < cum:
                        r_sel = uni_reac[e]
            inside = True
            if not shortcut:
                x0, x1, x2, st = add_noise(d, x0, x1, x2, sigma[s], st)
                x0, x1, x2, inside = settle(d, p0, p1, x0, x1, x2, box)
            elif box.wall_active and near_walls(box, p0, p1, x0, x1):  # the shortcut's drift: a flight
                x0, x1, absorbed = wall_step(box, p0, p1, x0, x1)
                inside = not absorbed
                p0, p1 = x0, x1
            if inside and radius[s] > 0.0:
                if any_var and pair_var[s]:
                    q[0], q[1], q[2] = x0, x1, x2
                    encounter_coefficients(s, inv_2s2.shape[0], pair_start, pair_reac, pair_coef, uni, q, t_mid,
                                           stack, coef_here, max_here)
                    r_sel, j_sel, cum = encounters(
                        s, d, x0, x1, x2, u, cum, r_sel, j_sel, sspc, spos, clo, inv_size, cshape, nb_start, nb_list,
                        pair_start, pair_reac, coef_here, max_here, inv_2s2, radius, lower, upper, kind_lo,
                        any_periodic,
                    )
                else:
                    r_sel, j_sel, cum = encounters(
                        s, d, x0, x1, x2, u, cum, r_sel, j_sel, sspc, spos, clo, inv_size, cshape, nb_start, nb_list,
                        pair_start, pair_reac, pair_coef, coef_max, inv_2s2, radius, lower, upper, kind_lo,
                        any_periodic,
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
                if shortcut and j_sel < 0:
                    x0, x1, x2, st = add_noise(d, x0, x1, x2, sigma[s], st)
                    x0, x1, x2, inside = settle(d, p0, p1, x0, x1, x2, box)
                    if not inside:
                        status[i] = LEFT
                        choice[i] = -1
            store_point(pos, i, d, x0, x1, x2)


@jit(parallel=True)
def robot_phase_parallel(step, key, pos, spc, status, choice, target, sspc, motion, reactions, uni, cells, box,
                         any_periodic, shortcut, chunk, field_rows, err, err_value):
    """Phase 2 over chunks of ``chunk`` robots in parallel (the partition does not change results)."""
    n = pos.shape[0]
    n_chunks = (n + chunk - 1) // chunk
    for c in prange(n_chunks):
        robot_range(c * chunk, min(n, (c + 1) * chunk), step, key, pos, spc, status, choice, target, sspc, motion,
                    reactions, uni, cells, box, any_periodic, shortcut, field_rows, err, err_value)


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


@jit
def resolve(step, key, pos, spc, status, choice, target, sspc, spos, outcome, reactions, grid, created_counts,
            box, sigma, shortcut):
    """Phase 3: apply the chosen reactions in robot-index order; returns the conflicts met.

    A conflict is a robot whose chosen stationary element was changed earlier in this step by a
    robot of lower index. It sees the element's new species: it fires reaction r' of (its
    species, the new species) with probability k_r' / k_r (one more uniform from its stream, after
    its normals), which is exact when the rates are equal, as in the pollination network;
    otherwise, or if the element was consumed, it does not react and moves as if it had chosen
    nothing.
    """
    new_mobile, new_static, static_of, k = outcome.new_mobile, outcome.new_static, outcome.static_of, outcome.k
    rates = outcome.rates
    t_mid = (step + 0.5) * outcome.dt
    q = np.zeros(3)
    stack = np.empty(rates.stack)
    pair_start, pair_reac = reactions.pair_start, reactions.pair_reac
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
                p0, p1 = x0, x1
                _, st = next_uniform(stream_start(kstep, i))
                x0, x1, x2, st = add_noise(d, x0, x1, x2, sigma[s], st)
                r_new = -1
                if cur >= 0:
                    u2, st = next_uniform(st)
                    cum = 0.0
                    key_sc = s * n_s + cur
                    k_chosen = k[r]
                    if rates.any_var:  # both rates where the element is, at this step
                        for a in range(d):
                            q[a] = spos[j, a]
                        k_chosen = rate_at(r, rates, q, t_mid, stack)
                    for e in range(pair_start[key_sc], pair_start[key_sc + 1]):
                        k_new = rate_at(pair_reac[e], rates, q, t_mid, stack) if rates.any_var else k[pair_reac[e]]
                        cum += k_new / k_chosen
                        if u2 < cum:
                            r_new = pair_reac[e]
                            break
                if r_new < 0:
                    if shortcut:
                        x0, x1, x2, inside = settle(d, p0, p1, x0, x1, x2, box)
                        if not inside:
                            status[i] = LEFT
                        store_point(pos, i, d, x0, x1, x2)
                    continue
                r = r_new
            sspc[j] = new_static[r]
            if shortcut:
                for a in range(d):
                    pos[i, a] = spos[j, a]
            create_products(r, spos[j], outcome, grid, created_counts)
        else:
            create_products(r, pos[i], outcome, grid, created_counts)
        if new_mobile[r] < 0:
            status[i] = CONSUMED
        else:
            spc[i] = new_mobile[r]
    return conflicts


@jit
def static_phase(step, key, sspc, spos, uni, outcome, grid, created_counts):
    """Phase 1: unimolecular switches of stationary elements, in element order."""
    uni_start, uni_reac, uni_p, uni_var = uni.uni_start, uni.uni_reac, uni.uni_p, uni.uni_var
    new_static = outcome.new_static
    kstep = step_key(mix64(key ^ _STATIC_STREAM), step)
    t_mid = (step + 0.5) * outcome.dt
    q = np.zeros(3)
    stack = np.empty(uni.rate_stack)
    p_here = uni_p.copy()
    d = spos.shape[1]
    for j in range(sspc.shape[0]):
        s = np.int64(sspc[j])
        if s < 0 or uni_start[s] == uni_start[s + 1]:
            continue
        u, _ = next_uniform(stream_start(kstep, j))
        if uni.any_var and uni_var[s]:
            for a in range(d):
                q[a] = spos[j, a]
            switch_probabilities(s, uni, q, t_mid, outcome.dt, stack, p_here)
        cum = 0.0
        for e in range(uni_start[s], uni_start[s + 1]):
            cum += p_here[e]
            if u < cum:
                r = uni_reac[e]
                sspc[j] = new_static[r]
                create_products(r, spos[j], outcome, grid, created_counts)
                break


@jit
def choose(step, key, robots, stationary, motion, reactions, uni, outcome, cells, box, grid, created_counts,
           settings, errors):
    """Phases 1 and 2 of one step (stationary switches, robots move and choose); the caller checks
    ``errors`` and resolves the choices (:func:`resolve`; with robot pairs first
    :mod:`adrswarm.micro.interactions`)."""
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    sspc, spos = stationary.sspc, stationary.spos
    err, err_value = errors.code, errors.value
    any_periodic, shortcut, field_rows = settings.any_periodic, settings.shortcut, settings.field_rows
    if settings.static_unimolecular:
        static_phase(step, key, sspc, spos, uni, outcome, grid, created_counts)
    # Small runs stay serial: waking every thread each step costs more than their work.
    if settings.parallel:
        robot_phase_parallel(step, key, pos, spc, status, choice, target, sspc, motion, reactions, uni, cells,
                             box, any_periodic, shortcut, settings.chunk, field_rows, err, err_value)
    else:
        # np.int64(0), not 0: a literal 0 would make numba compile robot_range a second time
        robot_range(np.int64(0), pos.shape[0], step, key, pos, spc, status, choice, target, sspc, motion, reactions,
                    uni, cells, box, any_periodic, shortcut, field_rows, err, err_value)


@jit
def advance(first_step, n_steps, key, robots, stationary, motion, reactions, uni, outcome, cells, box, grid,
            created_counts, settings, errors):
    """Run steps ``first_step .. first_step + n_steps - 1``; returns the conflicts met (see resolve).

    Arguments are the named tuples above; stops after the step in which ``errors.code`` is set.
    """
    pos, spc, status, choice, target = robots.pos, robots.spc, robots.status, robots.choice, robots.target
    sspc, spos = stationary.sspc, stationary.spos
    err, shortcut, sigma = errors.code, settings.shortcut, motion.sigma
    conflicts = 0
    for step in range(first_step, first_step + n_steps):
        choose(step, key, robots, stationary, motion, reactions, uni, outcome, cells, box, grid, created_counts,
               settings, errors)
        if err[0] != 0:
            return conflicts
        conflicts += resolve(step, key, pos, spc, status, choice, target, sspc, spos, outcome, reactions, grid,
                             created_counts, box, sigma, shortcut)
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
