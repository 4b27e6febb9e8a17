r"""Coupling between SPH particle sets: the cross-set sums of interpolation (13) for reactions.

Cross-set pairs change at every stage. Between two rigid sets on lattices of one spacing (the
paper's B and F) every pair at a given lattice offset has the same weight, so the sums run over
that stencil, recomputed from the sets' relative shift at each stage. Otherwise pairs come from
the other set's cell list, searched with a Verlet skin: the candidate list (support + skin) is
searched again when two rigid sets have moved by more than the skin relative to each other, a
particle became active, or a set is re-meshed. Either way only particles where a pair can
matter take part: a target whose own reactant concentrations are all zero, or a source whose
needed species are all zero, adds exactly nothing, so it is skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrswarm.macro.sph import compiled as K
from adrswarm.neighbors import BUFFER_OVERFLOW

__all__ = ["Direction", "SetPair", "Coupling"]


@dataclass(frozen=True)
class Direction:
    """What one set of a pair (the target) needs from the other (the source).

    need : int64 [k], global species of the source interpolated at the target's particles;
    src : int64 [k], their columns in the source set; gate : int64, the target's local columns of
    which every coupling reaction at the target has one as reactant; gate_all : some coupling
    reaction has none, so every particle of the target is a target.
    """

    need: np.ndarray
    src: np.ndarray
    gate: np.ndarray
    gate_all: bool


class SetPair:
    """Sets ``a`` and ``b`` (indices), what each needs from the other (``ab``: a from b; ``ba``:
    b from a) and the state of their pair search: ``now_a/now_b`` and ``idx_a/idx_b`` activity
    masks and active indices; ``lattice`` whether the stencil path applies; ``cand_p, cand_q,
    n_cand`` the Verlet candidates of the cell-list path (``n_cand = -1``: not built yet).
    """

    def __init__(self, a: int, b: int, ab: Direction, ba: Direction):
        self.a, self.b = a, b
        self.ab, self.ba = ab, ba
        self.lattice = False
        self.n_cand = -1
        self.cand_p = np.empty(0, dtype=np.int64)


class Coupling:
    """The pairs of a system's particle sets that exchange concentrations, and their sums.

    ``system`` is the :class:`~adrswarm.macro.sph.system.SPHSystem` (its sets, kernel, skin,
    owners and relevant reactions); ``rebuilds`` counts the cell-list pair searches.
    """

    def __init__(self, system):
        self.sets = system.sets
        self.kernel = system.kernel
        self.skin = system.skin
        self.wrap = system.wrap
        self.positions = system.positions
        self.rebuilds = 0
        net = system.network
        reac = net.reactants
        pairs: list[SetPair] = []
        for a in range(len(system.sets)):
            for b in range(a + 1, len(system.sets)):
                directions = []
                for tgt, src in ((a, b), (b, a)):
                    need, gate, gate_all = set(), set(), False
                    for r in system.relevant[tgt]:
                        rs = [x for x in reac[r] if x >= 0]
                        if not any(system.owner[x] == src for x in rs):
                            continue
                        need.update(x for x in rs if system.owner[x] == src)
                        mine = [x for x in rs if system.owner[x] == tgt]
                        if mine:
                            gate.update(mine)
                        else:
                            gate_all = True
                    need_global = np.array(sorted(need), dtype=np.int64)
                    local = {int(g): i for i, g in enumerate(system.sets[src].species)}
                    tlocal = {int(g): i for i, g in enumerate(system.sets[tgt].species)}
                    directions.append(
                        Direction(
                            need=need_global,
                            src=np.array([local[int(g)] for g in need_global], dtype=np.int64),
                            gate=np.array(sorted(tlocal[g] for g in gate), dtype=np.int64),
                            gate_all=gate_all,
                        )
                    )
                pair = SetPair(a, b, *directions)
                sa, sb = system.sets[a], system.sets[b]
                pair.lattice = (
                    system.use_lattice
                    and sa.grid is not None
                    and sb.grid is not None
                    and sa.rigid
                    and sb.rigid
                    and abs(sa.grid[2] - sb.grid[2]) <= 1e-12 * sa.grid[2]
                )
                if len(pair.ab.need) or len(pair.ba.need):
                    pair.now_a = np.zeros(system.sets[a].n, dtype=np.bool_)
                    pair.now_b = np.zeros(system.sets[b].n, dtype=np.bool_)
                    pair.idx_a = np.empty(system.sets[a].n, dtype=np.int64)
                    pair.idx_b = np.empty(system.sets[b].n, dtype=np.int64)
                    pairs.append(pair)
        self.pairs = pairs

    def add(self, state, geos, X) -> None:
        """Fill the cross-set columns of ``X`` (per set, [n, n_species]) at ``state``."""
        for pair in self.pairs:
            self._cross(pair, state, geos, X)

    def _mask(self, x, gate, gate_all: bool, need_src, out, idx) -> int:
        """Fill the activity mask ``out`` [n] and the active indices ``idx[:count]``; return count."""
        if gate_all:
            out[:] = True
            idx[:] = np.arange(len(out))
            return len(out)
        return K.active_mask(x, gate, need_src, out, idx)

    def _cross(self, pair: SetPair, state, geos, X):
        a, b = pair.a, pair.b
        xa, xb = state[a][0], state[b][0]
        # A particle of a matters as a target (gate) or as a source for b (ba.need species).
        mask_a, mask_b = pair.now_a, pair.now_b
        pair.count_a = self._mask(xa, pair.ab.gate, pair.ab.gate_all, pair.ba.src, mask_a, pair.idx_a)
        if pair.count_a == 0:
            return
        pair.count_b = self._mask(xb, pair.ba.gate, pair.ba.gate_all, pair.ab.src, mask_b, pair.idx_b)
        if pair.count_b == 0:
            return
        ref_a, shift_a = self.positions(a, state[a][1])
        ref_b, shift_b = self.positions(b, state[b][1])
        if pair.lattice:
            self._cross_lattice(pair, state, geos, X, shift_a, shift_b)
            return
        if self._stale(pair, mask_a, mask_b, shift_a - shift_b):
            self._candidates(pair, mask_a, mask_b, (ref_a, shift_a), (ref_b, shift_b), geos)
        kern = self.kernel
        if pair.p == a:
            pos_p, pos_q = (ref_a, shift_a), (ref_b, shift_b)
        else:
            pos_p, pos_q = (ref_b, shift_b), (ref_a, shift_a)
        n_pairs = K.pair_weights(
            pair.cand_p,
            pair.cand_q,
            pair.n_cand,
            pos_p[0],
            pos_p[1],
            pos_q[0],
            pos_q[1],
            kern.hk,
            kern.alpha,
            pair.pp,
            pair.pq,
            pair.pw,
        )
        # Indices in (pp, pq) are of sets p and q; route them to (a, b).
        ia, ib = (pair.pp, pair.pq) if pair.p == a else (pair.pq, pair.pp)
        if len(pair.ab.need):
            K.gather_pairs(ia, ib, pair.pw, n_pairs, xb, pair.ab.src, geos[b].n, pair.ab.need, X[a])
        if len(pair.ba.need):
            K.gather_pairs(ib, ia, pair.pw, n_pairs, xa, pair.ba.src, geos[a].n, pair.ba.need, X[b])

    def _cross_lattice(self, pair: SetPair, state, geos, X, shift_a, shift_b):
        """The same sums over a stencil, for two equal-spacing lattices in rigid relative motion."""
        a, b = pair.a, pair.b
        p, q = (a, b) if pair.count_a <= pair.count_b else (b, a)
        (op, shp, dr), (oq, shq, _) = self.sets[p].grid, self.sets[q].grid
        sp, sq = (shift_a, shift_b) if p == a else (shift_b, shift_a)
        u0 = (op + sp - oq - sq) / dr
        base = np.floor(u0)
        kern = self.kernel
        rows = K.lattice_stencil(u0 - base, dr, kern.hk, kern.alpha, int(np.ceil(kern.radius / dr)) + 1)
        act = pair.idx_a[: pair.count_a] if p == a else pair.idx_b[: pair.count_b]
        # need_xy: species of y interpolated at x; *_src columns are local to y, need_xy global.
        if p == a:
            src_qp, dst_qp, src_pq, dst_pq = pair.ab.src, pair.ab.need, pair.ba.src, pair.ba.need
        else:
            src_qp, dst_qp, src_pq, dst_pq = pair.ba.src, pair.ba.need, pair.ab.src, pair.ab.need
        xp, xq = state[p][0], state[q][0]
        # Widths up to 4 are padded to 4 with zero columns: the kernel has an unrolled path.
        cq, cp = len(src_qp), len(src_pq)
        if cq <= 4 and cp <= 4:
            cq = cp = 4
        xqn = np.empty((len(xq), cq))
        K.scaled_columns(xq, src_qp, geos[q].n, xqn)
        xpn = np.empty((len(xp), cp))
        K.scaled_columns(xp, src_pq, geos[p].n, xpn)
        acc_q = np.zeros((len(xq), cp))
        K.lattice_pairs(act, shp, shq, base.astype(np.int64), *rows, xqn, xpn, dst_qp, X[p], acc_q, self.wrap)
        if len(dst_pq):
            K.add_columns(acc_q, dst_pq, X[q])

    def _stale(self, pair: SetPair, mask_a, mask_b, rel_shift) -> bool:
        """Whether the candidate list (pairs within support + skin) must be rebuilt: never built,
        a set re-meshes, the sets moved apart by more than the skin, or a particle became active."""
        if pair.n_cand < 0:
            return True
        sa, sb = self.sets[pair.a], self.sets[pair.b]
        if (sa.moving and not sa.rigid) or (sb.moving and not sb.rigid):
            return True
        if np.sqrt(np.sum((rel_shift - pair.rel_shift) ** 2)) > self.skin:
            return True
        return bool(np.any(mask_a & ~pair.mask_a) or np.any(mask_b & ~pair.mask_b))

    def _candidates(self, pair: SetPair, mask_a, mask_b, pos_a, pos_b, geos):
        """Cell-list search for the pairs closer than support + skin between the active particles."""
        act_a, act_b = np.flatnonzero(mask_a), np.flatnonzero(mask_b)
        if len(act_a) <= len(act_b):
            p, act_p, pos_p, q, mask_q, pos_q = pair.a, act_a, pos_a, pair.b, mask_b, pos_b
        else:
            p, act_p, pos_p, q, mask_q, pos_q = pair.b, act_b, pos_b, pair.a, mask_a, pos_a
        radius = self.kernel.radius + self.skin
        cells = geos[q].wide_cells(radius)
        buf = np.empty(len(pos_q[0]), dtype=np.int64)
        capacity = max(pair.cand_p.shape[0], 64 * len(act_p), 16)
        while True:
            cand_p = np.empty(capacity, dtype=np.int64)
            cand_q = np.empty(capacity, dtype=np.int64)
            n = K.cross_pairs(
                pos_p[0],
                pos_p[1],
                act_p,
                pos_q[0],
                pos_q[1],
                cells.starts,
                cells.order,
                cells.lower,
                cells.cell_size,
                cells.shape,
                mask_q,
                radius,
                buf,
                cand_p,
                cand_q,
            )
            if n != BUFFER_OVERFLOW:
                break
            capacity *= 2
        pair.p, pair.q = p, q
        pair.cand_p, pair.cand_q, pair.n_cand = cand_p, cand_q, n
        pair.pp, pair.pq, pair.pw = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n)
        pair.mask_a, pair.mask_b = mask_a.copy(), mask_b.copy()
        pair.rel_shift = pos_a[1] - pos_b[1]
        self.rebuilds += 1
