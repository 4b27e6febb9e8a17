r"""Numba kernels of the finite-volume macro backend (arrays only; see :mod:`adrswarm.macro.fv`).

Kernel contract
---------------
Fields are float64 ``[n_species, nz, ny, nx]`` (1-D and 2-D problems use size-1 axes). Boxes are
int64 ``[3]`` in (x, y, z) order, half-open ``[lo, hi)``. Boundary modes per axis are the codes of
:class:`adrswarm.numerics.Boundary`: OPEN (mass that leaves the array is dropped and returned),
REFLECTING (mirror), PERIODIC.

* :func:`diffuse_x` and :func:`diffuse_y` apply, in place, the semi-discrete heat kernel
  ``exp(D dt L_h)`` (``L_h`` the 3-point Laplacian) along x or y to the cells of a box;
  cells outside the box keep their value and receive what the box spreads into them.
* :func:`react_pieces_rk` advances the reactions by one explicit Runge-Kutta step on one piece
  of the common overlap of the fixed grid and the robot grids (one per motion, each at its own
  fractional offset): each piece (volume fraction ``w`` of a cell) reacts with its own cell
  values, so the reaction terms are the exact integrals of the piecewise-constant fields and
  every reaction conserves what its stoichiometry conserves. On one piece distinct fixed cells
  meet distinct robot cells, so the caller sweeps the pieces symmetrically, each sweep cell by
  cell, over the cells :func:`reacting_cells` lists once per reaction step (those holding a
  stationary reactant).
* :func:`react_fixed_rk` does the same for reactions among stationary species alone.
* :func:`deposit_box` adds fields to the output grid through the overlaps;
  :func:`absorb` removes robots whose cell lies wholly past an open side, :func:`inside_sums`
  counts what lies inside.
* :func:`remap_last_axis` transports along one axis by swept regions (the residual velocity of
  a co-moving grid).
* :func:`flux_last_axis` and :func:`add_reaction_rates` make the right-hand side of the
  fixed-grid scheme: MUSCL upwind advective fluxes, central diffusive fluxes, local reactions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from adrswarm._jit import jit, prange
from adrswarm.numerics import OPEN, PERIODIC, REFLECTING
from adrswarm.rates import RatePrograms, mass_action, rate_of

__all__ = [
    "ReactionTables",
    "diffuse_x",
    "diffuse_y",
    "active_box",
    "reacting_cells",
    "react_pieces_rk",
    "absorb",
    "deposit_box",
    "inside_sums",
    "remap_last_axis",
    "react_fixed_rk",
    "flux_last_axis",
    "add_reaction_rates",
]


class ReactionTables(NamedTuple):
    """The reaction network as the reaction kernels read it (species indices are global)."""

    k: np.ndarray  # float64 [n_r], rate constants
    reactants: np.ndarray  # int64 [n_r, 2], -1 where a reaction has one reactant
    rx: np.ndarray  # int64 [n], the reactions this call integrates
    ptr: np.ndarray  # int64 [n_r + 1], reaction r's nonzero stoichiometry is entries ptr[r]:ptr[r+1]
    ent_s: np.ndarray  # int64, species of each entry
    ent_v: np.ndarray  # float64, net stoichiometric coefficient of each entry
    is_mob: np.ndarray  # bool [n_s], species on the robot grid
    local: np.ndarray  # int64 [n_s], index of a species inside its grid's array
    any_mobile_only: bool  # some reaction has mobile reactants only
    is_reactant: np.ndarray  # bool [n_s], the species is a reactant of some reaction in ``rx``
    any_source: bool  # some reaction in ``rx`` makes robots from stationary reactants alone
    rates: RatePrograms  # k as a function of position and time (the variable ones; see adrswarm.rates)


class Where(NamedTuple):
    """Where and when the reactions of a kernel call happen: the centre of (the piece of) cell
    j is ``origin + h * j`` (float64 [3], (x, y, z); 0 on axes beyond the dimension) [length],
    and the RK step starts at ``t0`` [time]."""

    origin: np.ndarray
    h: np.ndarray
    t0: float


@jit
def _wrap(i, n, mode):
    """Index ``i`` mapped into ``[0, n)`` by the boundary mode; -1 when it leaves (open)."""
    if 0 <= i < n:
        return i
    if mode == PERIODIC:
        return i % n
    if mode == REFLECTING:
        period = 2 * n
        i = i % period
        return i if i < n else period - 1 - i
    return -1


@jit
def _grown(lo, hi, taps, n, mode):
    """The range a box [lo, hi) spreads into with ``taps`` on each side (all of a wrapped axis)."""
    if mode == OPEN:
        return max(0, lo - taps), min(n, hi + taps)
    return 0, n


@jit(parallel=True)
def diffuse_x(field, lo, hi, kern, taps, mode):
    """Diffuse ``field`` [ns, nz, ny, nx] along x for the cells of box ``lo..hi``.

    lo, hi : int64 [3], box in (x, y, z) order; kern : float64
    [ns, 2 T_max + 1], normalised kernel of each species centred at T_max; taps : int64 [ns],
    half-width T_s used; mode : boundary mode of this axis. Rows run in parallel, each with its
    own scratch; cells outside the box keep their value and receive what the box spreads into
    them.
    Returns the mass (sum of values) that left through open ends, summed row by row in order.
    """
    ns = field.shape[0]
    n = field.shape[3]
    centre = (kern.shape[1] - 1) // 2
    ny = hi[1] - lo[1]
    rows = (hi[2] - lo[2]) * ny
    lost = 0.0
    row_lost = np.zeros(max(rows, 0))
    for s in range(ns):
        t_s = taps[s]
        if t_s == 0:
            continue
        glo, ghi = _grown(lo[0], hi[0], t_s, n, mode)
        for q in prange(rows):
            k = lo[2] + q // ny
            j = lo[1] + q % ny
            row = field[s, k, j]
            buf = np.zeros(n)
            for i in range(glo, lo[0]):
                buf[i] = row[i]
            for i in range(hi[0], ghi):
                buf[i] = row[i]
            gone = 0.0
            for i in range(lo[0], hi[0]):
                v = row[i]
                if v == 0.0:
                    continue
                t_lo = -t_s
                t_hi = t_s
                if i - t_s < 0 or i + t_s >= n:
                    if mode == OPEN:
                        t_lo = max(-t_s, -i)
                        t_hi = min(t_s, n - 1 - i)
                        for t in range(-t_s, t_lo):
                            gone += kern[s, centre + t] * v
                        for t in range(t_hi + 1, t_s + 1):
                            gone += kern[s, centre + t] * v
                    else:
                        for t in range(-t_s, t_s + 1):
                            buf[_wrap(i + t, n, mode)] += kern[s, centre + t] * v
                        continue
                for t in range(t_lo, t_hi + 1):
                    buf[i + t] += kern[s, centre + t] * v
            for i in range(glo, ghi):
                row[i] = buf[i]
            row_lost[q] = gone
        for q in range(rows):
            lost += row_lost[q]
    return lost


@jit(parallel=True)
def diffuse_y(field, lo, hi, kern, taps, mode, slab):
    """:func:`diffuse_x` along y (axis 2 of ``field`` [ns, nz, ny, nx]) with unit-stride inner
    loops over x, in parallel over blocks of x; lo, hi : int64 [3] box in (x, y, z) order;
    slab : float64 [>= ny, nx]."""
    ns = field.shape[0]
    n = field.shape[2]
    centre = (kern.shape[1] - 1) // 2
    width = hi[0] - lo[0]
    n_blocks = max(1, min(64, width // 16))
    block_lost = np.zeros(n_blocks)
    lost = 0.0
    for s in range(ns):
        t_s = taps[s]
        if t_s == 0:
            continue
        glo, ghi = _grown(lo[1], hi[1], t_s, n, mode)
        for k in range(lo[2], hi[2]):
            plane = field[s, k]
            for b in prange(n_blocks):
                i0 = lo[0] + b * width // n_blocks
                i1 = lo[0] + (b + 1) * width // n_blocks
                gone = 0.0
                for j in range(glo, ghi):
                    inside = lo[1] <= j < hi[1]
                    for i in range(i0, i1):
                        slab[j, i] = 0.0 if inside else plane[j, i]
                for j in range(lo[1], hi[1]):
                    for t in range(-t_s, t_s + 1):
                        target = _wrap(j + t, n, mode)
                        w = kern[s, centre + t]
                        if target < 0:
                            for i in range(i0, i1):
                                gone += w * plane[j, i]
                        else:
                            for i in range(i0, i1):
                                slab[target, i] += w * plane[j, i]
                for j in range(glo, ghi):
                    for i in range(i0, i1):
                        plane[j, i] = slab[j, i]
                block_lost[b] = gone
            for b in range(n_blocks):
                lost += block_lost[b]
    return lost


@jit
def _shifted(i, shift, n, periodic):
    """Index ``shift + i`` on a grid of ``n`` cells (wrapped when ``periodic``); -1 off an open one.
    Robot cell i paired at ``shift`` meets fixed cell ``_shifted(i, shift, ...)``, and fixed
    cell j meets robot cell ``_shifted(j, off, ...)`` of a grid offset by ``off``."""
    f = shift + i
    if periodic:
        return f % n
    return f if 0 <= f < n else -1


@jit
def active_box(field, lo, hi, threshold, out_lo, out_hi):
    """Bounding box (into out_lo, out_hi) of the cells in ``lo..hi`` where some species of
    ``field`` [ns, nz, ny, nx] exceeds ``threshold``; an empty box has out_lo == out_hi."""
    ns = field.shape[0]
    for a in range(3):
        out_lo[a] = hi[a]
        out_hi[a] = lo[a]
    found = False
    for k in range(lo[2], hi[2]):
        for j in range(lo[1], hi[1]):
            for i in range(lo[0], hi[0]):
                for s in range(ns):
                    if field[s, k, j, i] > threshold:
                        found = True
                        out_lo[0] = min(out_lo[0], i)
                        out_hi[0] = max(out_hi[0], i + 1)
                        out_lo[1] = min(out_lo[1], j)
                        out_hi[1] = max(out_hi[1], j + 1)
                        out_lo[2] = min(out_lo[2], k)
                        out_hi[2] = max(out_hi[2], k + 1)
                        break
    if not found:
        for a in range(3):
            out_lo[a] = lo[a]
            out_hi[a] = lo[a]


@jit
def _rk_scratch(n_species):
    """Scratch of :func:`_rk_local`: y, stage, rate, sum [n_species]."""
    z = np.zeros(n_species)
    return z, z.copy(), z.copy(), z.copy()


@jit
def _rate_scratch(k, stack_size):
    """Scratch of :func:`_rk_local`'s rates: k at the cell [n_r] (the constants filled in), the
    point q [3] and the expression stack."""
    return k.copy(), np.zeros(3), np.zeros(stack_size)


@jit(inline=True)
def _locate(q, origin, h, i, j, k):
    """q [3] = the centre of (the piece of) cell (i, j, k) (see :class:`Where`)."""
    q[0] = origin[0] + h[0] * i
    q[1] = origin[1] + h[1] * j
    q[2] = origin[2] + h[2] * k


@jit
def _rk_local(
    y,
    ys,
    kk,
    acc,
    tau,
    weight,
    stage_c,
    stage_b,
    reactants,
    rx,
    ptr,
    ent_s,
    ent_v,
    k,
    var,
    ops,
    args,
    consts,
    lengths,
    any_var,
    kq,
    q,
    t0,
    stack,
):
    """In place: y [n_species] advanced by one RK step of ``dy/dt = weight R(y)``; the rate
    constants kq [n_r] of variable reactions (``k .. any_var``: the fields of
    :class:`~adrswarm.rates.RatePrograms`) are evaluated at q [3] and each stage's time (the
    step starts at t0)."""
    n = y.shape[0]
    for s in range(n):
        acc[s] = 0.0
        kk[s] = 0.0
    for stage in range(stage_c.shape[0]):
        step = stage_c[stage] * tau
        for s in range(n):
            ys[s] = y[s] + step * kk[s]
            kk[s] = 0.0
        if any_var:
            for e in range(rx.shape[0]):
                if var[rx[e]]:
                    kq[rx[e]] = rate_of(rx[e], k, var, ops, args, consts, lengths, q, t0 + step, stack)
        for e in range(rx.shape[0]):  # mass action, each reaction's entries added in order
            r = rx[e]
            b = reactants[r, 1]
            rate = mass_action(kq[r], ys[reactants[r, 0]], ys[b], b)
            if rate == 0.0:
                continue
            for i in range(ptr[r], ptr[r + 1]):
                kk[ent_s[i]] += weight * (ent_v[i] * rate)
        for s in range(n):
            acc[s] += stage_b[stage] * kk[s]
    for s in range(n):
        y[s] += tau * acc[s]


@jit
def react_fixed_rk(fix, tau, stage_c, stage_b, net, where):
    """One RK step of the reactions among stationary species alone, on every fixed cell.

    ``net`` as in :func:`react_pieces_rk` with ``rx`` the stationary-only reactions; ``fix`` is
    [nss, NZ, NY, NX] and the species vectors are global (mobile entries stay 0); ``where``
    (:class:`Where`) gives the cell centres and the start time.
    """
    reactants, rx, ptr, ent_s, ent_v = net.reactants, net.rx, net.ptr, net.ent_s, net.ent_v
    is_mob, local = net.is_mob, net.local
    rt = net.rates
    rk, rvar, rops, rargs, rconsts, rlengths, rany = rt.k, rt.var, rt.ops, rt.args, rt.consts, rt.lengths, rt.any_var
    origin, h, t0 = where.origin, where.h, where.t0
    n_species = is_mob.shape[0]
    y, ys, kk, acc = _rk_scratch(n_species)
    kq, q, stack = _rate_scratch(rt.k, rt.stack)
    nss, nz, ny, nx = fix.shape
    for kz in range(nz):
        for jy in range(ny):
            for ix in range(nx):
                for s in range(n_species):
                    y[s] = 0.0 if is_mob[s] else fix[local[s], kz, jy, ix]
                _locate(q, origin, h, ix, jy, kz)
                _rk_local(
                    y,
                    ys,
                    kk,
                    acc,
                    tau,
                    1.0,
                    stage_c,
                    stage_b,
                    reactants,
                    rx,
                    ptr,
                    ent_s,
                    ent_v,
                    rk,
                    rvar,
                    rops,
                    rargs,
                    rconsts,
                    rlengths,
                    rany,
                    kq,
                    q,
                    t0,
                    stack,
                )
                for s in range(n_species):
                    if not is_mob[s]:
                        fix[local[s], kz, jy, ix] = y[s]


#: the limiter code of :func:`_limited_slope`'s monotonised central slope, an int64 (a literal 3 in
#: the call made numba compile a second specialisation for the type Literal[int](3))
MONOTONISED_CENTRAL = np.int64(3)


@jit
def _limited_slope(a, b, limiter):
    """Slope from backward and forward differences: 0 upwind, 1 minmod, 2 van Leer, 3 monotonised
    central (the least diffusive of them: min(2|a|, 2|b|, |a + b| / 2) with their sign)."""
    if limiter == 0 or a * b <= 0.0:
        return 0.0
    if limiter == 1:
        return a if abs(a) < abs(b) else b
    if limiter == 3:
        m = min(2.0 * abs(a), 2.0 * abs(b), 0.5 * abs(a + b))
        return m if a > 0.0 else -m
    return 2.0 * a * b / (a + b)


@jit(parallel=True)
def flux_last_axis(x, u, D, h, mode, limiter, out, line_outflow, blocked, walls, closed_lo, closed_hi):
    r"""Add ``-(F_{i+1/2} - F_{i-1/2}) / h`` along the last axis of ``x`` [a, b, n] to ``out``.

    F = u+ x_L + u- x_R - D (x_{i+1} - x_i) / h with MUSCL states ``x_L``, ``x_R`` (limited
    slopes) and face velocities ``u`` [a, b, n + 1] (normal component [length/time]). Beyond the
    ends: OPEN a zero concentration (elements that cross leave), PERIODIC,
    REFLECTING (mirror values; the caller sets the wall velocities to 0). With ``walls`` True,
    ``blocked`` int8 [a, b, n] marks cells inside obstacles (0 free, 1 reflecting, 2 absorbing):
    a face between a free and a blocked cell carries nothing if reflecting; if absorbing, it is a
    sink held at zero concentration (the outward advective flux plus ``2 D x / h``), counted
    with the outflow; a free cell's slope toward a blocked neighbour is zero (a mirror). Lines
    run in parallel; ``line_outflow`` float64 [>= a * b] is scratch. Returns the outflow through
    the ends and absorbing faces, summed line by line in order (the same on any number of
    threads), divided by h [conc/time]. ``closed_lo`` / ``closed_hi``: the line's first / last
    face carries nothing and its ghosts mirror, whatever ``mode`` (the end of an active box
    inside the domain, :class:`adrswarm.macro.fv.flux.FluxSolver`).
    """
    na, nb, n = x.shape
    for line in prange(na * nb):
        ia = line // nb
        ib = line % nb
        cell = np.empty(n + 4)
        kind = np.zeros(n + 4, dtype=np.int8)
        for i in range(-2, n + 2):
            m = mode
            if (i < 0 and closed_lo) or (i >= n and closed_hi):
                m = REFLECTING
            if 0 <= i < n:
                v = x[ia, ib, i]
                if walls:
                    kind[i + 2] = blocked[ia, ib, i]
            elif m == OPEN:
                v = 0.0
            else:
                v = x[ia, ib, _wrap(i, n, m)]
                if walls:
                    kind[i + 2] = blocked[ia, ib, _wrap(i, n, m)]
            cell[i + 2] = v
        # limited slope of cells -1 .. n (slope[i + 1]), each used by its two faces
        slope = np.empty(n + 2)
        for i in range(n + 2):
            lo_diff = cell[i + 1] - cell[i]
            hi_diff = cell[i + 2] - cell[i + 1]
            if walls:
                if kind[i] != 0:
                    lo_diff = 0.0
                if kind[i + 2] != 0:
                    hi_diff = 0.0
            slope[i] = _limited_slope(lo_diff, hi_diff, limiter)
        prev = 0.0
        lost = 0.0
        for f in range(n + 1):
            # face f lies between cells f - 1 and f (indices shifted by 2 in ``cell``)
            if (f == 0 and closed_lo) or (f == n and closed_hi):
                if f > 0:
                    out[ia, ib, f - 1] += prev / h
                prev = 0.0
                continue
            c_m1 = cell[f + 1]
            c_0 = cell[f + 2]
            vel = u[ia, ib, f]
            k_m1 = kind[f + 1]
            k_0 = kind[f + 2]
            if walls and (k_m1 != 0 or k_0 != 0):
                flux = 0.0
                if k_m1 == 0 and k_0 == 2:  # free, then an absorbing obstacle
                    flux = (vel if vel > 0.0 else 0.0) * c_m1 + 2.0 * D * c_m1 / h
                    lost += flux / h
                elif k_m1 == 2 and k_0 == 0:
                    flux = (vel if vel < 0.0 else 0.0) * c_0 - 2.0 * D * c_0 / h
                    lost -= flux / h
                # the blocked cell gets nothing: what reaches an absorbing face is gone
                if f > 0 and k_m1 == 0:
                    out[ia, ib, f - 1] -= (flux - prev) / h
                prev = 0.0 if k_0 != 0 else flux
                continue
            left = c_m1 + 0.5 * slope[f]
            right = c_0 - 0.5 * slope[f + 1]
            flux = vel * left if vel > 0.0 else vel * right
            if not ((f == 0 or f == n) and mode == REFLECTING):
                flux -= D * (c_0 - c_m1) / h
            if f > 0:
                out[ia, ib, f - 1] -= (flux - prev) / h
            if f == 0:
                if mode != PERIODIC:
                    lost -= flux / h
            elif f == n:
                if mode != PERIODIC:
                    lost += flux / h
            prev = flux
        line_outflow[line] = lost
    outflow = 0.0
    for line in range(na * nb):
        outflow += line_outflow[line]
    return outflow


@jit(parallel=True)
def diffuse_last_axis(w, h, mode, out, line_outflow, blocked, walls):
    r"""Add ``-(F_{i+1/2} - F_{i-1/2}) / h`` with the Ito flux ``F = -(w_{i+1} - w_i) / h`` of
    ``w = D x`` [a, b, n] (D at the cell centres) along the last axis to ``out``: the diffusion
    of a D that varies, ``lap(D x)`` (docs/model.md 1.2). Ends and obstacles as in
    :func:`flux_last_axis` with ``u = 0``: OPEN a zero concentration beyond the end, PERIODIC,
    REFLECTING no flux; an absorbing obstacle face ``2 w / h`` out of the free cell. With a
    constant D it is :func:`flux_last_axis`'s diffusive part. Returns the outflow, as there."""
    na, nb, n = w.shape
    for line in prange(na * nb):
        ia = line // nb
        ib = line % nb
        prev = 0.0
        lost = 0.0
        for f in range(n + 1):
            # face f lies between cells f - 1 and f
            if 0 < f < n:
                w_m1, w_0 = w[ia, ib, f - 1], w[ia, ib, f]
                k_m1 = blocked[ia, ib, f - 1] if walls else 0
                k_0 = blocked[ia, ib, f] if walls else 0
            elif mode == PERIODIC:
                w_m1, w_0 = w[ia, ib, n - 1], w[ia, ib, 0]
                k_m1 = blocked[ia, ib, n - 1] if walls else 0
                k_0 = blocked[ia, ib, 0] if walls else 0
            elif mode == REFLECTING:
                w_m1, w_0, k_m1, k_0 = 0.0, 0.0, 1, 1
                if f == 0:
                    k_0 = blocked[ia, ib, 0] if walls else 0
                else:
                    k_m1 = blocked[ia, ib, n - 1] if walls else 0
            elif f == 0:  # OPEN: zero concentration beyond the end
                w_m1, w_0, k_m1 = 0.0, w[ia, ib, 0], 0
                k_0 = blocked[ia, ib, 0] if walls else 0
            else:
                w_m1, w_0, k_0 = w[ia, ib, n - 1], 0.0, 0
                k_m1 = blocked[ia, ib, n - 1] if walls else 0
            if k_m1 != 0 or k_0 != 0:
                flux = 0.0
                if k_m1 == 0 and k_0 == 2:  # free, then an absorbing obstacle
                    flux = 2.0 * w_m1 / h
                    lost += flux / h
                elif k_m1 == 2 and k_0 == 0:
                    flux = -2.0 * w_0 / h
                    lost -= flux / h
            else:
                flux = -(w_0 - w_m1) / h
                if mode != PERIODIC:
                    if f == 0:
                        lost -= flux / h
                    elif f == n:
                        lost += flux / h
            if f > 0 and k_m1 == 0:
                out[ia, ib, f - 1] -= (flux - prev) / h
            prev = 0.0 if k_0 != 0 else flux
        line_outflow[line] = lost
    outflow = 0.0
    for line in range(na * nb):
        outflow += line_outflow[line]
    return outflow


