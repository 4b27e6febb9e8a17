r"""The fixed-grid flux scheme of the finite-volume backend, for any velocity field.

Every species lives on one grid of cell size ``h``. The semi-discrete system is

    dx_c/dt = -(1/V_c) sum_faces F.n A + R(x_c),      F = v x - D grad x,

with the advective flux upwinded from MUSCL states (slope limiter ``limiter``) and the face
velocity ``v.n`` evaluated at the face centre; being the divergence of ``v x``, it contains the
``- x div v`` term of eq. (7) exactly. It is integrated as a whole by Heun or classical RK4 under
the step limit checked by :func:`adrswarm.macro.fv.plan.plan`; when diffusion would set
that limit, it is split off instead (option ``diffusion``) and solved exactly by the lattice heat
kernel in two half steps around each advection-reaction step (Strang). Open boundaries absorb
(elements that cross them leave, as in the micro model; the mass that left is recorded),
reflecting ones carry no flux, periodic ones wrap. Among obstacles each step works only on the
active box of cells above ``fv.threshold`` (see :class:`FluxSolver`).
"""

from __future__ import annotations

import numpy as np

from adrswarm.environment.checks import has_environment
from adrswarm.macro.fv import compiled as _k
from adrswarm.macro.fv.diffusion import ExactDiffusion
from adrswarm.macro.fv.grid import block_mean, obstacle_cells, pad3, refined_initial
from adrswarm.macro.fv.reactions import split_network, where
from adrswarm.motion import VelocityField
from adrswarm.numerics import PERIODIC, REFLECTING, TABLEAUX, boundary_codes, steps_to_cover

__all__ = ["FluxSolver"]

_LIMITERS = {"upwind": 0, "minmod": 1, "vanleer": 2}
_PERMS = [(0, 1, 2), (0, 2, 1), (2, 1, 0)]  # array axes (z, y, x) -> spatial axis last


