r"""The semi-discrete SPH system (18) of several particle sets, and its time stepping.

State: one :class:`SetState` per set, its concentrations ``values`` [n, m] and, if it moves,
``motion``: its block translation [d] (rigid sets) or its positions [n, d]. The right-hand side
at each particle is ``D_s lap(x_s) + R_s(x) - x_s div v`` (eqs. (17)-(18)); concentrations of
species of another set are interpolated from it by (13) (:mod:`adrswarm.macro.sph.coupling`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from adrswarm.macro.sph import compiled as K
from adrswarm.macro.sph.coupling import Coupling
from adrswarm.macro.sph.particles import Geometry, ParticleSet
from adrswarm.macro.sph.smoothing import CubicSpline
from adrswarm.macro.sph.stability import StabilityBounds
from adrswarm.neighbors import BUFFER_OVERFLOW
from adrswarm.numerics import TABLEAUX, Tableau, loss_rates, steps_to_cover

__all__ = ["SPHSystem", "SetState"]


class SetState(NamedTuple):
    """The state of one particle set: ``values`` float64 [n, m] (concentrations of its m species)
    and ``motion``: None (fixed set), the shift [d] of a rigid set, or positions [n, d] [length]."""

    values: np.ndarray
    motion: np.ndarray | None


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
        self.kernel = kernel
        self.network = network
        self.n_species = network.n_species
        self._variable_rates = bool(network.variable.any())
        self._k_row = np.ascontiguousarray(network.k.astype(np.float64)[None, :])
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

    @property
    def rebuilds(self) -> int:
        """How many times the cross-set candidate pairs were searched again."""
        return self.coupling.rebuilds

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
        self.coupling = Coupling(self)
        self.pairs = self.coupling.pairs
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
    def initial_state(self) -> list[SetState]:
        """One :class:`SetState` per set, at t = 0."""
        state = []
        for s in self.sets:
            if not s.moving:
                motion = None
            elif s.rigid:
                motion = np.zeros(self.dim)
            else:
                motion = s.points.copy()
            state.append(SetState(s.values.copy(), motion))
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
    def rhs(self, t: float, state: list) -> list[SetState]:
        """Time derivative of the state (same structure as ``state``)."""
        geos = [self.geometry_at(si, st.motion) for si, st in enumerate(state)]
        X = self._X
        for si, (s, (x, _)) in enumerate(zip(self.sets, state)):
            K.fill_columns(x, s.species, X[si])
        self.coupling.add(state, geos, X)
        out = []
        net = self.network
        for si, (s, (x, motion)) in enumerate(zip(self.sets, state)):
            dx = np.zeros_like(x)
            if len(self.relevant[si]):
                if self._variable_rates:  # k at the particles' positions and this stage's time
                    ref, shift = self.positions(si, motion)
                    k = np.ascontiguousarray(net.rate_constants(float(t), self.wrap_positions(ref + shift)).T)
                else:
                    k = self._k_row
                K.add_reactions(
                    X[si], k, net.reactants, self.stoich_local[si], self.relevant[si], self.reaction_gate[si], dx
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
            out.append(SetState(dx, dmotion))
        return out

    # ---------------------------------------------------------------- stability
    def bounds(self, integrator: str, state: list | None = None) -> StabilityBounds:
        """Gershgorin loss rates at ``state`` (default: the initial state) and the stable steps."""
        state = self.initial_state() if state is None else state
        diff = 0.0
        for si, s in enumerate(self.sets):
            if np.any(s.D > 0):
                diff = max(diff, float(np.max(s.D)) * self.geometry_at(si, state[si].motion).row_max)
        xmax = np.zeros(self.n_species)
        for s, (x, _) in zip(self.sets, state):
            if s.n:
                xmax[s.species] = np.max(np.abs(x), axis=0)
        loss = loss_rates(self.network, xmax)
        return StabilityBounds(integrator, TABLEAUX[integrator].beta, diff, float(np.max(loss, initial=0.0)))

    # ---------------------------------------------------------------- stepping
    def step(self, t: float, state: list, dt: float, tableau: Tableau) -> list:
        """One explicit RK step of size dt [time]; returns the new state (``state`` untouched)."""
        if tableau.stages == 1:
            # Euler: the derivative arrays are fresh, so they become the new state in place.
            k = self.rhs(t, state)
            for old, new in zip(state, k):
                for part, base in zip(new, old):
                    if part is not None:
                        part *= dt
                        part += base
            return k
        ks = []
        for i in range(tableau.stages):
            if i == 0:
                stage = state
            else:
                stage = [self._combine(state, ks, tableau.a[i], dt, j) for j in range(len(state))]
            ks.append(self.rhs(t + tableau.c[i] * dt, stage))
        return [self._combine(state, ks, tableau.b, dt, j) for j in range(len(state))]

    def advance(self, state: list, t0: float, t1: float, dt: float, integrator: str = "euler", tick=None) -> list:
        """Integrate from t0 to t1 [time] with equal steps no longer than dt that land on t1
        (:func:`adrswarm.numerics.steps_to_cover`); ``tick()`` is called after each step."""
        tableau = TABLEAUX[integrator]
        n = steps_to_cover(t1 - t0, dt)
        if n == 0:
            return state
        h = (t1 - t0) / n
        t = t0
        for i in range(n):
            state = self.step(t, state, h, tableau)
            t = t0 + (i + 1) * h
            if tick is not None:
                tick()
        return state

    def world_positions(self, state: list, si: int) -> np.ndarray:
        """Current positions of set si [n, d] [length] (in the box on periodic axes)."""
        ref, shift = self.positions(si, state[si].motion)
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
    def _combine(state, ks, coeffs, dt, j) -> SetState:
        """``state[j] + dt sum_i coeffs[i] ks[i][j]``, field by field."""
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
        return SetState(*out)

    # ---------------------------------------------------------------- diagnostics
    def masses(self, state: list) -> np.ndarray:
        """Mass of every species [n_s]: sum_j x_j / n_j over its set."""
        out = np.zeros(self.n_species)
        for si, (s, (x, motion)) in enumerate(zip(self.sets, state)):
            m = np.empty(s.m)
            K.mass_of(x, self.geometry_at(si, motion).n, m)
            out[s.species] = m
        return out

    def masses_inside(self, state: list, lower, upper, open_axis) -> tuple[np.ndarray, np.ndarray]:
        """Mass of every species [n_s] carried by particles inside the domain, and by those past
        an open side (``open_axis`` bool [d]; ``lower``, ``upper`` [d] [length])."""
        inside, outside = np.zeros(self.n_species), np.zeros(self.n_species)
        lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        open_axis = np.asarray(open_axis, dtype=bool)
        for si, (s, (x, motion)) in enumerate(zip(self.sets, state)):
            ref, shift = self.positions(si, motion)
            pos = ref + shift
            past = np.any(open_axis & ((pos < lower) | (pos > upper)), axis=1)
            per_particle = x / self.geometry_at(si, motion).n[:, None]  # [n, m]
            outside[s.species] = per_particle[past].sum(axis=0)
            inside[s.species] = per_particle[~past].sum(axis=0)
        return inside, outside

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
            if K.interpolate_at(pts, *cl, kern.radius, kern.hk, kern.alpha, src, on, buf, vals) == BUFFER_OVERFLOW:
                raise RuntimeError("interpolation buffer overflow (a bug: the buffer holds every particle)")
            out[s.species] = vals.T
        return out