@jit(parallel=True)
def add_scaled(out, x, a, y):
    """out = x + a y, element by element (arrays of one shape; out may be x)."""
    o, xf, yf = out.ravel(), x.ravel(), y.ravel()
    for i in prange(o.shape[0]):
        o[i] = xf[i] + a * yf[i]


@jit(parallel=True)
def add_reaction_rates(x, out, net, where):
    """Add the mass-action rates R(x) of the reactions in ``net`` to ``out`` (both [ns, NZ, NY,
    NX], every species on one grid); ``net`` as in :func:`react_pieces_rk` (``local`` unused);
    variable rate constants are evaluated at the cell centres at time ``where.t0``."""
    k, reactants, rx, ptr, ent_s, ent_v = net.k, net.reactants, net.rx, net.ptr, net.ent_s, net.ent_v
    rt = net.rates
    var_k, ops, args, consts, lengths, stack_size = rt.var, rt.ops, rt.args, rt.consts, rt.lengths, rt.stack
    origin, h, t0 = where.origin, where.h, where.t0
    ns, nz, ny, nx = x.shape
    # Rows in parallel, reactions in order within each cell: the same sums on any thread count.
    for row in prange(nz * ny):
        kz = row // ny
        jy = row % ny
        pt = np.zeros(3)
        stack = np.zeros(stack_size)
        for q in range(rx.shape[0]):
            r = rx[q]
            a = reactants[r, 0]
            b = reactants[r, 1]
            var = var_k[r]
            for ix in range(nx):
                kr = k[r]
                if var:
                    _locate(pt, origin, h, ix, jy, kz)
                    kr = rate_of(r, k, var_k, ops, args, consts, lengths, pt, t0, stack)
                rate = mass_action(kr, x[a, kz, jy, ix], x[b, kz, jy, ix], b)
                if rate == 0.0:
                    continue
                for e in range(ptr[r], ptr[r + 1]):
                    out[ent_s[e], kz, jy, ix] += ent_v[e] * rate


