r"""The SPH method's numba-compiled code (docs/model.md section 4); arrays and scalars only.

Kernel contract
---------------
* Positions are ``float64 [n, d]``; a set's values are ``float64 [n, m]`` (particle-major, the
  ``m`` species of the set contiguous, so the inner species loops vectorise).
* The smoothing kernel is the cubic spline (22) with effective smoothing length ``hk`` (``hk = h``
  for ``kappa = 2``; support ``2 hk``) and prefactor ``alpha = c_d / hk^d``.
* Neighbour lists are CSR: the neighbours of particle ``i`` are ``idx[ptr[i]:ptr[i + 1]]`` (``i``
  itself included), in the cell-list order of :mod:`adrswarm.neighbors`, so every sum runs in a
  fixed order and results do not depend on threads.
* Kernels write into ``out`` arrays given by the caller; ``out`` is added to (``+=``) unless the
  docstring says it is overwritten. Overflowing a fixed buffer returns ``BUFFER_OVERFLOW`` (the caller grows
  the buffer and calls again), never raises.
"""

from __future__ import annotations

import numpy as np

from adrswarm._jit import jit
from adrswarm.interpreter import eval_program
from adrswarm.neighbors import BUFFER_OVERFLOW, query_radius
from adrswarm.rates import mass_action

#: Normalisation constants c_d of the cubic spline in 1, 2, 3 D: alpha_d = c_d / h^d (eq. (22)).
SPLINE_NORM = (1.0, 15.0 / (7.0 * np.pi), 3.0 / (2.0 * np.pi))