class FluxSolver:
    """State and steps of the flux scheme; ``plan`` is the :class:`~adrswarm.macro.fv.plan.Plan`."""

    def __init__(self, scenario, fv, plan):
        self.dim = d = scenario.dim
        self.refine = fv.refine
        names = scenario.species_names
        is_mob = np.array([scenario.motion_of(s) is not None for s in names], dtype=bool)
        # One grid for everything: treat every species as "stationary" in the kernel's sense.
        self.net = split_network(scenario.network, np.zeros(len(names), dtype=bool))
        self.x = np.ascontiguousarray(refined_initial(scenario, fv.refine))
        # obstacles: int8 [NZ, NY, NX] kinds of the fine cells (a [1, 1, 1] stand-in without)
        self.walls = has_environment(scenario)
        self.blocked = obstacle_cells(scenario, fv.refine, self.x) if self.walls else np.zeros((1, 1, 1), np.int8)
        self._buffers = tuple(np.empty_like(self.x) for _ in range(3))  # RK sums, rates, stage: reused
        self.h = pad3(plan.cell_size, 1.0)
        self.volume = float(np.prod(self.h[:d]))
        self.mode = boundary_codes([lo for lo, _ in scenario.domain.boundaries()], pad_to=3)
        self.limiter = _LIMITERS[fv.limiter]
        self.rk_c, self.rk_b = TABLEAUX[fv.reaction_integrator].arrays()
        self.dt_max = plan.dt_max
        self.t = 0.0
        self.mass_lost = 0.0  # kept for the Result's attrs: this grid covers the domain
        self.left = np.zeros(self.x.shape[0])  # mass that crossed an open side, per species
        self.D = scenario.diffusion()
        lower = self.lower = np.asarray(scenario.domain.lower, dtype=np.float64)
        shape = self.x.shape[1:]  # (NZ, NY, NX)
        self.motions = []  # (species indices, field, face points per axis)
        groups: dict[str, list[int]] = {}
        for s in np.flatnonzero(is_mob):
            groups.setdefault(scenario.species[s].motion, []).append(int(s))
        for motion, members in groups.items():
            field = scenario.motions[motion].field
            faces = []
            for a in range(d):
                coords = [
                    lower[b] + self.h[b] * (np.arange(shape[2 - b] + (b == a)) + (0.0 if b == a else 0.5))
                    for b in range(d)
                ]
                mesh = np.meshgrid(*coords[::-1], indexing="ij")
                points = np.stack([m.ravel() for m in mesh[::-1]], axis=1)
                face_shape = list(shape)
                face_shape[2 - a] += 1
                faces.append((points, tuple(face_shape)))
            cached = None if field.is_time_dependent else self._face_velocities(field, faces, 0.0)
            self.motions.append((np.array(members), field, faces, cached))
        # A D that varies: D at the fine cells' centres, read at each stage time when it reads t
        # (cached otherwise); those species' diffusion is lap(D x) (diffuse_last_axis).
        self.varying = []  # (species, expression, cell centres, D [NZ, NY, NX] or None) per motion
        centres = None
        for name in scenario.varying_diffusion:
            if centres is None:
                coords = [lower[b] + self.h[b] * (np.arange(shape[2 - b]) + 0.5) for b in range(d)]
                mesh = np.meshgrid(*coords[::-1], indexing="ij")
                centres = np.stack([m.ravel() for m in mesh[::-1]], axis=1)
            # one component of a field: its tables read by the kernels' block code
            expr = VelocityField((scenario.motions[name].D_expression,))
            cached = None if expr.is_time_dependent else self._cell_values(expr, centres, shape, 0.0)
            members = groups.get(name, [])
            self.varying.append((members, expr, centres, cached))
            self.D[members] = 0.0  # flux_last_axis then carries advection alone
        self.line_outflow = np.zeros(int(np.prod(shape)))  # per-line scratch of flux_last_axis
        self.split = plan.split_diffusion
        self.grid_n = np.array(shape[::-1], dtype=np.int64)  # (nx, ny, nz)
        self.diffusion = ExactDiffusion(self.D, self.h, d, self.mode, self.grid_n) if self.split else None
        # Among obstacles, each step works on the active box: the cells where some mobile
        # species exceeds ``fv.threshold`` times the largest initial mobile concentration,
        # widened by how far the stencil reaches in a step (2 cells a stage: the MUSCL states).
        # Outside it nothing moves or reacts (its mass is kept, as the co-moving scheme keeps
        # its cells below the threshold); the box's ends inside the domain carry no flux, so mass
        # is conserved to rounding. Only where every reaction has a mobile reactant (otherwise a
        # reaction could run anywhere) and never without obstacles (those runs stay as they were).
        self.mobile_index = np.flatnonzero(is_mob)
        every_mobile = all(any(is_mob[q] for q in row if q >= 0) for row in scenario.network.reactants)
        top = float(self.x[is_mob].max(initial=0.0))
        self.box_threshold = fv.threshold * top if self.walls and every_mobile and fv.threshold > 0 else None
        self.box_reach = 2 * len(self.rk_b) + 1
        self.box = (np.zeros(3, dtype=np.int64), self.grid_n.copy())

    def _active_box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` int64 [3] (x, y, z) cells of this step's active box (the whole grid
        without a threshold, and along periodic axes)."""
        full_lo, full_hi = np.zeros(3, dtype=np.int64), self.grid_n.copy()
        if self.box_threshold is None:
            return full_lo, full_hi
        lo, hi = np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64)
        _k.active_box(self.x[self.mobile_index], full_lo, full_hi, self.box_threshold, lo, hi)
        if np.all(hi <= lo):
            return lo, lo.copy()  # nothing above the threshold: nothing moves
        lo = np.maximum(lo - self.box_reach, 0)
        hi = np.minimum(hi + self.box_reach, full_hi)
        periodic = np.asarray(self.mode) == PERIODIC
        lo[periodic], hi[periodic] = 0, full_hi[periodic]
        return lo, hi

    def _face_velocities(self, field, faces, t):
        out = []
        for a, (pts, face_shape) in enumerate(faces):
            u = np.ascontiguousarray(field(pts, t)[:, a].reshape(face_shape))
            ax = 2 - a
            if self.mode[a] == REFLECTING:  # no flow through a wall
                idx = [slice(None)] * 3
                idx[ax] = 0
                u[tuple(idx)] = 0.0
                idx[ax] = -1
                u[tuple(idx)] = 0.0
            elif self.mode[a] == PERIODIC:  # the two ends are one face
                lo = [slice(None)] * 3
                hi = [slice(None)] * 3
                lo[ax], hi[ax] = 0, -1
                u[tuple(hi)] = u[tuple(lo)]
            out.append(u)
        return out

    @staticmethod
    def _cell_values(field, centres, shape, t) -> np.ndarray:
        return np.ascontiguousarray(field(centres, t)[:, 0].reshape(shape))

    def rhs(self, x, t, out) -> np.ndarray:
        """d x / dt into ``out`` (zero outside the active box ``self.box``); returns the
        outflow rate through open boundaries per species [mass/time]."""
        out[:] = 0.0
        outflow = np.zeros(x.shape[0])
        lo, hi = self.box
        if np.any(hi <= lo):
            return outflow
        cells = tuple(slice(lo[a], hi[a]) for a in (2, 1, 0))  # (z, y, x) of the box
        blocked = self.blocked[cells] if self.walls else self.blocked
        for members, field, faces, cached in self.motions:
            velocities = cached if cached is not None else self._face_velocities(field, faces, t)
            for a in range(self.dim):
                perm = _PERMS[a]
                ax = 2 - a
                faces_of = list(cells)
                faces_of[ax] = slice(lo[a], hi[a] + 1)
                u = velocities[a][tuple(faces_of)].transpose(perm)
                for s in members:
                    outflow[s] += _k.flux_last_axis(
                        x[s][cells].transpose(perm),
                        u,
                        0.0 if self.split else self.D[s],
                        self.h[a],
                        self.mode[a],
                        self.limiter,
                        out[s][cells].transpose(perm),
                        self.line_outflow,
                        blocked.transpose(perm),
                        self.walls,
                        lo[a] > 0,
                        hi[a] < self.grid_n[a],
                    )
        for members, expr, centres, cached in self.varying:
            D = cached if cached is not None else self._cell_values(expr, centres, x.shape[1:], t)
            for s in members:
                w = x[s] * D
                for a in range(self.dim):
                    perm = _PERMS[a]
                    outflow[s] += _k.diffuse_last_axis(
                        w.transpose(perm),
                        self.h[a],
                        self.mode[a],
                        out[s].transpose(perm),
                        self.line_outflow,
                        self.blocked.transpose(perm),
                        self.walls,
                    )
        if self.net.n_reactions:
            corner = self.lower + self.h[: self.dim] * lo[: self.dim]
            _k.add_reaction_rates(
                x[(slice(None), *cells)], out[(slice(None), *cells)], self.net.fixed, where(corner, self.h, self.dim, t)
            )
        return outflow * self.volume

    def _diffuse(self, dt: float) -> None:
        lo, hi = np.zeros(3, dtype=np.int64), self.grid_n.copy()
        before = self.x.sum(axis=(1, 2, 3))
        self.diffusion.apply(self.x, lo, hi, dt)
        self.left += (before - self.x.sum(axis=(1, 2, 3))) * self.volume

    def step(self, dt: float) -> None:
        """One explicit RK step of advection and reactions (and of diffusion when it is not
        split off)."""
        acc, kk, stage = self._buffers
        acc[:] = 0.0
        self.box = self._active_box()
        lost = np.zeros(self.x.shape[0])
        for c, b in zip(self.rk_c, self.rk_b):
            if c == 0.0:
                stage[:] = self.x
            else:
                _k.add_scaled(stage, self.x, c * dt, kk)
            lost += b * self.rhs(stage, self.t + c * dt, kk)
            _k.add_scaled(acc, acc, b, kk)
        _k.add_scaled(self.x, self.x, dt, acc)
        self.left += dt * lost
        self.t += dt

    def step_to(self, t: float, tick) -> None:
        """Steps of at most ``dt_max`` that land exactly on ``t``."""
        remaining = t - self.t
        if remaining <= 1e-12 * max(1.0, abs(t)):
            return
        n = max(1, steps_to_cover(remaining, self.dt_max))
        dt = remaining / n
        # Split diffusion: D(dt/2) R D(dt/2) per step, with the inner half steps of neighbouring
        # steps taken as one whole step (the lattice heat kernels compose exactly).
        if self.split:
            self._diffuse(0.5 * dt)
        for i in range(n):
            self.step(dt)
            if self.split:
                self._diffuse(dt if i < n - 1 else 0.5 * dt)
            tick()
        self.t = t

    def output(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Concentrations on the output grid, masses and the mass that left, at ``t``."""
        mass = self.x.reshape(self.x.shape[0], -1).sum(axis=1) * self.volume
        coarse = block_mean(self.x, self.refine, self.dim)
        return coarse.reshape((coarse.shape[0],) + coarse.shape[4 - self.dim :]), mass, self.left.copy()