# ---- co-moving grids (one per motion): reactions over the pieces of their overlaps, absorption
# at open sides, and the residual transport inside a grid.


@jit
def reacting_cells(fix, j_lo, j_hi, net, row_ptr):
    """The fixed cells of box ``j_lo..j_hi`` where a reaction of ``net`` can run: those holding
    some stationary reactant (all of them when a reaction has mobile reactants only), row by
    row (rows (y, z) in order, x ascending). Fills ``row_ptr`` int64 [rows + 1]; returns
    ``cols`` int64, row q's cells being ``cols[row_ptr[q]:row_ptr[q + 1]]``. Built once per
    reaction step and read by the :func:`react_pieces_rk` call of every piece: a reaction
    never makes a stationary reactant where none is (it has one of its own there or only mobile
    reactants), and a listed cell whose stationary reactants all reached zero reacts at rate 0.
    """
    is_mob, local, is_reactant = net.is_mob, net.local, net.is_reactant
    stat_r = np.flatnonzero(is_reactant & ~is_mob)
    for i in range(stat_r.shape[0]):
        stat_r[i] = local[stat_r[i]]
    ny = j_hi[1] - j_lo[1]
    rows = max(0, (j_hi[2] - j_lo[2]) * ny)
    cols = np.empty(max(0, rows * (j_hi[0] - j_lo[0])), dtype=np.int64)
    n = 0
    row_ptr[0] = 0
    for q in range(rows):
        fz = j_lo[2] + q // ny
        fy = j_lo[1] + q % ny
        for fx in range(j_lo[0], j_hi[0]):
            take = net.any_mobile_only
            if not take:
                for s in stat_r:
                    if fix[s, fz, fy, fx] != 0.0:
                        take = True
                        break
            if take:
                cols[n] = fx
                n += 1
        row_ptr[q + 1] = n
    return cols[:n]


