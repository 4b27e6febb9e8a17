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
* :func:`react_cells_rk` advances the reactions by one explicit Runge-Kutta step between robot
  cells and the fixed cells they are paired with. A robot cell at fractional offset ``frac``
  overlaps up to ``2^d`` fixed cells; each overlap ("piece", volume fraction ``w``) reacts with
  its own pair of cell values, so the reaction terms are the exact integrals of the
  piecewise-constant fields and every reaction conserves what its stoichiometry conserves. The
  pieces of one corner (the same offset for every robot cell) pair the cells one to one, so the
  caller sweeps the corners symmetrically, each sweep cell by cell.
* :func:`react_fixed_rk` does the same for reactions among stationary species alone.
* :func:`deposit` adds the robot fields to the output grid through the same overlaps.
* :func:`flux_last_axis` and :func:`add_reaction_rates` make the right-hand side of the
  fixed-grid scheme: MUSCL upwind advective fluxes, central diffusive fluxes, local reactions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from adrswarm._jit import jit, prange
from adrswarm.numerics import OPEN, PERIODIC, REFLECTING

__all__ = [
    "ReactionTables",
    "diffuse_x",
    "diffuse_y",
    "active_box",
    "react_cells_rk",
    "react_fixed_rk",
    "deposit",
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
def _fixed_index(i, shift, n, periodic):
    """Fixed-grid index of robot index ``i`` paired at ``shift``; -1 outside an open grid."""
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
def _rates_piece(xg, k, reactants, rx, ptr, ent_s, ent_v, out_w, out_s, n_out):
    """Mass-action rates of reactions ``rx`` at species values ``xg``; appends (species, change)
    pairs to out_s/out_w. Returns the new number of entries."""
    for q in range(rx.shape[0]):
        r = rx[q]
        a = reactants[r, 0]
        b = reactants[r, 1]
        rate = k[r] * xg[a]
        if b >= 0:
            rate *= xg[b]
        if rate == 0.0:
            continue
        for e in range(ptr[r], ptr[r + 1]):
            out_s[n_out] = ent_s[e]
            out_w[n_out] = ent_v[e] * rate
            n_out += 1
    return n_out


@jit
def react_cells_rk(rob, fix, lost, box_lo, box_hi, n0, nfix, periodic, tau, weight, stage_c, stage_b, threshold, net):
    r"""One explicit RK step of length ``tau`` [time] of the reactions between matched cells.

    Robot cell i (box ``box_lo..box_hi``, (x, y, z) order) is paired with fixed cell ``n0 + i``
    (wrapped on periodic axes; none when outside the fixed grid ``nfix``), and the pair reacts as
    a piece of volume fraction ``weight``: ``dx/dt = weight R(x_robot, x_fixed)``. The pairs are
    disjoint, so the step is done cell by cell. ``y_i = y + c_i tau k_{i-1}``,
    ``y += tau sum b_i k_i`` (Heun and classical RK4 fit this form). Robot cells whose every
    concentration is <= ``threshold`` are skipped; stationary products made outside the fixed grid
    are added to ``lost`` [nss] [mass/volume]. ``net`` = (k, reactants, rx, ptr, ent_s, ent_v,
    is_mob, local, any_mobile_only): the reactions ``rx`` that have a mobile reactant.
    """
    k, reactants, rx, ptr, ent_s, ent_v = net.k, net.reactants, net.rx, net.ptr, net.ent_s, net.ent_v
    is_mob, local, any_mobile_only = net.is_mob, net.local, net.any_mobile_only
    n_species = is_mob.shape[0]
    nsm = rob.shape[0]
    max_entries = ent_s.shape[0] + 1
    buf_w = np.zeros(max_entries)
    buf_s = np.zeros(max_entries, dtype=np.int64)
    y = np.zeros(n_species)
    ys = np.zeros(n_species)
    kk = np.zeros(n_species)
    acc = np.zeros(n_species)
    for kz in range(box_lo[2], box_hi[2]):
        fz = _fixed_index(kz, n0[2], nfix[2], periodic[2])
        for jy in range(box_lo[1], box_hi[1]):
            fy = _fixed_index(jy, n0[1], nfix[1], periodic[1])
            for ix in range(box_lo[0], box_hi[0]):
                big = 0.0
                for s in range(nsm):
                    big = max(big, rob[s, kz, jy, ix])
                if big <= threshold:
                    continue
                fx = _fixed_index(ix, n0[0], nfix[0], periodic[0])
                inside = fz >= 0 and fy >= 0 and fx >= 0
                any_stat = False
                for s in range(n_species):
                    if is_mob[s]:
                        y[s] = rob[local[s], kz, jy, ix]
                    elif inside:
                        y[s] = fix[local[s], fz, fy, fx]
                        if y[s] != 0.0:
                            any_stat = True
                    else:
                        y[s] = 0.0
                if not any_stat and not any_mobile_only:
                    continue
                _rk_local(
                    y, ys, kk, acc, tau, weight, stage_c, stage_b, k, reactants, rx, ptr, ent_s, ent_v, buf_w, buf_s
                )
                for s in range(n_species):
                    if is_mob[s]:
                        rob[local[s], kz, jy, ix] = y[s]
                    elif inside:
                        fix[local[s], fz, fy, fx] = y[s]
                    else:
                        lost[local[s]] += y[s]


@jit
def _rk_local(y, ys, kk, acc, tau, weight, stage_c, stage_b, k, reactants, rx, ptr, ent_s, ent_v, buf_w, buf_s):
    """In place: y [n_species] advanced by one RK step of ``dy/dt = weight R(y)``."""
    n = y.shape[0]
    for s in range(n):
        acc[s] = 0.0
        kk[s] = 0.0
    for stage in range(stage_c.shape[0]):
        step = stage_c[stage] * tau
        for s in range(n):
            ys[s] = y[s] + step * kk[s]
            kk[s] = 0.0
        n_out = _rates_piece(ys, k, reactants, rx, ptr, ent_s, ent_v, buf_w, buf_s, 0)
        for e in range(n_out):
            kk[buf_s[e]] += weight * buf_w[e]
        for s in range(n):
            acc[s] += stage_b[stage] * kk[s]
    for s in range(n):
        y[s] += tau * acc[s]


@jit
def react_fixed_rk(fix, tau, stage_c, stage_b, net):
    """One RK step of the reactions among stationary species alone, on every fixed cell.

    ``net`` as in :func:`react_cells_rk` with ``rx`` the stationary-only reactions; ``fix`` is
    [nss, NZ, NY, NX] and the species vectors are global (mobile entries stay 0).
    """
    k, reactants, rx, ptr, ent_s, ent_v = net.k, net.reactants, net.rx, net.ptr, net.ent_s, net.ent_v
    is_mob, local = net.is_mob, net.local
    n_species = is_mob.shape[0]
    max_entries = ent_s.shape[0] + 1
    buf_w = np.zeros(max_entries)
    buf_s = np.zeros(max_entries, dtype=np.int64)
    y = np.zeros(n_species)
    ys = np.zeros(n_species)
    kk = np.zeros(n_species)
    acc = np.zeros(n_species)
    nss, nz, ny, nx = fix.shape
    for kz in range(nz):
        for jy in range(ny):
            for ix in range(nx):
                for s in range(n_species):
                    y[s] = 0.0 if is_mob[s] else fix[local[s], kz, jy, ix]
                _rk_local(y, ys, kk, acc, tau, 1.0, stage_c, stage_b, k, reactants, rx, ptr, ent_s, ent_v, buf_w, buf_s)
                for s in range(n_species):
                    if not is_mob[s]:
                        fix[local[s], kz, jy, ix] = y[s]


@jit
def deposit(rob, shift, weight, nfix, periodic, refine, out):
    """Add ``weight`` times the robot fields [nsm, nz, ny, nx], each robot cell i put on fixed
    cell ``shift + i`` (one corner of the overlaps), to the output-grid averages ``out``
    [nsm, NZ / rz, NY / ry, NX / refine]; what lies outside the fixed grid is skipped."""
    nsm, nz, ny, nx = rob.shape
    rz = refine if nfix[2] > 1 else 1
    ry = refine if nfix[1] > 1 else 1
    w = weight / (refine * ry * rz)
    for kz in range(nz):
        fz = _fixed_index(kz, shift[2], nfix[2], periodic[2])
        if fz < 0:
            continue
        for jy in range(ny):
            fy = _fixed_index(jy, shift[1], nfix[1], periodic[1])
            if fy < 0:
                continue
            for ix in range(nx):
                fx = _fixed_index(ix, shift[0], nfix[0], periodic[0])
                if fx < 0:
                    continue
                for s in range(nsm):
                    out[s, fz // rz, fy // ry, fx // refine] += w * rob[s, kz, jy, ix]


@jit
def _limited_slope(a, b, limiter):
    """Slope from backward and forward differences: 0 upwind, 1 minmod, 2 van Leer."""
    if limiter == 0 or a * b <= 0.0:
        return 0.0
    if limiter == 1:
        return a if abs(a) < abs(b) else b
    return 2.0 * a * b / (a + b)


@jit(parallel=True)
def flux_last_axis(x, u, D, h, mode, limiter, out, line_outflow):
    r"""Add ``-(F_{i+1/2} - F_{i-1/2}) / h`` along the last axis of ``x`` [a, b, n] to ``out``.

    F = u+ x_L + u- x_R - D (x_{i+1} - x_i) / h with MUSCL states ``x_L``, ``x_R`` (limited
    slopes) and face velocities ``u`` [a, b, n + 1] (normal component [length/time]). Beyond the
    ends: OPEN a zero concentration (elements that cross leave), PERIODIC,
    REFLECTING (mirror values; the caller sets the wall velocities to 0). Lines run in
    parallel; ``line_outflow`` float64 [>= a * b] is scratch. Returns the outflow through the
    ends, summed line by line in order (the same on any number of threads), divided by h
    [conc/time].
    """
    na, nb, n = x.shape
    for line in prange(na * nb):
        ia = line // nb
        ib = line % nb
        cell = np.empty(n + 4)
        for i in range(-2, n + 2):
            if 0 <= i < n:
                v = x[ia, ib, i]
            elif mode == OPEN:
                v = 0.0
            else:
                v = x[ia, ib, _wrap(i, n, mode)]
            cell[i + 2] = v
        # limited slope of cells -1 .. n (slope[i + 1]), each used by its two faces
        slope = np.empty(n + 2)
        for i in range(n + 2):
            slope[i] = _limited_slope(cell[i + 1] - cell[i], cell[i + 2] - cell[i + 1], limiter)
        prev = 0.0
        lost = 0.0
        for f in range(n + 1):
            # face f lies between cells f - 1 and f (indices shifted by 2 in ``cell``)
            c_m1 = cell[f + 1]
            c_0 = cell[f + 2]
            left = c_m1 + 0.5 * slope[f]
            right = c_0 - 0.5 * slope[f + 1]
            vel = u[ia, ib, f]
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
def add_scaled(out, x, a, y):
    """out = x + a y, element by element (arrays of one shape; out may be x)."""
    o, xf, yf = out.ravel(), x.ravel(), y.ravel()
    for i in prange(o.shape[0]):
        o[i] = xf[i] + a * yf[i]


@jit(parallel=True)
def add_reaction_rates(x, out, net):
    """Add the mass-action rates R(x) of the reactions in ``net`` to ``out`` (both [ns, NZ, NY,
    NX], every species on one grid); ``net`` as in :func:`react_cells_rk` (``local`` unused)."""
    k, reactants, rx, ptr, ent_s, ent_v = net.k, net.reactants, net.rx, net.ptr, net.ent_s, net.ent_v
    ns, nz, ny, nx = x.shape
    # Rows in parallel, reactions in order within each cell: the same sums on any thread count.
    for row in prange(nz * ny):
        kz = row // ny
        jy = row % ny
        for q in range(rx.shape[0]):
            r = rx[q]
            a = reactants[r, 0]
            b = reactants[r, 1]
            for ix in range(nx):
                rate = k[r] * x[a, kz, jy, ix]
                if b >= 0:
                    rate *= x[b, kz, jy, ix]
                if rate == 0.0:
                    continue
                for e in range(ptr[r], ptr[r + 1]):
                    out[ent_s[e], kz, jy, ix] += ent_v[e] * rate