@jit
def spline_w(r, hk, alpha):
    """Cubic spline w(r) [1/length^d]; r >= 0 [length]."""
    q = r / hk
    if q < 1.0:
        return alpha * (2.0 / 3.0 - q * q + 0.5 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return alpha * t * t * t / 6.0
    return 0.0


@jit
def spline_dw(r, hk, alpha):
    """dw/dr [1/length^(d+1)]."""
    q = r / hk
    if q < 1.0:
        return alpha * (-2.0 * q + 1.5 * q * q) / hk
    if q < 2.0:
        t = 2.0 - q
        return -alpha * 0.5 * t * t / hk
    return 0.0


@jit
def spline_on_array(r, hk, alpha, derivative, out):
    """w(r) (or dw/dr when ``derivative``) of the flat float64 array r into out (same shape)."""
    for i in range(r.shape[0]):
        out[i] = spline_dw(r[i], hk, alpha) if derivative else spline_w(r[i], hk, alpha)


@jit
def spline_f(r, hk, alpha):
    """F(r) = -w'(r) / r >= 0 [1/length^(d+2)], finite at r = 0 (eq. (16))."""
    q = r / hk
    if q < 1.0:
        return alpha * (2.0 - 1.5 * q) / (hk * hk)
    if q < 2.0:
        t = 2.0 - q
        return alpha * 0.5 * t * t / (q * hk * hk)
    return 0.0


@jit
def distance(a, b, shift):
    """|a - (b + shift)| for points a, b [d] and a shift [d]."""
    s = 0.0
    for k in range(a.shape[0]):
        diff = a[k] - b[k] - shift[k]
        s += diff * diff
    return np.sqrt(s)


@jit
def neighbour_csr(queries, points, starts, order, lower, cell_size, shape, radius):
    """For each query point, the points within ``radius`` (<= cell_size) as CSR
    ``(ptr [nq+1], idx, dist)``; ``points`` is what the cell list was built over."""
    nq, d = queries.shape
    buf = np.empty(max(points.shape[0], 1), dtype=np.int64)
    counts = np.zeros(nq + 1, dtype=np.int64)
    for i in range(nq):
        counts[i + 1] = query_radius(points, starts, order, lower, cell_size, shape, queries[i], radius, buf)
    ptr = np.cumsum(counts)
    idx = np.empty(ptr[nq], dtype=np.int64)
    dist = np.empty(ptr[nq], dtype=np.float64)
    zero = np.zeros(d)
    for i in range(nq):
        m = query_radius(points, starts, order, lower, cell_size, shape, queries[i], radius, buf)
        for p in range(m):
            j = buf[p]
            idx[ptr[i] + p] = j
            dist[ptr[i] + p] = distance(queries[i], points[j], zero)
    return ptr, idx, dist


@jit
def number_density(ptr, dist, hk, alpha, out):
    """n_i = sum_j w(r_ij) over the CSR list (eq. (12)); overwrites out [n] [1/length^d]."""
    for i in range(out.shape[0]):
        s = 0.0
        for p in range(ptr[i], ptr[i + 1]):
            s += spline_w(dist[p], hk, alpha)
        out[i] = s


@jit
def laplacian_coefficients(ptr, idx, dist, n, hk, alpha, out):
    """c_ij = (n_i + n_j) / (n_i n_j) F(r_ij) for each CSR entry, 0 for j = i (eq. (17));
    overwrites out [nnz]; returns max_i sum_j c_ij [1/length^2]."""
    worst = 0.0
    for i in range(n.shape[0]):
        row = 0.0
        for p in range(ptr[i], ptr[i + 1]):
            j = idx[p]
            if j == i:
                out[p] = 0.0
            else:
                out[p] = (n[i] + n[j]) / (n[i] * n[j]) * spline_f(dist[p], hk, alpha)
                row += out[p]
        worst = max(worst, row)
    return worst


@jit
def half_pairs(ptr, idx, coef):
    """The CSR entries with j > i as pair arrays ``(i [np], j [np], c [np])`` (c_ij = c_ji)."""
    n = ptr.shape[0] - 1
    count = 0
    for i in range(n):
        for p in range(ptr[i], ptr[i + 1]):
            if idx[p] > i:
                count += 1
    pi = np.empty(count, dtype=np.int64)
    pj = np.empty(count, dtype=np.int64)
    pc = np.empty(count, dtype=np.float64)
    k = 0
    for i in range(n):
        for p in range(ptr[i], ptr[i + 1]):
            if idx[p] > i:
                pi[k] = i
                pj[k] = idx[p]
                pc[k] = coef[p]
                k += 1
    return pi, pj, pc


@jit
def add_laplacian(pi, pj, pc, x, D, out):
    """out[i, s] += D_s sum_j c_ij (x_js - x_is) (eq. (17)) over pairs i < j, each visited once
    (the harmonic-mean coefficients are symmetric); x, out [n, m], D [m]."""
    m = x.shape[1]
    if m == 4:
        # Unrolled: four species (the paper's robots) without an inner loop, 1.6x faster.
        d0, d1, d2, d3 = D[0], D[1], D[2], D[3]
        for p in range(pi.shape[0]):
            i = pi[p]
            j = pj[p]
            c = pc[p]
            f0 = c * (x[j, 0] - x[i, 0])
            f1 = c * (x[j, 1] - x[i, 1])
            f2 = c * (x[j, 2] - x[i, 2])
            f3 = c * (x[j, 3] - x[i, 3])
            out[i, 0] += d0 * f0
            out[i, 1] += d1 * f1
            out[i, 2] += d2 * f2
            out[i, 3] += d3 * f3
            out[j, 0] -= d0 * f0
            out[j, 1] -= d1 * f1
            out[j, 2] -= d2 * f2
            out[j, 3] -= d3 * f3
        return
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        c = pc[p]
        for s in range(m):
            f = c * D[s] * (x[j, s] - x[i, s])
            out[i, s] += f
            out[j, s] -= f


@jit
def cross_pairs(
    p_pos,
    p_shift,
    p_active,
    q_ref,
    q_shift,
    q_starts,
    q_order,
    q_lower,
    cell_size,
    q_shape,
    q_mask,
    radius,
    buf,
    out_p,
    out_q,
):
    """Pairs closer than ``radius`` between particles ``p_active`` of set P (positions ``p_pos +
    p_shift``) and the masked particles of set Q, whose cell list was built over ``q_ref`` (Q's
    positions are ``q_ref + q_shift``).

    Writes pair ``k`` as ``(out_p[k], out_q[k])``; returns the number of pairs, or BUFFER_OVERFLOW if ``buf``
    or the out arrays are too small.
    """
    d = p_pos.shape[1]
    q = np.empty(d)
    n_pairs = 0
    for a in range(p_active.shape[0]):
        i = p_active[a]
        for k in range(d):
            q[k] = p_pos[i, k] + p_shift[k] - q_shift[k]
        m = query_radius(q_ref, q_starts, q_order, q_lower, cell_size, q_shape, q, radius, buf)
        if m == BUFFER_OVERFLOW:
            return BUFFER_OVERFLOW
        for b in range(m):
            j = buf[b]
            if not q_mask[j]:
                continue
            if n_pairs >= out_p.shape[0]:
                return BUFFER_OVERFLOW
            out_p[n_pairs] = i
            out_q[n_pairs] = j
            n_pairs += 1
    return n_pairs


@jit
def pair_weights(cand_p, cand_q, n_cand, p_ref, p_shift, q_ref, q_shift, hk, alpha, out_p, out_q, out_w):
    """Kernel weights of candidate pairs at the current positions; keeps those inside the support.

    Writes the kept pairs to ``out_p, out_q, out_w`` (arrays of length >= n_cand) and returns
    their number.
    """
    d = p_ref.shape[1]
    radius = 2.0 * hk
    r2max = radius * radius
    kept = 0
    for k in range(n_cand):
        i = cand_p[k]
        j = cand_q[k]
        s = 0.0
        for a in range(d):
            diff = p_ref[i, a] + p_shift[a] - q_ref[j, a] - q_shift[a]
            s += diff * diff
        if s < r2max:
            out_p[kept] = i
            out_q[kept] = j
            out_w[kept] = spline_w(np.sqrt(s), hk, alpha)
            kept += 1
    return kept


@jit
def gather_pairs(pairs_to, pairs_from, w, n_pairs, x_src, src_cols, n_src, dst_cols, out):
    """out[pairs_to[k], dst_cols[c]] += w[k] x_src[pairs_from[k], src_cols[c]] / n_src[pairs_from[k]]
    (eq. (13))."""
    nc = src_cols.shape[0]
    for k in range(n_pairs):
        i = pairs_to[k]
        j = pairs_from[k]
        wk = w[k] / n_src[j]
        for c in range(nc):
            out[i, dst_cols[c]] += wk * x_src[j, src_cols[c]]


@jit
def active_mask(x, cols_a, cols_b, out, idx):
    """out[i] = any x[i, c] != 0 for c in cols_a or cols_b; overwrites out [n] and writes the
    indices of the True entries to the start of idx [n]; returns their count."""
    count = 0
    for i in range(x.shape[0]):
        hit = False
        for c in range(cols_a.shape[0]):
            hit |= x[i, cols_a[c]] != 0.0
        for c in range(cols_b.shape[0]):
            hit |= x[i, cols_b[c]] != 0.0
        out[i] = hit
        if hit:
            idx[count] = i
            count += 1
    return count


@jit
def fill_columns(x, cols, out):
    """out[:] = 0, then out[:, cols[c]] = x[:, c]."""
    for i in range(out.shape[0]):
        for c in range(out.shape[1]):
            out[i, c] = 0.0
        for c in range(cols.shape[0]):
            out[i, cols[c]] = x[i, c]


@jit
def interpolate_at(points, ref, shift, starts, order, lower, cell_size, shape, radius, hk, alpha, src, skip, buf, out):
    """SPH interpolation (13) of src [n_src, m] (= x / n) at points [G, d] whose ``skip`` flag
    [G] is False; overwrites those rows of out [G, m]. Returns BUFFER_OVERFLOW if buf is too small, else 0."""
    g, d = points.shape
    m = src.shape[1]
    q = np.empty(d)
    for a in range(g):
        if skip[a]:
            continue
        for k in range(d):
            q[k] = points[a, k] - shift[k]
        cnt = query_radius(ref, starts, order, lower, cell_size, shape, q, radius, buf)
        if cnt == BUFFER_OVERFLOW:
            return BUFFER_OVERFLOW
        for s in range(m):
            out[a, s] = 0.0
        for b in range(cnt):
            j = buf[b]
            s2 = 0.0
            for k in range(d):
                diff = q[k] - ref[j, k]
                s2 += diff * diff
            wk = spline_w(np.sqrt(s2), hk, alpha)
            for s in range(m):
                out[a, s] += wk * src[j, s]
    return 0


@jit
def coincident(points, ref, shift, starts, order, lower, cell_size, shape, tol, buf, out):
    """out[a] = index of the particle within tol of points[a] (or -1); overwrites out [G]."""
    g, d = points.shape
    q = np.empty(d)
    for a in range(g):
        for k in range(d):
            q[k] = points[a, k] - shift[k]
        cnt = query_radius(ref, starts, order, lower, cell_size, shape, q, tol, buf)
        out[a] = buf[0] if cnt > 0 else -1


@jit
def lattice_coincident(points, origin, shift, dr, shape, tol, wrap, out):
    """out[a] = index of the lattice point ``origin + shift + dr * I`` within tol [length] of
    points[a] on every axis, or -1 (``I`` modulo the lattice on axes with ``wrap``); overwrites
    out [G]."""
    g, d = points.shape
    for a in range(g):
        flat = 0
        stride = 1
        hit = True
        for k in range(d):
            u = (points[a, k] - origin[k] - shift[k]) / dr
            r = np.floor(u + 0.5)
            close = abs(u - r) * dr <= tol
            if wrap[k]:
                r = r % shape[k]
            if not close or r < 0 or r >= shape[k]:
                hit = False
                break
            flat += int(r) * stride
            stride *= shape[k]
        out[a] = flat if hit else -1


@jit
def add_reactions(X, k, reactants, stoich_local, relevant, gate, out):
    """Mass-action sources at each particle: out[i, s] += sum_r stoich[r, s] k_r x_a (x_b).

    k [n or 1, n_r]: the rate constants at each particle (one row: the same everywhere);
    X [n, S] holds every species' concentration at the particles (own and interpolated);
    stoich_local [n_r, m] restricts the stoichiometry to the set's m species; relevant [n_rel]
    lists the reactions that change one of them; gate [n_g] are global species of which every
    relevant reaction has one as reactant (empty: no such list), so a particle where all of them
    are zero has no source and is skipped.
    """
    m = out.shape[1]
    per_particle = k.shape[0] > 1
    for i in range(X.shape[0]):
        ki = i if per_particle else 0
        if gate.shape[0] > 0:
            live = False
            for g in gate:
                if X[i, g] != 0.0:
                    live = True
                    break
            if not live:
                continue
        for p in range(relevant.shape[0]):
            r = relevant[p]
            b = reactants[r, 1]
            rate = mass_action(k[ki, r], X[i, reactants[r, 0]], X[i, b], b)
            if rate != 0.0:
                for s in range(m):
                    out[i, s] += stoich_local[r, s] * rate


@jit
def eval_components(ops, args, consts, lengths, points, t, out):
    """Evaluate a compiled field (one postfix program per row) at points [n, d]; overwrites out
    [n, n_rows]."""
    stack = np.empty(ops.shape[1] + 1)
    for i in range(points.shape[0]):
        for a in range(ops.shape[0]):
            out[i, a] = eval_program(ops[a, : lengths[a]], args[a, : lengths[a]], consts[a], points[i], t, stack)


@jit
def add_divergence_term(x, div, out):
    """out[i, s] -= x[i, s] div_i: the ``- x div v`` term of a divergent field."""
    for i in range(x.shape[0]):
        for s in range(x.shape[1]):
            out[i, s] -= x[i, s] * div[i]


@jit
def mass_of(x, n, out):
    """M_s = sum_j x_js / n_j (docs/model.md 4); overwrites out [m]."""
    for s in range(x.shape[1]):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += x[j, s] / n[j]
        out[s] = acc


@jit
def lattice_stencil(frac, dr, hk, alpha, reach):
    """The lattice offsets within the support of a point at fractional offset ``frac`` [d] from
    a lattice of spacing dr, as rows along x (contiguous in memory).

    Returns ``(row_k [n_rows, d-1], row_lo [n_rows], row_len [n_rows], row_off [n_rows], w)``:
    row ``r`` covers x-offsets ``row_lo .. row_lo + row_len - 1`` at the other-axis offsets
    ``row_k[r]``, with weights ``w[row_off[r] + kx - row_lo[r]] = w(dr |frac - k|)``.
    """
    d = frac.shape[0]
    side = 2 * reach + 2
    n_rows_max = side ** (d - 1)
    row_k = np.zeros((n_rows_max, max(d - 1, 1)), dtype=np.int64)
    row_lo = np.zeros(n_rows_max, dtype=np.int64)
    row_len = np.zeros(n_rows_max, dtype=np.int64)
    row_off = np.zeros(n_rows_max, dtype=np.int64)
    w = np.empty(n_rows_max * side)
    radius2 = (2.0 * hk) ** 2
    n_rows = 0
    n_w = 0
    for m in range(n_rows_max):
        code = m
        rest = 0.0
        for a in range(1, d):
            k = code % side - reach
            code //= side
            row_k[n_rows, a - 1] = k
            diff = dr * (frac[a] - k)
            rest += diff * diff
        first = True
        for kx in range(-reach, reach + 2):
            diff = dr * (frac[0] - kx)
            s2 = rest + diff * diff
            if s2 < radius2:
                if first:
                    row_lo[n_rows] = kx
                    row_off[n_rows] = n_w
                    first = False
                w[n_w] = spline_w(np.sqrt(s2), hk, alpha)
                n_w += 1
                row_len[n_rows] += 1
        if not first:
            n_rows += 1
    rows = (row_k[:n_rows].copy(), row_lo[:n_rows].copy(), row_len[:n_rows].copy(), row_off[:n_rows].copy())
    return rows[0], rows[1], rows[2], rows[3], w[:n_w].copy()


@jit
def scaled_columns(x, cols, n, out):
    """out[:, c] = x[:, cols[c]] / n (values over number density, the weights of eq. (13));
    columns of out past len(cols) are set to 0."""
    for i in range(x.shape[0]):
        inv = 1.0 / n[i]
        for c in range(cols.shape[0]):
            out[i, c] = x[i, cols[c]] * inv
        for c in range(cols.shape[0], out.shape[1]):
            out[i, c] = 0.0


@jit
def add_columns(acc, cols, out):
    """out[:, cols[c]] += acc[:, c] (acc may have extra, unused columns)."""
    for i in range(acc.shape[0]):
        for c in range(cols.shape[0]):
            out[i, cols[c]] += acc[i, c]


@jit
def lattice_pairs(
    act_p, p_shape, q_shape, base, row_k, row_lo, row_len, row_off, row_w, xqn, xpn, dst_p, X_p, acc_q, wrap
):
    """Cross-set interpolation (13) between two lattices of the same spacing in rigid relative
    motion. Particle ``i`` of P (lattice index ``I``) and ``J = I + base + k`` of Q are at
    distance ``dr |frac - k|``; the stencil rows of :func:`lattice_stencil` give the weights.

    For each active ``i`` of P and each stencil entry inside Q's lattice:
    ``X_p[i, dst_p] += w xqn[J]`` (xqn = Q's needed values / n_q) and
    ``acc_q[J] += w xpn[i]`` (xpn = P's values needed by Q, / n_p). On axes with ``wrap[a]``
    (periodic, both lattices spanning the period) ``J`` is taken modulo Q's lattice.
    """
    d = p_shape.shape[0]
    cq = xqn.shape[1]
    cp = xpn.shape[1]
    I = np.empty(d, dtype=np.int64)
    acc = np.empty(max(cq, 1))
    nxq = q_shape[0]
    reach = 0
    for r in range(row_lo.shape[0]):
        reach = max(reach, -row_lo[r], row_lo[r] + row_len[r] - 1)
        for a in range(d - 1):
            reach = max(reach, abs(row_k[r, a]))
    for a_ in range(act_p.shape[0]):
        i = act_p[a_]
        code = i
        far = False
        for a in range(d):
            I[a] = code % p_shape[a] + base[a]
            code //= p_shape[a]
            if not wrap[a] and (I[a] + reach < 0 or I[a] - reach >= q_shape[a]):
                far = True
        if far:
            continue  # no particle of Q within reach
        for c in range(cq):
            acc[c] = 0.0
        for r in range(row_lo.shape[0]):
            rest = 0
            stride = nxq
            inside = True
            for a in range(1, d):
                c_ = I[a] + row_k[r, a - 1]
                if wrap[a]:
                    c_ %= q_shape[a]
                elif c_ < 0 or c_ >= q_shape[a]:
                    inside = False
                    break
                rest += c_ * stride
                stride *= q_shape[a]
            if not inside:
                continue
            lo = row_lo[r]
            hi = lo + row_len[r] - 1
            if wrap[0]:
                for kx in range(lo, hi + 1):
                    j = rest + (I[0] + kx) % nxq
                    w = row_w[row_off[r] - lo + kx]
                    for c in range(cq):
                        acc[c] += w * xqn[j, c]
                    for c in range(cp):
                        acc_q[j, c] += w * xpn[i, c]
                continue
            k0 = max(lo, -I[0])
            k1 = min(hi, nxq - 1 - I[0])
            off = row_off[r] - lo
            if cq == 4 and cp == 4:
                # Unrolled for widths padded to 4 (zero columns), 1.6x faster than the loops.
                p0, p1, p2, p3 = xpn[i, 0], xpn[i, 1], xpn[i, 2], xpn[i, 3]
                for kx in range(k0, k1 + 1):
                    j = rest + I[0] + kx
                    w = row_w[off + kx]
                    acc[0] += w * xqn[j, 0]
                    acc[1] += w * xqn[j, 1]
                    acc[2] += w * xqn[j, 2]
                    acc[3] += w * xqn[j, 3]
                    acc_q[j, 0] += w * p0
                    acc_q[j, 1] += w * p1
                    acc_q[j, 2] += w * p2
                    acc_q[j, 3] += w * p3
                continue
            for kx in range(k0, k1 + 1):
                j = rest + I[0] + kx
                w = row_w[off + kx]
                for c in range(cq):
                    acc[c] += w * xqn[j, c]
                for c in range(cp):
                    acc_q[j, c] += w * xpn[i, c]
        for c in range(dst_p.shape[0]):
            X_p[i, dst_p[c]] += acc[c]
