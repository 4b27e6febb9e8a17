r"""The semi-discrete SPH system (18) of several particle sets, and its time stepping.

State: for each set, its concentrations ``x`` [n, m] and, if it moves, either its block
translation ``shift`` [d] (rigid sets) or its positions [n, d]. The right-hand side at each
particle is ``D_s lap(x_s) + R_s(x) - x_s div v`` (eqs. (17)-(18)); concentrations of species of
another set are interpolated from it by (13).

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

from adrswarm.macro import _kernels as K
from adrswarm.macro.integrators import TABLEAUX, Tableau
from adrswarm.macro.kernel import CubicSpline
from adrswarm.macro.particles import Geometry, ParticleSet

__all__ = ["SPHSystem", "StabilityBounds"]


@dataclass(frozen=True)
class StabilityBounds:
    """Largest stable steps [time] of an integrator (see :mod:`adrswarm.macro.integrators`).

    diffusion_rate, reaction_rate : the Gershgorin loss rates L [1/time] (``max D sum_j c_ij``
    and ``max_s sum_r k_r x_partner``); dt_diffusion, dt_reaction, dt_max = beta / (2 L) of each
    and of their sum.
    """

    integrator: str
    beta: float
    diffusion_rate: float
    reaction_rate: float

    def _dt(self, rate: float) -> float:
        return self.beta / (2.0 * rate) if rate > 0 else float("inf")

    @property
    def dt_diffusion(self) -> float:
        return self._dt(self.diffusion_rate)

    @property
    def dt_reaction(self) -> float:
        return self._dt(self.reaction_rate)

    @property
    def dt_max(self) -> float:
        return self._dt(self.diffusion_rate + self.reaction_rate)

    def violation(self, dt: float) -> str | None:
        """A message naming the bound that ``dt`` breaks, or None."""
        if dt <= self.dt_max * (1 + 1e-12):
            return None
        which = (
            f"diffusion bound beta / (2 max D sum_j c_ij) = {self.dt_diffusion:.6g}"
            if self.dt_diffusion <= self.dt_reaction
            else f"reaction bound beta / (2 max_s sum_r k_r x_partner) = {self.dt_reaction:.6g}"
        )
        return (
            f"dt = {dt:g} exceeds the stable step {self.dt_max:.6g} of integrator {self.integrator!r} "
            f"(beta = {self.beta}; {which}; combined bound from both rates)"
        )

    def as_dict(self) -> dict:
        return {
            "integrator": self.integrator,
            "beta": self.beta,
            "diffusion_rate": self.diffusion_rate,
            "reaction_rate": self.reaction_rate,
            "dt_diffusion": self.dt_diffusion,
            "dt_reaction": self.dt_reaction,
            "dt_max": self.dt_max,
        }


class _Pair:
    """What sets ``a`` and ``b`` need from each other, and the state of their pair search.

    ``need_ab`` : global species of b interpolated at a's particles (``need_ab_src`` their
    columns in b); ``gate_ab`` : a's local columns of which every coupling reaction at a has one
    as reactant (``gate_ab_all``: some has none, so every particle of a is a target); the same
    with ``ba``. ``now_a/now_b`` and ``idx_a/idx_b`` : activity masks and active indices;
    ``lattice`` : whether the stencil path applies; ``cand_p, cand_q, n_cand`` : Verlet
    candidates of the cell-list path (``n_cand = -1``: not built yet).
    """

    def __init__(self, a: int, b: int):
        self.a, self.b = a, b
        self.n_cand = -1
        self.cand_p = np.empty(0, dtype=np.int64)


class SPHSystem:
    """Particle sets coupled by a reaction network (CompiledNetwork arrays).

    sets : the particle sets (each species in exactly one); kernel : the smoothing kernel;
    network : a CompiledNetwork over all species; skin : [length] extra search radius of the
    cross-set candidate pairs (default a quarter of the support), so that the cell-list search
    runs again only when two rigid sets have moved by more than the skin relative to each other;
    use_lattice : when two rigid sets lie on lattices of one spacing, sum over the fixed stencil of
    lattice offsets instead of searching pairs (the same sums; False forces the pair search);
    period : ``(lower [d], length [d])`` of a periodic box, length 0 on open axes, or None: then
    every set must be a rigid lattice that tiles each period (``lattice(lower, lower + length -
    dr, dr)`` on that axis), neighbours are found among periodic images and cross-set lattice
    indices wrap.
    """

    def __init__(
        self,
        sets: list[ParticleSet],
        kernel: CubicSpline,
        network,
        skin: float | None = None,
        use_lattice: bool = True,
        period=None,
    ):
        self.sets = sets
        self.dim = sets[0].points.shape[1]
        self.period = None if period is None else tuple(np.asarray(v, dtype=np.float64) for v in period)
        self.periodic = self.period is not None and bool(np.any(self.period[1] > 0))
        self.wrap = np.zeros(self.dim, dtype=np.int64) if not self.periodic else (self.period[1] > 0).astype(np.int64)
        if self.periodic:
            self._check_periodic()
        self.use_lattice = bool(use_lattice)
        #: Verlet skin [length] of the cross-set candidate lists; rebuilt when sets move by more.
        self.skin = 0.25 * kernel.radius if skin is None else float(skin)
        self.rebuilds = 0
        self.kernel = kernel
        self.network = network
        self.n_species = network.n_species
        owner = np.full(self.n_species, -1, dtype=np.int64)
        for si, s in enumerate(sets):
            if np.any(owner[s.species] >= 0):
                raise ValueError("a species belongs to two particle sets")
            owner[s.species] = si
        if np.any(owner < 0):
            raise ValueError("every species must belong to a particle set")
        self.owner = owner
        period = self.period if self.periodic else None
        self.geometry = [Geometry.build(s.points, kernel, period) for s in sets]
        self._plan()
        if self.periodic and not all(p.lattice for p in self.pairs):
            raise ValueError("periodic boundaries need every pair of particle sets on lattices of one spacing")

    def _check_periodic(self):
        """Periodic axes: every set a rigid lattice that tiles the period from the box's lower end."""
        lower, length = self.period
        for s in self.sets:
            if s.moving and not s.rigid:
                raise ValueError(f"set {s.name!r}: periodic boundaries need a field that does not depend on position")
            if s.grid is None:
                raise ValueError(f"set {s.name!r}: periodic boundaries need a particle set on a lattice")
            origin, shape, dr = s.grid
            for a in np.flatnonzero(length > 0):
                if abs(origin[a] - lower[a]) > 1e-9 * dr or abs(shape[a] * dr - length[a]) > 1e-9 * length[a]:
                    raise ValueError(
                        f"set {s.name!r}: on periodic axis {a} the lattice must start at {lower[a]} and tile the "
                        f"period {length[a]} with spacing {dr} (got origin {origin[a]}, {shape[a]} points)"
                    )

    # ---------------------------------------------------------------- planning
    def _plan(self):
        net = self.network
        reac = net.reactants
        self.relevant, self.stoich_local = [], []
        for s in self.sets:
            st = np.ascontiguousarray(net.stoich[:, s.species])
            self.stoich_local.append(st)
            self.relevant.append(np.flatnonzero(np.any(st != 0, axis=1)).astype(np.int64))
        self.pairs: list[_Pair] = []
        for a in range(len(self.sets)):
            for b in range(a + 1, len(self.sets)):
                pair = _Pair(a, b)
                for tgt, src, tag in ((a, b, "ab"), (b, a, "ba")):
                    need, gate, gate_all = set(), set(), False
                    for r in self.relevant[tgt]:
                        rs = [x for x in reac[r] if x >= 0]
                        if not any(self.owner[x] == src for x in rs):
                            continue
                        need.update(x for x in rs if self.owner[x] == src)
                        mine = [x for x in rs if self.owner[x] == tgt]
                        if mine:
                            gate.update(mine)
                        else:
                            gate_all = True
                    need_global = np.array(sorted(need), dtype=np.int64)
                    local = {int(g): i for i, g in enumerate(self.sets[src].species)}
                    tlocal = {int(g): i for i, g in enumerate(self.sets[tgt].species)}
                    setattr(pair, f"need_{tag}", need_global)  # global columns filled at tgt
                    setattr(pair, f"need_{tag}_src", np.array([local[int(g)] for g in need_global], dtype=np.int64))
                    setattr(pair, f"gate_{tag}", np.array(sorted(tlocal[g] for g in gate), dtype=np.int64))
                    setattr(pair, f"gate_{tag}_all", gate_all)
                sa, sb = self.sets[a], self.sets[b]
                pair.lattice = (
                    self.use_lattice
                    and sa.grid is not None
                    and sb.grid is not None
                    and sa.rigid
                    and sb.rigid
                    and abs(sa.grid[2] - sb.grid[2]) <= 1e-12 * sa.grid[2]
                )
                if len(pair.need_ab) or len(pair.need_ba):
                    pair.now_a = np.zeros(self.sets[a].n, dtype=np.bool_)
                    pair.now_b = np.zeros(self.sets[b].n, dtype=np.bool_)
                    pair.idx_a = np.empty(self.sets[a].n, dtype=np.int64)
                    pair.idx_b = np.empty(self.sets[b].n, dtype=np.int64)
                    self.pairs.append(pair)
        # Gate of each set's reactions: species of which every relevant reaction has one as a
        # reactant, so that a particle where all are zero has no source. Prefer species of other
        # sets (interpolated, zero wherever the other set's active particles do not reach).
        self.reaction_gate = []
        for si in range(len(self.sets)):
            choice = np.empty(0, dtype=np.int64)
            for foreign in (True, False):
                gate: set[int] = set()
                for r in self.relevant[si]:
                    pick = [x for x in reac[r] if x >= 0 and (self.owner[x] != si) == foreign]
                    if not pick:
                        break
                    gate.update(pick)
                else:
                    if len(self.relevant[si]):
                        choice = np.array(sorted(gate), dtype=np.int64)
                        break
            self.reaction_gate.append(choice)
        self._X = [np.zeros((s.n, self.n_species)) for s in self.sets]
        self._diffusive = [bool(np.any(s.D > 0)) for s in self.sets]

    # ---------------------------------------------------------------- state
    def initial_state(self) -> list:
        """Per set ``[x (n, m), motion]``, motion = shift [d] (rigid), positions [n, d] or None."""
        state = []
        for s in self.sets:
            if not s.moving:
                motion = None
            elif s.rigid:
                motion = np.zeros(self.dim)
            else:
                motion = s.points.copy()
            state.append([s.values.copy(), motion])
        return state

    def positions(self, si: int, motion) -> tuple[np.ndarray, np.ndarray]:
        """``(ref, shift)``: the set's positions are ``ref + shift``."""
        s = self.sets[si]
        if not s.moving:
            return s.points, np.zeros(self.dim)
        if s.rigid:
            return s.points, motion
        return motion, np.zeros(self.dim)

    def geometry_at(self, si: int, motion) -> Geometry:
        """Neighbour structure of set ``si`` (rebuilt for a non-rigid set)."""
        s = self.sets[si]
        if s.moving and not s.rigid:
            return Geometry.build(motion, self.kernel)
        return self.geometry[si]

    # ---------------------------------------------------------------- right-hand side
    def rhs(self, t: float, state: list) -> list:
        """Time derivative of the state (same structure as ``state``)."""
        geos = [self.geometry_at(si, st[1]) for si, st in enumerate(state)]
        X = self._X
        for si, (s, (x, _)) in enumerate(zip(self.sets, state)):
            K.fill_columns(x, s.species, X[si])
        for pair in self.pairs:
            self._cross(pair, state, geos, X)
        out = []
        net = self.network
        for si, (s, (x, motion)) in enumerate(zip(self.sets, state)):
            dx = np.zeros_like(x)
            if len(self.relevant[si]):
                K.add_reactions(
                    X[si], net.k, net.reactants, self.stoich_local[si], self.relevant[si], self.reaction_gate[si], dx
                )
            if self._diffusive[si]:
                geos[si].add_laplacian(x, s.D, dx)
            dmotion = None
            if s.moving:
                ref, shift = self.positions(si, motion)
                (vops, vargs, vconsts, vlen), (dops, dargs, dconsts, dlen) = s.programs()
                if s.rigid:
                    v = np.empty((1, self.dim))
                    K.eval_components(vops, vargs, vconsts, vlen, ref[:1], float(t), v)
                    dmotion = v[0]
                else:
                    dmotion = np.empty((s.n, self.dim))
                    K.eval_components(vops, vargs, vconsts, vlen, ref, float(t), dmotion)
                if s.divergent:
                    div = np.empty((s.n, 1))
                    K.eval_components(dops, dargs, dconsts, dlen, ref + shift, float(t), div)
                    K.add_divergence_term(x, div[:, 0], dx)
            out.append([dx, dmotion])
        return out

    def _mask(self, x, gate, gate_all: bool, need_src, out, idx) -> int:
        """Fill the activity mask ``out`` [n] and the active indices ``idx[:count]``; return count."""
        if gate_all:
            out[:] = True
            idx[:] = np.arange(len(out))
            return len(out)
        return K.active_mask(x, gate, need_src, out, idx)

    def _cross(self, pair: _Pair, state, geos, X):
        a, b = pair.a, pair.b
        xa, xb = state[a][0], state[b][0]
        # A particle of a matters as a target (gate) or as a source for b (need_ba species).
        mask_a, mask_b = pair.now_a, pair.now_b
        pair.count_a = self._mask(xa, pair.gate_ab, pair.gate_ab_all, pair.need_ba_src, mask_a, pair.idx_a)
        if pair.count_a == 0:
            return
        pair.count_b = self._mask(xb, pair.gate_ba, pair.gate_ba_all, pair.need_ab_src, mask_b, pair.idx_b)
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
        if len(pair.need_ab):
            K.gather_pairs(ia, ib, pair.pw, n_pairs, xb, pair.need_ab_src, geos[b].n, pair.need_ab, X[a])
        if len(pair.need_ba):
            K.gather_pairs(ib, ia, pair.pw, n_pairs, xa, pair.need_ba_src, geos[a].n, pair.need_ba, X[b])

    def _cross_lattice(self, pair: _Pair, state, geos, X, shift_a, shift_b):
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
            src_qp, dst_qp, src_pq, dst_pq = pair.need_ab_src, pair.need_ab, pair.need_ba_src, pair.need_ba
        else:
            src_qp, dst_qp, src_pq, dst_pq = pair.need_ba_src, pair.need_ba, pair.need_ab_src, pair.need_ab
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

    def _stale(self, pair: _Pair, mask_a, mask_b, rel_shift) -> bool:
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

    def _candidates(self, pair: _Pair, mask_a, mask_b, pos_a, pos_b, geos):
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
            if n >= 0:
                break
            capacity *= 2
        pair.p, pair.q = p, q
        pair.cand_p, pair.cand_q, pair.n_cand = cand_p, cand_q, n
        pair.pp, pair.pq, pair.pw = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n)
        pair.mask_a, pair.mask_b = mask_a.copy(), mask_b.copy()
        pair.rel_shift = pos_a[1] - pos_b[1]
        self.rebuilds += 1

    # ---------------------------------------------------------------- stability
    def bounds(self, integrator: str, state: list | None = None) -> StabilityBounds:
        """Gershgorin loss rates at ``state`` (default: the initial state) and the stable steps."""
        state = self.initial_state() if state is None else state
        diff = 0.0
        for si, s in enumerate(self.sets):
            if np.any(s.D > 0):
                diff = max(diff, float(np.max(s.D)) * self.geometry_at(si, state[si][1]).row_max)
        xmax = np.zeros(self.n_species)
        for s, (x, _) in zip(self.sets, state):
            if s.n:
                xmax[s.species] = np.max(np.abs(x), axis=0)
        net = self.network
        loss = np.zeros(self.n_species)
        for r in range(net.n_reactions):
            a, b = net.reactants[r]
            for me, other in ((a, b), (b, a)):
                if me < 0:
                    continue
                consumed = -net.stoich[r, me]
                if consumed <= 0:
                    continue
                partner = 1.0 if other < 0 else xmax[other]
                loss[me] += consumed * net.k[r] * partner
        tab = TABLEAUX[integrator]
        return StabilityBounds(integrator, tab.beta, diff, float(np.max(loss, initial=0.0)))

    # ---------------------------------------------------------------- stepping
    def step(self, t: float, state: list, dt: float, tableau: Tableau) -> list:
        """One explicit RK step of size dt [time]; returns the new state (``state`` untouched)."""
        if tableau.stages == 1:
            # Euler: the derivative arrays are fresh, so they become the new state in place.
            k = self.rhs(t, state)
            for st, ks in zip(state, k):
                for part in range(2):
                    if ks[part] is not None:
                        ks[part] *= dt
                        ks[part] += st[part]
            return k
        ks = []
        for i in range(tableau.stages):
            if i == 0:
                stage = state
            else:
                stage = [self._combine(state, ks, tableau.a[i], dt, j) for j in range(len(state))]
            ks.append(self.rhs(t + tableau.c[i] * dt, stage))
        return [self._combine(state, ks, tableau.b, dt, j) for j in range(len(state))]

    def advance(self, state: list, t0: float, t1: float, dt: float, integrator: str = "euler") -> list:
        """Integrate from t0 to t1 [time] with steps no longer than dt that land on t1."""
        tableau = TABLEAUX[integrator]
        span = t1 - t0
        if span <= 0:
            return state
        n = span / dt
        n = int(round(n)) if abs(n - round(n)) < 1e-6 else int(np.ceil(n))
        h = span / n
        t = t0
        for i in range(n):
            state = self.step(t, state, h, tableau)
            t = t0 + (i + 1) * h
        return state

    def world_positions(self, state: list, si: int) -> np.ndarray:
        """Current positions of set si [n, d] [length] (in the box on periodic axes)."""
        ref, shift = self.positions(si, state[si][1])
        return self.wrap_positions(ref + shift)

    def wrap_positions(self, points: np.ndarray) -> np.ndarray:
        """Points [n, d] moved by whole periods into ``[lower, lower + length)`` on periodic axes."""
        if not self.periodic:
            return points
        lower, length = self.period
        out = np.array(points, dtype=np.float64)
        for a in np.flatnonzero(length > 0):
            out[:, a] = lower[a] + np.mod(out[:, a] - lower[a], length[a])
        return np.ascontiguousarray(out)

    @staticmethod
    def _combine(state, ks, coeffs, dt, j):
        out = []
        for part in range(2):
            base = state[j][part]
            if base is None:
                out.append(None)
                continue
            acc = base.copy()
            for c, k in zip(coeffs, ks):
                if c != 0.0:
                    acc += (dt * c) * k[j][part]
            out.append(acc)
        return out

    # ---------------------------------------------------------------- diagnostics
    def masses(self, state: list) -> np.ndarray:
        """Mass of every species [n_s]: sum_j x_j / n_j over its set."""
        out = np.zeros(self.n_species)
        for si, (s, (x, motion)) in enumerate(zip(self.sets, state)):
            m = np.empty(s.m)
            K.mass_of(x, self.geometry_at(si, motion).n, m)
            out[s.species] = m
        return out

    def sample(self, state: list, points: np.ndarray, use_coincident: bool = True) -> np.ndarray:
        """Concentrations of every species at points [G, d], shape [n_s, G].

        SPH interpolation (13) from each species' set; where a particle of the set lies on the
        point (within 1e-6 of the kernel's support) its value is taken instead, as the paper does.
        """
        points = np.ascontiguousarray(points, dtype=np.float64)
        out = np.zeros((self.n_species, len(points)))
        kern = self.kernel
        for si, (s, (x, motion)) in enumerate(zip(self.sets, state)):
            g = self.geometry_at(si, motion)
            ref, shift = self.positions(si, motion)
            pts, src = points, x / g.n[:, None]
            if s.moving and not s.rigid:
                ref = g.points
            if self.periodic:
                # Query the particles and their images (g.points) with points moved into the box.
                pts, ref, shift = self.wrap_positions(points - shift), g.points, np.zeros(self.dim)
                src = src[g.owner]
            src = np.ascontiguousarray(src)
            c = g.cells
            cl = (ref, shift, c.starts, c.order, c.lower, c.cell_size, c.shape)  # the set's cell list
            buf = np.empty(max(len(ref), 1), dtype=np.int64)
            vals = np.empty((len(points), s.m))
            hit = np.full(len(points), -1, dtype=np.int64)
            tol = 1e-6 * kern.radius
            if use_coincident and s.grid is not None and s.rigid:
                K.lattice_coincident(pts, s.grid[0], shift, s.grid[2], s.grid[1], tol, self.wrap, hit)
            elif use_coincident:
                K.coincident(pts, *cl, tol, buf, hit)
                if g.owner is not None:
                    hit = np.where(hit >= 0, g.owner[np.maximum(hit, 0)], -1)
            on = hit >= 0
            vals[on] = x[hit[on]]
            K.interpolate_at(pts, *cl, kern.radius, kern.hk, kern.alpha, src, on, buf, vals)
            out[s.species] = vals.T
        return out
