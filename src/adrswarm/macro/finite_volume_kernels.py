r"""Numba kernels of the finite-volume macro backend (arrays only; see :mod:`.finite_volume`).

Kernel contract
---------------
Fields are float64 ``[n_species, nz, ny, nx]`` (1-D and 2-D problems use size-1 axes). Boxes are
int64 ``[3]`` in (x, y, z) order, half-open ``[lo, hi)``. Boundary modes per axis: 0 open (mass
that leaves the array is dropped and returned), 1 periodic, 2 reflecting (mirror).

* :func:`diffuse_last_axis` applies, in place, the semi-discrete heat kernel
  ``exp(D dt L_h)`` (``L_h`` the 3-point Laplacian) along the last axis to the cells of a box;
  cells outside the box keep their value and receive what the box spreads into them.
* :func:`react_rk` advances the reactions by one explicit Runge-Kutta step on the co-moving
  robot grid and the fixed grid together. A robot cell at fractional offset ``frac`` overlaps up
  to ``2^d`` fixed cells; each overlap ("piece", volume fraction ``w``) reacts with its own pair of
  cell values, so the reaction terms are the exact integrals of the piecewise-constant fields and
  every reaction conserves what its stoichiometry conserves.
* :func:`flux_rhs` is the right-hand side of the fixed-grid scheme: MUSCL upwind advective
  fluxes, central diffusive fluxes and local reactions.
"""

from __future__ import annotations

import numpy as np

from adrswarm._jit import jit

__all__ = ["diffuse_last_axis", "active_box", "react_rk", "react_cells_rk"]


@jit
def _wrap(i, n, mode):
    """Index ``i`` mapped into ``[0, n)`` by the boundary mode; -1 when it leaves (open)."""
    if 0 <= i < n:
        return i
    if mode == 1:
        return i % n
    if mode == 2:
        period = 2 * n
        i = i % period
        return i if i < n else period - 1 - i
    return -1


@jit
def diffuse_last_axis(field, lo, hi, kern, taps, mode, line):
    """Diffuse ``field`` [ns, a, b, n] along its last axis for the cells of box ``lo..hi``.

    lo, hi : int64 [3], box in (last, middle, first spatial axis) order; kern : float64
    [ns, 2 T_max + 1], normalised kernel of each species centred at T_max; taps : int64 [ns],
    half-width T_s used; mode : boundary mode of this axis; line : float64 [n] scratch.
    Returns the mass (sum of values) that left through open ends.
    """
    ns = field.shape[0]
    n = field.shape[3]
    centre = (kern.shape[1] - 1) // 2
    lost = 0.0
    for s in range(ns):
        t_s = taps[s]
        if t_s == 0:
            continue
        if mode == 0:
            glo = max(0, lo[0] - t_s)
            ghi = min(n, hi[0] + t_s)
        else:
            glo = 0
            ghi = n
        for k in range(lo[2], hi[2]):
            for j in range(lo[1], hi[1]):
                row = field[s, k, j]
                for i in range(glo, ghi):
                    line[i] = row[i]
                for i in range(lo[0], hi[0]):
                    v = row[i]
                    if v == 0.0:
                        continue
                    line[i] -= v
                    for t in range(-t_s, t_s + 1):
                        target = _wrap(i + t, n, mode)
                        if target < 0:
                            lost += kern[s, centre + t] * v
                        else:
                            line[target] += kern[s, centre + t] * v
                for i in range(glo, ghi):
                    row[i] = line[i]
    return lost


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
def _react_rhs(
    rob, fix, krob, kfix, lost, lost_weight, box_lo, box_hi, win, win_len, n0, frac, nfix, periodic,
    threshold, any_mobile_only, k, reactants, mob_rx, stat_rx, ptr, ent_s, ent_v, is_mob, local, xg, buf_w, buf_s,
):
    """Reaction rates d/dt of robot cells in the box (krob) and fixed cells of the window (kfix)."""
    nsm = rob.shape[0]
    nss = fix.shape[0]
    for s in range(nsm):
        for kz in range(box_lo[2], box_hi[2]):
            for jy in range(box_lo[1], box_hi[1]):
                for ix in range(box_lo[0], box_hi[0]):
                    krob[s, kz, jy, ix] = 0.0
    for s in range(nss):
        for c in range(win_len[2]):
            for b in range(win_len[1]):
                for a in range(win_len[0]):
                    kfix[s, win[2, c], win[1, b], win[0, a]] = 0.0
    n_species = is_mob.shape[0]
    ncz = 2 if frac[2] > 0.0 else 1
    ncy = 2 if frac[1] > 0.0 else 1
    ncx = 2 if frac[0] > 0.0 else 1
    if mob_rx.shape[0] > 0:
        for kz in range(box_lo[2], box_hi[2]):
            for jy in range(box_lo[1], box_hi[1]):
                for ix in range(box_lo[0], box_hi[0]):
                    big = 0.0
                    for s in range(nsm):
                        big = max(big, rob[s, kz, jy, ix])
                    if big <= threshold:
                        continue
                    for cz in range(ncz):
                        wz = 1.0 - frac[2] if cz == 0 else frac[2]
                        fz = n0[2] + kz + cz
                        if periodic[2]:
                            fz %= nfix[2]
                        outz = fz < 0 or fz >= nfix[2]
                        for cy in range(ncy):
                            wy = 1.0 - frac[1] if cy == 0 else frac[1]
                            fy = n0[1] + jy + cy
                            if periodic[1]:
                                fy %= nfix[1]
                            outy = fy < 0 or fy >= nfix[1]
                            for cx in range(ncx):
                                wx = 1.0 - frac[0] if cx == 0 else frac[0]
                                fx = n0[0] + ix + cx
                                if periodic[0]:
                                    fx %= nfix[0]
                                outx = fx < 0 or fx >= nfix[0]
                                inside = not (outx or outy or outz)
                                w = wx * wy * wz
                                any_stat = False
                                for s in range(n_species):
                                    if is_mob[s]:
                                        xg[s] = rob[local[s], kz, jy, ix]
                                    elif inside:
                                        xg[s] = fix[local[s], fz, fy, fx]
                                        if xg[s] != 0.0:
                                            any_stat = True
                                    else:
                                        xg[s] = 0.0
                                if not any_stat and not any_mobile_only:
                                    continue
                                n_out = _rates_piece(xg, k, reactants, mob_rx, ptr, ent_s, ent_v, buf_w, buf_s, 0)
                                for e in range(n_out):
                                    s = buf_s[e]
                                    v = buf_w[e] * w
                                    if is_mob[s]:
                                        krob[local[s], kz, jy, ix] += v
                                    elif inside:
                                        kfix[local[s], fz, fy, fx] += v
                                    else:
                                        lost[local[s]] += v * lost_weight
    if stat_rx.shape[0] > 0:
        for c in range(win_len[2]):
            for b in range(win_len[1]):
                for a in range(win_len[0]):
                    fz = win[2, c]
                    fy = win[1, b]
                    fx = win[0, a]
                    for s in range(n_species):
                        xg[s] = 0.0 if is_mob[s] else fix[local[s], fz, fy, fx]
                    n_out = _rates_piece(xg, k, reactants, stat_rx, ptr, ent_s, ent_v, buf_w, buf_s, 0)
                    for e in range(n_out):
                        s = buf_s[e]
                        kfix[local[s], fz, fy, fx] += buf_w[e]


