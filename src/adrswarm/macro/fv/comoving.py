r"""The co-moving finite-volume scheme: one robot grid per motion, each moving with its motion.

Stationary species live on a fixed grid of cell size ``h`` over the domain. The species of each
motion live on a robot grid of the same cell size that moves rigidly with the motion's frame
(:class:`~adrswarm.macro.fv.frames.Frame`): for a uniform velocity, constant or not, advection is
then exact; for a velocity varying in space the grid follows the swarm's centre and only the
residual velocity is left to transport, by conservative swept-region remaps along each axis
(:func:`~adrswarm.macro.fv.compiled.remap_last_axis`, any displacement, axes alternated).
Diffusion on every grid is exact (:class:`~adrswarm.macro.fv.diffusion.ExactDiffusion`).

Reactions couple the grids through their common overlap: on each axis the cell faces of the
fixed grid and of every robot grid cut a fixed cell into pieces, and each piece reacts with its
own cell values (one per grid), so the reaction terms are exact integrals of the
piecewise-constant fields, robots may change motion (a product on another grid lands in the cell
that covers the piece), and every conservation law of the stoichiometry holds to rounding. The
pieces are swept symmetrically; transport and reactions are split (Strang by default).

Open sides absorb: the part of a robot cell past one counts in ``left``, not in ``mass``, and a
cell wholly past it is removed, as the micro model freezes a robot that crosses (docs/model.md 9).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from adrswarm import probe
from adrswarm.macro.fv import compiled as _k
from adrswarm.macro.fv.diffusion import ExactDiffusion, heat_stencil
from adrswarm.macro.fv.frames import Frame
from adrswarm.macro.fv.grid import block_mean, pad3, refined_initial
from adrswarm.macro.fv.plan import Plan
from adrswarm.macro.fv.reactions import split_network, where
from adrswarm.numerics import OPEN, PERIODIC, REFLECTING, TABLEAUX, boundary_codes

__all__ = ["ComovingSolver"]

_SNAP = 1e-9  # fractions of a cell closer than this to a face are put on it (a 1e-9 h shift)


def _region(lo, hi) -> tuple[slice, ...]:
    """The index of box ``lo..hi`` (int64 [3], (x, y, z)) in a field [ns, nz, ny, nx]."""
    return (slice(None), slice(lo[2], hi[2]), slice(lo[1], hi[1]), slice(lo[0], hi[0]))


class _Grid:
    """One motion's robot grid: its species (a contiguous block of the robot array), frame,
    initial offset ``off0`` [3] (robot cell i covers fixed cell off0 + i at t = 0), the largest
    residual speed per axis ``residual_speed`` [3] [length/time] (zero for an exact frame), box
    and diffusion."""

    def __init__(self, name, members, frame, off0, residual_speed):
        self.name, self.members, self.frame = name, members, frame
        self.off0, self.residual_speed = off0, residual_speed
        self.lo = members[0]
        self.hi = members[-1] + 1
        self.box_lo = np.zeros(3, dtype=np.int64)
        self.box_hi = np.zeros(3, dtype=np.int64)
        self.diffusion = None
        self.placed: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # position by time


class ComovingSolver:
    """State and steps of the co-moving scheme (see the module docstring); ``p`` is the
    :class:`~adrswarm.macro.fv.plan.Plan`."""

    def __init__(self, scenario, fv, p: Plan):
        self.dim = d = scenario.dim
        self.refine = fv.refine
        names = scenario.species_names
        motion_of = [scenario.species[i].motion for i in range(len(names))]
        mobile = [i for i, m in enumerate(motion_of) if m is not None]
        motions = list(dict.fromkeys(motion_of[i] for i in mobile))
        order = sorted(mobile, key=lambda i: motions.index(motion_of[i]))  # robot array: grouped by motion
        self.is_mob = np.array([m is not None for m in motion_of], dtype=bool)
        self.net = split_network(scenario.network, self.is_mob, mobile_order=order)
        self.h = pad3(p.cell_size, 1.0)
        self.nfix = pad3([c * fv.refine for c in scenario.grid.cells], 1).astype(np.int64)
        self.mode = boundary_codes([lo for lo, _ in scenario.domain.boundaries()], pad_to=3)
        self.periodic = (self.mode == PERIODIC).astype(np.int64)
        self.open_axis = (self.mode == OPEN) & (np.arange(3) < d)
        self.fixed_volume = float(np.prod(self.h[:d]))
        self.rk_c, self.rk_b = TABLEAUX[fv.reaction_integrator].arrays()
        self.splitting = fv.splitting
        self.lower = np.asarray(scenario.domain.lower, dtype=np.float64)
        self.dt = p.dt_max
        self.k = 0  # whole steps taken
        t_end = scenario.time.t_end
        self.t_end = t_end

        x0 = refined_initial(scenario, fv.refine)  # [ns, NZ, NY, NX]
        self.fix = np.ascontiguousarray(x0[~self.is_mob])
        self.D = scenario.diffusion()[order]
        top = float(x0[self.is_mob].max(initial=0.0))
        self.threshold = fv.threshold * top
        moving_axes = [self.mode[a] != REFLECTING for a in range(d)]

        # Each motion's frame, and how far its grid must reach on each open axis.
        net = scenario.network
        knots = np.linspace(0.0, t_end, max(2, math.ceil(t_end / self.dt) + 1))
        specs = []
        for motion in motions:
            members = [order.index(i) for i in order if motion_of[i] == motion]
            species = [order[m] for m in members]
            field = scenario.motions[motion].field
            mass0 = x0[species].sum(axis=0)  # [NZ, NY, NX]
            start = self._centre_of_mass(mass0) if mass0.sum() > 0 else None
            frame = Frame(field, d, moving_axes, start, self.dt, t_end)
            created_elsewhere = any(
                any(net.stoich[r, s] > 0 for s in species) and not any(q in species for q in net.reactants[r] if q >= 0)
                for r in range(net.n_reactions)
            )
            specs.append((motion, members, frame, mass0, created_elsewhere))

        off0s, sizes, speeds = [], [], []
        for _, members, frame, mass0, created_elsewhere in specs:
            D = float(self.D[members].max(initial=0.0))
            lo_x, hi_x = frame.reach(knots)
            speeds.append(np.zeros(3) if frame.exact else self._residual_speed(scenario, frame))
            travel = speeds[-1] * t_end
            off0 = np.zeros(3, dtype=np.int64)
            size = np.ones(3, dtype=np.int64)
            support = np.argwhere(mass0 > 0)
            for a in range(d):
                ax = 2 - a
                if self.mode[a] != OPEN:
                    off0[a], size[a] = 0, self.nfix[a]
                    continue
                # the domain seen from the frame over the run: robots past it have left
                img_lo = math.floor(-hi_x[a] / self.h[a]) - 2
                img_hi = math.ceil(self.nfix[a] - lo_x[a] / self.h[a]) + 2
                if created_elsewhere or len(support) == 0:
                    lo, hi = img_lo, img_hi
                else:
                    spread = math.sqrt(2.0 * D * t_end)
                    whole_run = heat_stencil(D * t_end / self.h[a] ** 2, 1e-16)
                    m = max(int(math.ceil(fv.margin * spread / self.h[a])), (len(whole_run) - 1) // 2) + 2
                    m += int(math.ceil(travel[a] / self.h[a]))
                    lo = max(int(support[:, ax].min()) - m, img_lo)
                    hi = min(int(support[:, ax].max()) + 1 + m, img_hi)
                off0[a], size[a] = lo, max(hi - lo, 1)
            off0s.append(off0)
            sizes.append(size)
        self.nrob = np.max(np.array(sizes), axis=0) if sizes else np.ones(3, dtype=np.int64)
        self.rob = np.zeros((len(order), self.nrob[2], self.nrob[1], self.nrob[0]))
        self.grids = []
        for (motion, members, frame, _, _), off0, speed in zip(specs, off0s, speeds):
            g = _Grid(motion, members, frame, off0, speed)
            for m in members:
                self._place(self.rob[m], x0[order[m]], off0)
            g.diffusion = ExactDiffusion(self.D[g.lo : g.hi], self.h, d, self.mode, self.nrob)
            g.box_lo, g.box_hi = np.zeros(3, dtype=np.int64), self.nrob.copy()
            self.grids.append(g)
        self.grid_of = np.zeros(len(order), dtype=np.int64)
        for gi, g in enumerate(self.grids):
            self.grid_of[g.lo : g.hi] = gi
            self._rebox(g, np.zeros(3, dtype=np.int64), self.nrob)
        self.mass_lost = 0.0  # robot mass that spread off a robot grid's ends (sized so it stays ~0)
        self.lost_products = np.zeros(len(order))  # products on a grid with no cell there
        self.left = np.zeros(len(order))  # robot mass that crossed an open side [summed concentration]
        self._dep_cache: dict = {}
        self._all_lo = np.zeros(3, dtype=np.int64)
        self._coarse = None  # block means of the fixed grid, kept up to date by _fixed_output
        self._touched_lo, self._touched_hi = self.nfix.copy(), np.zeros(3, dtype=np.int64)
        self._saved_fix: list | None = None  # during output's partial step: (lo, hi, cells) saved

    # ---- geometry
    def _centre_of_mass(self, mass) -> np.ndarray:
        total = mass.sum()
        centre = np.zeros(self.dim)
        for a in range(self.dim):
            ax = 2 - a
            coords = self.lower[a] + self.h[a] * (np.arange(mass.shape[ax]) + 0.5)
            profile = mass.sum(axis=tuple(b for b in range(3) if b != ax))
            centre[a] = float((profile * coords).sum() / total)
        return centre

    def _residual_speed(self, scenario, frame) -> np.ndarray:
        """max |u_a| [length/time, (x, y, z)] over the probe's points and times
        (:mod:`adrswarm.probe`): the field less the frame's velocity."""
        out = np.zeros(3)
        out[: self.dim] = probe.max_abs(scenario, frame.field, shift=lambda t: frame.frame_velocity(t)[: self.dim])
        return out

    def _place(self, dst, src, off0) -> None:
        """Copy fixed-grid field ``src`` [NZ, NY, NX] into robot array ``dst`` at offset ``off0``."""
        s_idx, d_idx = [], []
        for a in (2, 1, 0):
            lo = off0[a]
            n = min(self.nfix[a], lo + self.nrob[a]) - max(0, lo)
            s_idx.append(slice(max(0, lo), max(0, lo) + max(n, 0)))
            d_idx.append(slice(max(0, -lo), max(0, -lo) + max(n, 0)))
        dst[tuple(d_idx)] = src[tuple(s_idx)]

    def position(self, g: _Grid, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Robot cell i of ``g`` covers fixed cells n0 + i (fraction 1 - frac) and n0 + i + 1
        (read-only arrays, kept per time: a step asks for the same few times several times)."""
        placed = g.placed.get(t)
        if placed is None:
            placed = g.placed[t] = self._position(g, t)
        return placed

    def _position(self, g: _Grid, t: float) -> tuple[np.ndarray, np.ndarray]:
        off = g.off0 + g.frame.offset(t) / self.h
        n0 = np.floor(off).astype(np.int64)
        frac = off - n0
        up = frac > 1.0 - _SNAP
        n0[up] += 1
        frac[up | (frac < _SNAP)] = 0.0
        n0 = np.where(self.periodic == 1, n0 % self.nfix, n0)
        n0.setflags(write=False)
        frac.setflags(write=False)
        if len(g.placed) > 8:  # only the times of the current step are asked for again
            g.placed.clear()
        return n0, frac

    def pieces(self, t: float) -> list[tuple[np.ndarray, float, np.ndarray]]:
        """The common overlap of every grid at ``t``: (offs int64 [G, 3], volume fraction, centre
        float64 [3]) per piece; on a piece, fixed cell j meets robot cell ``j + offs[g]`` of grid
        g, and the piece's centre lies at ``j + centre`` in fixed-cell units."""
        placed = [self.position(g, t) for g in self.grids]
        per_axis = []
        for a in range(3):
            cuts = sorted({0.0, 1.0} | {float(f[a]) for _, f in placed if 0.0 < f[a] < 1.0})
            axis = []
            for b0, b1 in zip(cuts[:-1], cuts[1:]):
                mid = 0.5 * (b0 + b1)
                shifts = [-n0[a] - (1 if mid < f[a] else 0) for n0, f in placed]
                axis.append((b1 - b0, shifts, mid))
            per_axis.append(axis)
        out = []
        for combo in itertools.product(*per_axis):
            w = math.prod(c[0] for c in combo)
            offs = np.array([[combo[a][1][g] for a in range(3)] for g in range(len(self.grids))], dtype=np.int64)
            out.append((offs, w, np.array([c[2] for c in combo])))
        return out

    def _rebox(self, g: _Grid, lo=None, hi=None) -> None:
        """Shrink ``g``'s box to its cells above the threshold, searching ``lo..hi`` (default:
        the current box, which must hold every nonzero cell)."""
        lo = g.box_lo if lo is None else np.maximum(lo, 0)
        hi = g.box_hi if hi is None else np.minimum(hi, self.nrob)
        out_lo, out_hi = np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64)
        _k.active_box(self.rob[g.lo : g.hi], lo.astype(np.int64), hi.astype(np.int64), self.threshold, out_lo, out_hi)
        g.box_lo, g.box_hi = out_lo, out_hi

    def _fixed_box(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The fixed cells any grid's active box meets at ``t`` (all of a wrapped axis)."""
        lo, hi = self.nfix.copy(), np.zeros(3, dtype=np.int64)
        for g in self.grids:
            if np.any(g.box_hi <= g.box_lo):
                continue
            n0, _ = self.position(g, t)
            lo = np.minimum(lo, n0 + g.box_lo)
            hi = np.maximum(hi, n0 + g.box_hi + 1)
        for a in range(3):
            if self.mode[a] != OPEN or self.net.mobile.any_source:  # a source may lie anywhere
                lo[a], hi[a] = 0, self.nfix[a]
        return np.maximum(lo, 0), np.minimum(hi, self.nfix)

    # ---- operators
    def transport(self, t: float, dt: float, parity: int) -> None:
        """Residual advection, diffusion and absorption of every grid over [t, t + dt]."""
        for g in self.grids:
            if np.any(g.box_hi <= g.box_lo):
                continue
            if not g.frame.exact:
                axes = list(range(self.dim))
                for a in axes if parity == 0 else axes[::-1]:
                    self._remap(g, a, t, dt)
                self._rebox(g)
            if np.any(self.D[g.lo : g.hi] > 0):
                lo, hi = g.box_lo.copy(), g.box_hi.copy()
                self.mass_lost += g.diffusion.apply(self.rob[g.lo : g.hi], lo, hi, dt) * self.fixed_volume
                g.box_lo, g.box_hi = lo, hi
            self._absorb(g, t + dt)
            self._rebox(g)

    def _absorb(self, g: _Grid, t: float) -> None:
        if not self.open_axis.any():
            return
        n0, frac = self.position(g, t)
        left = np.zeros(g.hi - g.lo)
        _k.absorb(self.rob[g.lo : g.hi], g.box_lo, g.box_hi, n0 + frac + 0.5, self.nfix, self.open_axis, left)
        self.left[g.lo : g.hi] += left

    def _remap(self, g: _Grid, a: int, t: float, dt: float) -> None:
        """Transport grid ``g`` along axis ``a`` by its residual velocity over [t, t + dt]."""
        static = not g.frame.field.is_time_dependent and g.frame.kind == "fixed"
        key = (id(g), a, dt)
        if static and key in self._dep_cache:
            dep, f_lo, f_hi = self._dep_cache[key]
        else:
            if static or self.mode[a] == PERIODIC:
                box_lo, box_hi = np.zeros(3, dtype=np.int64), self.nrob.copy()
            else:
                box_lo, box_hi = g.box_lo, g.box_hi
            dep, f_lo, f_hi = self._departures(g, a, t, dt, box_lo, box_hi)
            if static:
                self._dep_cache[key] = (dep, f_lo, f_hi)
        view = self.rob[g.lo : g.hi]
        # bring axis ``a`` last: (s, z, y, x) -> x last already; y: (s, z, x, y); z: (s, y, x, z)
        order = {0: (0, 1, 2, 3), 1: (0, 1, 3, 2), 2: (0, 2, 3, 1)}[a]
        lines = view.transpose(order)
        scratch = np.zeros(lines.shape[1] * lines.shape[2])
        mode = self.mode[a]
        for s in range(lines.shape[0]):
            work = np.ascontiguousarray(lines[s])
            self.mass_lost += _k.remap_last_axis(work, dep, f_lo, f_hi, mode, scratch) * self.fixed_volume
            lines[s] = work
        if f_hi > f_lo:  # the faces f_lo..f_hi - 1 may have filled cells f_lo - 1 .. f_hi - 1
            g.box_lo[a] = min(g.box_lo[a], max(f_lo - 1, 0))
            g.box_hi[a] = max(g.box_hi[a], min(f_hi, self.nrob[a]))

    def _departures(self, g: _Grid, a: int, t: float, dt: float, box_lo, box_hi):
        """Departure distances [cells] of the faces along axis ``a`` (array [.., .., n + 1] in the
        layout of :meth:`_remap`) over [t, t + dt], by the midpoint rule backwards in time."""
        d = self.dim
        n = int(self.nrob[a])
        # faces that can carry flux: the box and how far the residual reaches in one step
        reach = int(math.ceil(g.residual_speed[a] * dt / self.h[a])) + 2
        if self.mode[a] == PERIODIC:
            f_lo, f_hi = 0, n + 1
        else:
            f_lo, f_hi = max(0, int(box_lo[a]) - reach), min(n + 1, int(box_hi[a]) + reach + 1)
        trans = {0: (2, 1), 1: (2, 0), 2: (1, 0)}[a]  # transverse axes of the line layout, in order
        dep = np.zeros((self.nrob[trans[0]], self.nrob[trans[1]], n + 1))
        ranges = []
        for b in trans:
            if b < d and self.mode[b] != PERIODIC:
                ranges.append(np.arange(int(box_lo[b]), int(box_hi[b])))
            else:
                ranges.append(np.arange(int(self.nrob[b])))
        faces = np.arange(f_lo, f_hi)
        if faces.size == 0 or any(r.size == 0 for r in ranges):
            return dep, f_lo, f_lo
        mesh = np.meshgrid(ranges[0], ranges[1], faces, indexing="ij")
        xi = np.zeros((mesh[0].size, d))
        for b, idx in zip(trans + (a,), mesh):
            if b >= d:
                continue
            centre = 0.0 if b == a else 0.5
            xi[:, b] = self.lower[b] + self.h[b] * (g.off0[b] + idx.ravel() + centre)
        u1 = g.frame.residual(xi, t + dt, a)
        mid = xi.copy()
        mid[:, a] -= 0.5 * dt * u1
        u2 = g.frame.residual(mid, t + 0.5 * dt, a)
        dist = (dt * u2 / self.h[a]).reshape(mesh[0].shape)
        if self.mode[a] == REFLECTING:
            dist[..., faces == 0] = 0.0
            dist[..., faces == n] = 0.0
        i0 = ranges[0][:, None, None]
        i1 = ranges[1][None, :, None]
        dep[i0, i1, faces[None, None, :]] = dist
        if self.mode[a] == PERIODIC:
            dep[..., n] = dep[..., 0]
        return dep, f_lo, f_hi

    def react(self, t: float, tau: float, start: float) -> None:
        """Reactions for ``tau`` [time] at the grids' positions at time ``t``, the pieces swept
        symmetrically (half steps forward, then back: second order, each sweep cell by cell).
        They cover the times ``start .. start + tau``, at which rates that depend on time are
        read (the forward sweep the first half, the backward sweep the second)."""
        if self.net.n_reactions == 0 or tau <= 0:
            return
        d, lower, h = self.dim, self.lower, self.h
        if self.net.fixed.rx.size:
            self._touch(np.zeros(3, dtype=np.int64), self.nfix)
            _k.react_fixed_rk(self.fix, 0.5 * tau, self.rk_c, self.rk_b, self.net.fixed, where(lower, h, d, start))
        active = any(np.all(g.box_hi > g.box_lo) for g in self.grids) or self.net.mobile.any_source
        if self.net.mobile.rx.size and active:
            j_lo, j_hi = self._fixed_box(t)
            if np.all(j_hi > j_lo):
                self._touch(j_lo, j_hi)
                pieces = self.pieces(t)
                half = 0.5 * tau
                forward = [(o, w, half, where(lower, h, d, start, c)) for o, w, c in pieces[:-1]]
                back = [(o, w, half, where(lower, h, d, start + half, c)) for o, w, c in pieces[-2::-1]]
                last = pieces[-1]
                sweep = forward + [(last[0], last[1], tau, where(lower, h, d, start, last[2]))] + back
                for offs, w, step, at in sweep:
                    _k.react_pieces_rk(
                        self.rob,
                        self.fix,
                        self.lost_products,
                        self.grid_of,
                        offs,
                        self.periodic,
                        j_lo,
                        j_hi,
                        step,
                        w,
                        self.rk_c,
                        self.rk_b,
                        self.threshold,
                        self.net.mobile,
                        at,
                    )
                if len(self.grids) > 1 or self.net.mobile.any_source:  # products may lie outside a box
                    for g in self.grids:
                        n0, _ = self.position(g, t)
                        lo = np.minimum(np.where(g.box_hi > g.box_lo, g.box_lo, self.nrob), j_lo - n0 - 1)
                        hi = np.maximum(g.box_hi, j_hi - n0 + 1)
                        wrapped = self.mode != OPEN
                        self._rebox(g, np.where(wrapped, 0, lo), np.where(wrapped, self.nrob, hi))
        if self.net.fixed.rx.size:
            _k.react_fixed_rk(
                self.fix, 0.5 * tau, self.rk_c, self.rk_b, self.net.fixed, where(lower, h, d, start + 0.5 * tau)
            )

    def _touch(self, lo, hi) -> None:
        """Record that reactions will change the fixed cells of box ``lo..hi`` (called before
        they do: during :meth:`output`'s partial step the box is first saved for the restore)."""
        if self._saved_fix is not None:
            self._saved_fix.append((lo.copy(), hi.copy(), self.fix[_region(lo, hi)].copy()))
        self._touched_lo = np.minimum(self._touched_lo, lo)
        self._touched_hi = np.maximum(self._touched_hi, hi)

    def _fixed_output(self) -> np.ndarray:
        """Block means of the fixed grid [nss, *coarse], recomputed only over what reactions
        touched since the cache was last brought up to date (only flowers near robots change)."""
        if self._coarse is None:
            self._coarse = block_mean(self.fix, self.refine, self.dim)
        elif np.all(self._touched_hi > self._touched_lo):
            r = np.where(np.arange(3) < self.dim, self.refine, 1)
            c_lo, c_hi = self._touched_lo // r, -(-self._touched_hi // r)
            f_lo, f_hi = c_lo * r, c_hi * r
            block = self.fix[:, f_lo[2] : f_hi[2], f_lo[1] : f_hi[1], f_lo[0] : f_hi[0]]
            n = c_hi - c_lo
            means = block.reshape(block.shape[0], n[2], r[2], n[1], r[1], n[0], r[0]).mean(axis=(2, 4, 6))
            self._coarse[:, c_lo[2] : c_hi[2], c_lo[1] : c_hi[1], c_lo[0] : c_hi[0]] = means
        self._touched_lo, self._touched_hi = self.nfix.copy(), np.zeros(3, dtype=np.int64)
        return self._coarse

    def output_fields(self, t: float) -> np.ndarray:
        """All species on the output grid [ns, *grid.shape] (robots deposited conservatively)."""
        fixed = self._fixed_output()
        coarse = fixed.shape[1:]
        mob = np.zeros((self.rob.shape[0],) + coarse)
        for g in self.grids:
            n0, frac = self.position(g, t)
            for corner in np.ndindex(2, 2, 2):
                w = math.prod(float(frac[a]) if corner[a] else 1.0 - float(frac[a]) for a in range(3))
                if w > 0.0:
                    shift = n0 + np.array(corner, dtype=np.int64)
                    _k.deposit_box(
                        self.rob[g.lo : g.hi],
                        self._all_lo,  # every cell: those below the threshold keep their mass
                        self.nrob,
                        shift,
                        w,
                        self.nfix,
                        self.periodic,
                        self.refine,
                        mob[g.lo : g.hi],
                    )
        out = np.empty((len(self.is_mob),) + coarse)
        out[self.is_mob] = mob[self.net.mobile_rows]  # robot-array rows in the scenario's order
        out[~self.is_mob] = fixed
        return out.reshape((len(self.is_mob),) + coarse[3 - self.dim :])

    def _inside_and_total(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Per robot-array row: summed concentration inside the domain, and in all."""
        inside, total = np.zeros(self.rob.shape[0]), np.zeros(self.rob.shape[0])
        for g in self.grids:
            n0, frac = self.position(g, t)
            _k.inside_sums(
                self.rob[g.lo : g.hi],
                self._all_lo,
                self.nrob,
                n0 + frac + 0.5,
                self.nfix,
                self.open_axis,
                inside[g.lo : g.hi],
                total[g.lo : g.hi],
            )
        return inside, total

    def masses_and_left(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Mass inside the domain and mass that left through open sides, per species [mass]:
        a robot cell straddling a side counts by its parts (stationary species never leave)."""
        inside, total = self._inside_and_total(t)
        mass, left = np.zeros(len(self.is_mob)), np.zeros(len(self.is_mob))
        rows = self.net.mobile_rows
        mass[self.is_mob] = inside[rows] * self.fixed_volume
        left[self.is_mob] = (self.left + total - inside)[rows] * self.fixed_volume
        mass[~self.is_mob] = self.fix.sum(axis=(1, 2, 3)) * self.fixed_volume
        return mass, left

    # ---- time stepping
    def _state(self):
        boxes = [(g.box_lo.copy(), g.box_hi.copy()) for g in self.grids]
        cache = (
            None if self._coarse is None else self._coarse.copy(),
            self._touched_lo.copy(),
            self._touched_hi.copy(),
        )
        self._saved_fix = []  # the fixed cells are saved box by box as reactions touch them
        return (
            self.rob.copy(),
            boxes,
            self.mass_lost,
            self.left.copy(),
            self.lost_products.copy(),
            cache,
        )

    def _restore(self, state) -> None:
        self.rob, boxes, self.mass_lost, self.left, self.lost_products, cache = state
        for lo, hi, block in reversed(self._saved_fix):
            self.fix[_region(lo, hi)] = block
        self._saved_fix = None
        self._coarse, self._touched_lo, self._touched_hi = cache
        for g, (lo, hi) in zip(self.grids, boxes):
            g.box_lo, g.box_hi = lo, hi

    def step_to(self, t: float, tick) -> None:
        """Advance the main sequence to the last whole step at or before ``t``.

        The main sequence holds the state just after the transport of step ``k`` (time
        ``t_k = k dt``), before its reactions: Strang's two half steps of reactions between
        transports are taken as one step of ``dt`` (the first as ``dt / 2``).
        """
        while (self.k + 1) * self.dt <= t + 1e-9 * self.dt:
            strang = self.splitting == "strang"
            tau = self.dt if self.k > 0 else (0.5 * self.dt if strang else 0.0)
            # Strang: the reactions of t_k cover t_k - dt/2 .. t_k + dt/2 (0 .. dt/2 first);
            # Lie: t_k - dt .. t_k, after the transport of the step before
            t_k = self.k * self.dt
            self.react(t_k, tau, t_k + (0.5 * self.dt if strang else 0.0) - tau)
            self.transport(self.k * self.dt, self.dt, self.k % 2)
            self.k += 1
            tick()

    def output(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Concentrations on the output grid and masses at ``t`` (main state left untouched).

        From the main state at ``t_k <= t`` this completes step k's reactions and takes one split
        step of ``tau = t - t_k`` on a copy, so the main sequence stays on whole-cell positions.
        """
        t_k = self.k * self.dt
        tau = t - t_k
        if tau < 1e-9 * self.dt:
            tau = 0.0
        self._fixed_output()  # bring the cache up to the main state before the partial step
        saved = self._state()
        strang = self.splitting == "strang"
        tail = 0.0 if self.k == 0 else (0.5 * self.dt if strang else self.dt)
        self.react(t_k, tail + (0.5 * tau if strang else 0.0), t_k - tail)
        if tau > 0:
            self.transport(t_k, tau, self.k % 2)
            self.react(t, 0.5 * tau if strang else tau, t - (0.5 * tau if strang else tau))
        result = (self.output_fields(t), *self.masses_and_left(t))
        self._restore(saved)
        return result