@jit(parallel=True)
def react_pieces_rk(
    rob,
    fix,
    lost,
    grid_of,
    offs,
    periodic,
    j_lo,
    j_hi,
    row_ptr,
    cols,
    tau,
    weight,
    stage_c,
    stage_b,
    threshold,
    net,
    where,
):
    r"""One explicit RK step of length ``tau`` [time] on one piece of the grids' common overlap.

    Every fixed cell ``j`` of the box ``j_lo..j_hi`` (int64 [3], (x, y, z)) meets, on this piece
    (volume fraction ``weight`` of a cell), robot cell ``j + offs[g]`` of each grid g (int64
    [G, 3]; wrapped on ``periodic`` axes, none off the robot arrays). The piece reacts with those
    cell values: ``dx/dt = weight R(x)``, variable rate constants at the piece's centre in fixed
    cell j, ``where.origin + where.h * j``, from time ``where.t0``. Distinct fixed cells meet
    distinct robot cells, so rows run in parallel. ``rob`` [n_mob, nz, ny, nx] holds every
    grid's species (``grid_of`` [n_mob]); cells where every mobile reactant is <= ``threshold``
    are skipped, and only the cells listed by :func:`reacting_cells` are visited (``row_ptr``
    int64 [rows + 1], ``cols`` int64: row q's cells are ``cols[row_ptr[q]:row_ptr[q + 1]]``,
    ascending). Products on a grid with no cell there are added to ``lost`` [n_mob]
    (concentration; the grids are sized so it stays 0).
    """
    reactants, rx, ptr, ent_s, ent_v = net.reactants, net.rx, net.ptr, net.ent_s, net.ent_v
    is_mob, local, is_reactant = net.is_mob, net.local, net.is_reactant
    rt = net.rates
    rk, rvar, rops, rargs, rconsts, rlengths, rany = rt.k, rt.var, rt.ops, rt.args, rt.consts, rt.lengths, rt.any_var
    rstack = rt.stack
    origin, h, t0 = where.origin, where.h, where.t0
    any_source = net.any_source
    n_species = is_mob.shape[0]
    n_mob = rob.shape[0]
    n_grids = offs.shape[0]
    nrob = np.array([rob.shape[3], rob.shape[2], rob.shape[1]])
    ny = j_hi[1] - j_lo[1]
    rows = max(0, (j_hi[2] - j_lo[2]) * ny)
    row_lost = np.zeros((rows, n_mob))
    # rows in blocks, each with its own scratch (rows are independent: any split, the same values)
    n_blocks = min(rows, 64)
    for blk in prange(n_blocks):
        y, ys, kk, acc = _rk_scratch(n_species)
        kq, pt, stack = _rate_scratch(rk, rstack)
        rz = np.empty(n_grids, dtype=np.int64)
        ry = np.empty(n_grids, dtype=np.int64)
        rxi = np.empty(n_grids, dtype=np.int64)
        for q in range(blk * rows // n_blocks, (blk + 1) * rows // n_blocks):
            fz = j_lo[2] + q // ny
            fy = j_lo[1] + q % ny
            for g in range(n_grids):
                rz[g] = _shifted(fz, offs[g, 2], nrob[2], periodic[2])
                ry[g] = _shifted(fy, offs[g, 1], nrob[1], periodic[1])
            for c in range(row_ptr[q], row_ptr[q + 1]):
                fx = cols[c]
                big = 0.0
                for g in range(n_grids):
                    rxi[g] = _shifted(fx, offs[g, 0], nrob[0], periodic[0])
                for s in range(n_species):
                    if is_mob[s]:
                        ls = local[s]
                        g = grid_of[ls]
                        if rz[g] >= 0 and ry[g] >= 0 and rxi[g] >= 0:
                            y[s] = rob[ls, rz[g], ry[g], rxi[g]]
                        else:
                            y[s] = 0.0
                        if is_reactant[s]:
                            big = max(big, y[s])
                if big <= threshold and not any_source:
                    continue
                for s in range(n_species):
                    if not is_mob[s]:
                        y[s] = fix[local[s], fz, fy, fx]
                _locate(pt, origin, h, fx, fy, fz)
                _rk_local(
                    y,
                    ys,
                    kk,
                    acc,
                    tau,
                    weight,
                    stage_c,
                    stage_b,
                    reactants,
                    rx,
                    ptr,
                    ent_s,
                    ent_v,
                    rk,
                    rvar,
                    rops,
                    rargs,
                    rconsts,
                    rlengths,
                    rany,
                    kq,
                    pt,
                    t0,
                    stack,
                )
                for s in range(n_species):
                    ls = local[s]
                    if is_mob[s]:
                        g = grid_of[ls]
                        if rz[g] >= 0 and ry[g] >= 0 and rxi[g] >= 0:
                            rob[ls, rz[g], ry[g], rxi[g]] = y[s]
                        else:
                            row_lost[q, ls] += y[s]
                    else:
                        fix[ls, fz, fy, fx] = y[s]
    for q in range(rows):
        for s in range(n_mob):
            lost[s] += row_lost[q, s]


@jit
def absorb(rob, lo, hi, centre0, nfix, open_axis, left):
    """Move the robots of cells lying wholly past an open side into ``left``.

    rob : [ns, nz, ny, nx], one grid's species; lo, hi : int64 [3], the box holding its nonzero
    cells; centre0 : float64 [3], the centre of robot cell 0 in fixed-cell units (fixed cell j
    spans [j, j + 1)); nfix : int64 [3]; open_axis : bool [3]; left : float64 [ns] (summed
    concentration removed, added to). A cell that straddles a side stays (its inside part still
    meets the flowers; :func:`inside_sums` counts only that part as inside).
    """
    ns = rob.shape[0]
    for kz in range(lo[2], hi[2]):
        cz = centre0[2] + kz
        out_z = open_axis[2] and (cz + 0.5 <= 0.0 or cz - 0.5 >= nfix[2])
        for jy in range(lo[1], hi[1]):
            cy = centre0[1] + jy
            out_y = out_z or (open_axis[1] and (cy + 0.5 <= 0.0 or cy - 0.5 >= nfix[1]))
            for ix in range(lo[0], hi[0]):
                cx = centre0[0] + ix
                if out_y or (open_axis[0] and (cx + 0.5 <= 0.0 or cx - 0.5 >= nfix[0])):
                    for s in range(ns):
                        v = rob[s, kz, jy, ix]
                        if v != 0.0:
                            left[s] += v
                            rob[s, kz, jy, ix] = 0.0


@jit
def _inside(c, n):
    """The part of the cell [c - 1/2, c + 1/2) inside [0, n)."""
    return max(0.0, min(c + 0.5, float(n)) - max(c - 0.5, 0.0))


@jit
def inside_sums(rob, lo, hi, centre0, nfix, open_axis, inside, total):
    """Per species of one grid: the summed concentration inside the domain (cells straddling an
    open side by the part inside) into ``inside`` [ns], and the whole sum into ``total`` [ns]."""
    ns = rob.shape[0]
    for kz in range(lo[2], hi[2]):
        fz = _inside(centre0[2] + kz, nfix[2]) if open_axis[2] else 1.0
        for jy in range(lo[1], hi[1]):
            fy = fz * (_inside(centre0[1] + jy, nfix[1]) if open_axis[1] else 1.0)
            for ix in range(lo[0], hi[0]):
                f = fy * (_inside(centre0[0] + ix, nfix[0]) if open_axis[0] else 1.0)
                for s in range(ns):
                    v = rob[s, kz, jy, ix]
                    inside[s] += f * v
                    total[s] += v


@jit
def deposit_box(rob, lo, hi, shift, weight, nfix, periodic, refine, out):
    """Add ``weight`` times the robot fields [nsm, nz, ny, nx] in box ``lo..hi`` (x, y, z), each
    robot cell i put on fixed cell ``shift + i`` (one corner of the overlaps), to the output-grid
    averages ``out`` [nsm, NZ / rz, NY / ry, NX / refine]; what lies outside the fixed grid is
    skipped. With ``shift`` 0 and weight 1 on the fixed grid itself: its block means
    (:func:`adrswarm.macro.fv.grid.block_mean`)."""
    nsm = rob.shape[0]
    rz = refine if nfix[2] > 1 else 1
    ry = refine if nfix[1] > 1 else 1
    w = weight / (refine * ry * rz)
    for kz in range(lo[2], hi[2]):
        fz = _shifted(kz, shift[2], nfix[2], periodic[2])
        if fz < 0:
            continue
        for jy in range(lo[1], hi[1]):
            fy = _shifted(jy, shift[1], nfix[1], periodic[1])
            if fy < 0:
                continue
            for ix in range(lo[0], hi[0]):
                fx = _shifted(ix, shift[0], nfix[0], periodic[0])
                if fx < 0:
                    continue
                for s in range(nsm):
                    v = rob[s, kz, jy, ix]
                    if v != 0.0:
                        out[s, fz // rz, fy // ry, fx // refine] += w * v


@jit
def _swept(cell, slope, i, a, b):
    """Integral over [a, b] (cell-local coordinates in [0, 1]) of the linear profile of cell i."""
    return (b - a) * cell[i] + 0.5 * slope[i] * ((b - 0.5) ** 2 - (a - 0.5) ** 2)


@jit(parallel=True)
def remap_last_axis(x, dep, f_lo, f_hi, mode, out_line):
    r"""Conservative transport along the last axis of ``x`` [a, b, n] by swept regions.

    dep : float64 [a, b, n + 1], each face's departure distance in cells, ``(xi_f - xi_dep) / h``
    (positive: the face sweeps what lay upstream on its left). The flux through face f is the
    integral, over [xi_dep, xi_f], of the cells' linear profiles (monotonised-central slopes), so the update
    ``x_i -= F_{i+1} - F_i`` conserves mass exactly, is exact for any displacement of a field
    linear in each cell, and allows departure distances of several cells. Only faces
    ``f_lo..f_hi`` carry flux (the caller's range covers every nonzero cell and its reach).
    Beyond the ends: OPEN zero (what crosses leaves), REFLECTING zero (the caller sets the wall
    faces' distances to 0), PERIODIC wrapped (the caller passes every face, with face n's
    distance equal to face 0's). ``out_line`` [>= a * b] is scratch. Returns the
    mass that crossed the ends (summed concentration x cells), in line order.
    """
    na, nb, n = x.shape
    for line in prange(na * nb):
        ia = line // nb
        ib = line % nb
        pad = 2
        m = n + 2 * pad
        cell = np.zeros(m)
        for i in range(-pad, n + pad):
            if 0 <= i < n:
                cell[i + pad] = x[ia, ib, i]
            elif mode == PERIODIC:
                cell[i + pad] = x[ia, ib, i % n]
        slope = np.zeros(m)
        for i in range(1, m - 1):
            slope[i] = _limited_slope(cell[i] - cell[i - 1], cell[i + 1] - cell[i], MONOTONISED_CENTRAL)
        flux = np.zeros(n + 1)
        for f in range(f_lo, f_hi):
            d = dep[ia, ib, f]
            if d == 0.0:
                continue
            total = 0.0
            if d > 0.0:  # from the left: cells f - 1, f - 2, ...
                i = f - 1
                while d > 0.0:
                    part = min(d, 1.0)
                    total += _swept_value(cell, slope, i, n, pad, mode, 1.0 - part, 1.0)
                    d -= part
                    i -= 1
                flux[f] = total
            else:
                d = -d
                i = f
                while d > 0.0:
                    part = min(d, 1.0)
                    total += _swept_value(cell, slope, i, n, pad, mode, 0.0, part)
                    d -= part
                    i += 1
                flux[f] = -total
        lost = 0.0
        if mode != PERIODIC:
            lost = flux[n] - flux[0]
        for i in range(n):
            x[ia, ib, i] -= flux[i + 1] - flux[i]
        out_line[line] = lost
    total = 0.0
    for line in range(na * nb):
        total += out_line[line]
    return total


@jit
def _swept_value(cell, slope, i, n, pad, mode, a, b):
    """The swept integral over [a, b] of cell i (any index: beyond the ends by ``mode``)."""
    if 0 <= i < n:
        return _swept(cell, slope, i + pad, a, b)
    if mode == PERIODIC:
        j = i % n
        return _swept(cell, slope, j + pad, a, b)
    return 0.0