@jit
def react_rk(
    rob, fix, srob, sfix, krob, kfix, arob, afix, lost, box_lo, box_hi, win, win_len, n0, frac, nfix, periodic,
    tau, stage_c, stage_b, threshold, any_mobile_only, k, reactants, mob_rx, stat_rx, ptr, ent_s, ent_v, is_mob, local,
):
    r"""One explicit RK step of length ``tau`` [time] of the reactions, in place on rob and fix.

    rob : [nsm, ...] robot grid; fix : [nss, NZ, NY, NX] fixed grid; srob/sfix, krob/kfix,
    arob/afix : scratch of the same shapes (stage state, stage rate, accumulated rate).
    box : robot cells to react; win [3, m], win_len [3] : fixed-grid indices per axis (x, y, z)
    that the box's pieces touch; n0 [3] int, frac [3] : robot cell i covers fixed cells
    ``n0 + i`` (volume fraction 1 - frac) and ``n0 + i + 1`` (frac). The scheme is
    ``y_i = y + c_i tau k_{i-1}``, ``y += tau sum b_i k_i`` (Heun and classical RK4 fit this form).
    lost [nss] accumulates stationary products created outside the fixed grid [mass/volume].
    """
    nsm = rob.shape[0]
    nss = fix.shape[0]
    n_species = is_mob.shape[0]
    xg = np.zeros(n_species)
    max_entries = ent_s.shape[0] + 1
    buf_w = np.zeros(max_entries)
    buf_s = np.zeros(max_entries, dtype=np.int64)
    for s in range(nsm):
        for kz in range(box_lo[2], box_hi[2]):
            for jy in range(box_lo[1], box_hi[1]):
                for ix in range(box_lo[0], box_hi[0]):
                    arob[s, kz, jy, ix] = 0.0
    for s in range(nss):
        for c in range(win_len[2]):
            for b in range(win_len[1]):
                for a in range(win_len[0]):
                    afix[s, win[2, c], win[1, b], win[0, a]] = 0.0
    for stage in range(stage_c.shape[0]):
        weight = stage_b[stage]
        if stage == 0:
            _react_rhs(rob, fix, krob, kfix, lost, weight * tau, box_lo, box_hi, win, win_len, n0, frac, nfix,
                       periodic, threshold, any_mobile_only, k, reactants, mob_rx, stat_rx, ptr, ent_s, ent_v,
                       is_mob, local, xg, buf_w, buf_s)
        else:
            step = stage_c[stage] * tau
            for s in range(nsm):
                for kz in range(box_lo[2], box_hi[2]):
                    for jy in range(box_lo[1], box_hi[1]):
                        for ix in range(box_lo[0], box_hi[0]):
                            srob[s, kz, jy, ix] = rob[s, kz, jy, ix] + step * krob[s, kz, jy, ix]
            for s in range(nss):
                for c in range(win_len[2]):
                    for b in range(win_len[1]):
                        for a in range(win_len[0]):
                            z, y, x = win[2, c], win[1, b], win[0, a]
                            sfix[s, z, y, x] = fix[s, z, y, x] + step * kfix[s, z, y, x]
            _react_rhs(srob, sfix, krob, kfix, lost, weight * tau, box_lo, box_hi, win, win_len, n0, frac, nfix,
                       periodic, threshold, any_mobile_only, k, reactants, mob_rx, stat_rx, ptr, ent_s, ent_v,
                       is_mob, local, xg, buf_w, buf_s)
        for s in range(nsm):
            for kz in range(box_lo[2], box_hi[2]):
                for jy in range(box_lo[1], box_hi[1]):
                    for ix in range(box_lo[0], box_hi[0]):
                        arob[s, kz, jy, ix] += weight * krob[s, kz, jy, ix]
        for s in range(nss):
            for c in range(win_len[2]):
                for b in range(win_len[1]):
                    for a in range(win_len[0]):
                        z, y, x = win[2, c], win[1, b], win[0, a]
                        afix[s, z, y, x] += weight * kfix[s, z, y, x]
    for s in range(nsm):
        for kz in range(box_lo[2], box_hi[2]):
            for jy in range(box_lo[1], box_hi[1]):
                for ix in range(box_lo[0], box_hi[0]):
                    rob[s, kz, jy, ix] += tau * arob[s, kz, jy, ix]
    for s in range(nss):
        for c in range(win_len[2]):
            for b in range(win_len[1]):
                for a in range(win_len[0]):
                    z, y, x = win[2, c], win[1, b], win[0, a]
                    fix[s, z, y, x] += tau * afix[s, z, y, x]


@jit
def react_cells_rk(
    rob, fix, lost, box_lo, box_hi, n0, nfix, periodic, tau, stage_c, stage_b, threshold, any_mobile_only,
    k, reactants, mob_rx, ptr, ent_s, ent_v, is_mob, local,
):
    r""":func:`react_rk` for a robot grid on whole fixed cells (frac = 0 on every axis).

    Each robot cell then overlaps exactly one fixed cell and no fixed cell is shared, so the
    Runge-Kutta step is done cell by cell; the result equals :func:`react_rk`'s. Reactions of
    stationary species alone must be absent (they act where no robot cell is).
    """
    n_species = is_mob.shape[0]
    nsm = rob.shape[0]
    n_stage = stage_c.shape[0]
    max_entries = ent_s.shape[0] + 1
    buf_w = np.zeros(max_entries)
    buf_s = np.zeros(max_entries, dtype=np.int64)
    y = np.zeros(n_species)
    ys = np.zeros(n_species)
    kk = np.zeros(n_species)
    acc = np.zeros(n_species)
    for kz in range(box_lo[2], box_hi[2]):
        fz = n0[2] + kz
        if periodic[2]:
            fz %= nfix[2]
        outz = fz < 0 or fz >= nfix[2]
        for jy in range(box_lo[1], box_hi[1]):
            fy = n0[1] + jy
            if periodic[1]:
                fy %= nfix[1]
            outy = fy < 0 or fy >= nfix[1]
            for ix in range(box_lo[0], box_hi[0]):
                big = 0.0
                for s in range(nsm):
                    big = max(big, rob[s, kz, jy, ix])
                if big <= threshold:
                    continue
                fx = n0[0] + ix
                if periodic[0]:
                    fx %= nfix[0]
                inside = not (outz or outy or fx < 0 or fx >= nfix[0])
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
                for s in range(n_species):
                    acc[s] = 0.0
                for stage in range(n_stage):
                    step = stage_c[stage] * tau
                    for s in range(n_species):
                        ys[s] = y[s] + step * kk[s] if stage > 0 else y[s]
                        kk[s] = 0.0
                    n_out = _rates_piece(ys, k, reactants, mob_rx, ptr, ent_s, ent_v, buf_w, buf_s, 0)
                    for e in range(n_out):
                        kk[buf_s[e]] += buf_w[e]
                    for s in range(n_species):
                        acc[s] += stage_b[stage] * kk[s]
                for s in range(n_species):
                    if is_mob[s]:
                        rob[local[s], kz, jy, ix] = y[s] + tau * acc[s]
                    elif inside:
                        fix[local[s], fz, fy, fx] = y[s] + tau * acc[s]
                    else:
                        lost[local[s]] += tau * acc[s]
