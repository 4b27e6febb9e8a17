r"""The co-moving finite-volume scheme: one uniform velocity shared by every mobile species.

Stationary species live on a fixed grid of cell size ``h`` over the domain; mobile species on a
grid of the same cell size that moves with ``v``, so advection is exact: after time ``t`` the robot
grid sits ``v t / h`` cells further on, a whole number plus a fraction ``f``. Diffusion on the
moving grid is exact (:class:`~adrswarm.macro.fv.diffusion.ExactDiffusion`). Reactions couple the
two grids through their overlaps: a robot cell covers fixed cells with volume fractions ``1 - f``
and ``f`` per axis, and each overlap reacts with its own pair of cell values, so reaction terms
are exact integrals of the piecewise-constant fields and every conservation law of the
stoichiometry holds to rounding. Transport and reactions are split (Strang by default).
"""

from __future__ import annotations

import math

import numpy as np

from adrswarm.macro.fv import compiled as _k
from adrswarm.macro.fv.diffusion import ExactDiffusion, heat_stencil
from adrswarm.macro.fv.grid import block_mean, pad3, refined_initial
from adrswarm.macro.fv.plan import Plan
from adrswarm.macro.fv.reactions import split_network
from adrswarm.numerics import OPEN, PERIODIC, TABLEAUX, boundary_codes

__all__ = ["ComovingSolver"]

_SNAP = 1e-9  # fractions of a cell closer than this to a face are put on it (a 1e-9 h shift)


class ComovingSolver:
    """State and steps of the co-moving scheme (see the module docstring); ``p`` is the
    :class:`~adrswarm.macro.fv.plan.Plan`."""

    def __init__(self, scenario, fv, p: Plan):
        self.dim = d = scenario.dim
        self.refine = fv.refine
        names = scenario.species_names
        self.is_mob = np.array([scenario.motion_of(s) is not None for s in names], dtype=bool)
        self.net = split_network(scenario.network, self.is_mob)
        self.h = pad3(p.cell_size, 1.0)
        self.nfix = pad3([c * fv.refine for c in scenario.grid.cells], 1).astype(np.int64)
        self.v = pad3(p.velocity, 0.0)
        self.mode = boundary_codes([lo for lo, _ in scenario.domain.boundaries()], pad_to=3)
        self.periodic = (self.mode == PERIODIC).astype(np.int64)
        self.D = scenario.diffusion()[self.is_mob]
        self.fixed_volume = float(np.prod(self.h[:d]))
        self.rk_c, self.rk_b = TABLEAUX[fv.reaction_integrator].arrays()
        self.splitting = fv.splitting

        x0 = refined_initial(scenario, fv.refine)  # [ns, NZ, NY, NX]
        mob0 = x0[self.is_mob]
        self.fix = np.ascontiguousarray(x0[~self.is_mob])
        top = float(mob0.max(initial=0.0))
        self.threshold = fv.threshold * top
        spread = math.sqrt(2.0 * float(self.D.max(initial=0.0)) * scenario.time.t_end)
        self.off0 = np.zeros(3, dtype=np.int64)
        nrob = np.ones(3, dtype=np.int64)
        support = np.argwhere(mob0.sum(axis=0) > 0) if mob0.size else np.zeros((0, 3), dtype=np.int64)
        for a in range(d):
            ax = 2 - a  # array axis of spatial axis a
            if self.mode[a] != OPEN:
                nrob[a] = self.nfix[a]
                continue
            lo, hi = (support[:, ax].min(), support[:, ax].max() + 1) if len(support) else (0, 1)
            # On coarse cells the discrete kernel's tail is heavier than the Gaussian's: also reach
            # where exp(D t_end L_h), the whole run's diffusion, falls below 1e-16.
            whole_run = heat_stencil(float(self.D.max(initial=0.0)) * scenario.time.t_end / self.h[a] ** 2, 1e-16)
            m = max(int(math.ceil(fv.margin * spread / self.h[a])), (len(whole_run) - 1) // 2) + 2
            self.off0[a] = lo - m
            nrob[a] = hi - lo + 2 * m
        self.nrob = nrob
        self.rob = np.zeros((int(self.is_mob.sum()), nrob[2], nrob[1], nrob[0]))
        src = [slice(None)] + [slice(None)] * 3
        dst = [slice(None)] + [slice(None)] * 3
        for a in range(3):
            ax = 3 - a
            lo = self.off0[a]
            n = min(self.nfix[a], lo + nrob[a]) - max(0, lo)
            src[ax] = slice(max(0, lo), max(0, lo) + n)
            dst[ax] = slice(max(0, -lo), max(0, -lo) + n)
        self.rob[tuple(dst)] = mob0[tuple(src)]
        self.mass_lost = 0.0  # robot mass diffused off the robot grid's open edges
        self.stationary_lost = np.zeros(self.fix.shape[0])
        self.box_lo = np.zeros(3, dtype=np.int64)
        self.box_hi = nrob.copy()
        self._rebox(self.box_lo, self.box_hi)
        self.diffusion = ExactDiffusion(self.D, self.h, d, self.mode, nrob)
        self.dt = p.dt_max
        self.k = 0  # whole steps taken

    # ---- geometry
    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Robot cell i covers fixed cells n0 + i (fraction 1 - frac) and n0 + i + 1 (frac)."""
        off = self.off0 + self.v * t / self.h
        n0 = np.floor(off).astype(np.int64)
        frac = off - n0
        up = frac > 1.0 - _SNAP
        n0[up] += 1
        frac[up | (frac < _SNAP)] = 0.0
        n0 = np.where(self.periodic == 1, n0 % self.nfix, n0)
        return n0, frac

    def corners(self, t: float) -> list[tuple[np.ndarray, float]]:
        """The overlaps at time ``t`` as (shift [3], volume fraction): robot cell i meets fixed
        cell ``shift + i`` for each of the up to 2^d corners of nonzero fraction."""
        n0, frac = self.offset(t)
        out = []
        for corner in np.ndindex(2, 2, 2):
            w = 1.0
            for a in range(3):
                w *= float(frac[a]) if corner[a] else 1.0 - float(frac[a])
            if w > 0.0:
                out.append((n0 + np.array(corner, dtype=np.int64), w))
        return out

    def _rebox(self, lo, hi):
        out_lo, out_hi = np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64)
        _k.active_box(self.rob, lo, hi, self.threshold, out_lo, out_hi)
        self.box_lo, self.box_hi = out_lo, out_hi

    # ---- operators
    def diffuse(self, dt: float) -> None:
        if self.rob.shape[0] == 0 or not np.any(self.D > 0):
            return
        lo, hi = self.box_lo.copy(), self.box_hi.copy()
        if np.any(hi <= lo):
            return
        self.mass_lost += self.diffusion.apply(self.rob, lo, hi, dt) * self.fixed_volume
        self._rebox(lo, hi)

    def react(self, t: float, tau: float) -> None:
        """Reactions for ``tau`` [time] at the robot grid's position at time ``t``.

        With the robot grid on whole cells each robot cell meets one fixed cell; otherwise the
        overlaps of the 2^d corners are swept symmetrically (half steps forward, then back), which
        keeps the step second order and every sweep cell by cell.
        """
        if self.net.n_reactions == 0 or tau <= 0:
            return
        if self.net.fixed.rx.size:
            _k.react_fixed_rk(self.fix, 0.5 * tau, self.rk_c, self.rk_b, self.net.fixed)
        if self.net.mobile.rx.size and np.all(self.box_hi > self.box_lo):
            corners = self.corners(t)
            sweep = [(c, w, 0.5 * tau) for c, w in corners[:-1]]
            sweep = sweep + [(corners[-1][0], corners[-1][1], tau)] + sweep[::-1]
            for shift, w, step in sweep:
                _k.react_cells_rk(
                    self.rob,
                    self.fix,
                    self.stationary_lost,
                    self.box_lo,
                    self.box_hi,
                    shift,
                    self.nfix,
                    self.periodic,
                    step,
                    w,
                    self.rk_c,
                    self.rk_b,
                    self.threshold,
                    self.net.mobile,
                )
        if self.net.fixed.rx.size:
            _k.react_fixed_rk(self.fix, 0.5 * tau, self.rk_c, self.rk_b, self.net.fixed)

    def output_fields(self, t: float) -> np.ndarray:
        """All species on the output grid [ns, *grid.shape] (robots deposited conservatively)."""
        fixed = block_mean(self.fix, self.refine, self.dim)
        coarse = fixed.shape[1:]
        mob = np.zeros((self.rob.shape[0],) + coarse)
        for shift, w in self.corners(t):
            _k.deposit(self.rob, shift, w, self.nfix, self.periodic, self.refine, mob)
        out = np.empty((len(self.is_mob),) + coarse)
        out[self.is_mob] = mob
        out[~self.is_mob] = fixed
        return out.reshape((len(self.is_mob),) + coarse[3 - self.dim :])

    def masses(self) -> np.ndarray:
        m = np.zeros(len(self.is_mob))
        m[self.is_mob] = self.rob.sum(axis=(1, 2, 3)) * self.fixed_volume
        m[~self.is_mob] = self.fix.sum(axis=(1, 2, 3)) * self.fixed_volume
        return m

    # ---- time stepping
    def _state(self):
        return (
            self.rob.copy(),
            self.fix.copy(),
            self.box_lo.copy(),
            self.box_hi.copy(),
            self.mass_lost,
            self.stationary_lost.copy(),
        )

    def _restore(self, state) -> None:
        self.rob, self.fix, self.box_lo, self.box_hi, self.mass_lost, self.stationary_lost = state

    def step_to(self, t: float, tick) -> None:
        """Advance the main sequence to the last whole step at or before ``t``.

        The main sequence holds the state just after the transport of step ``k`` (time
        ``t_k = k dt``), before its reactions: Strang's two half steps of reactions between
        transports are taken as one step of ``dt`` (the first as ``dt / 2``).
        """
        while (self.k + 1) * self.dt <= t + 1e-9 * self.dt:
            strang = self.splitting == "strang"
            tau = self.dt if self.k > 0 else (0.5 * self.dt if strang else 0.0)
            self.react(self.k * self.dt, tau)
            self.diffuse(self.dt)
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
        saved = self._state()
        strang = self.splitting == "strang"
        tail = 0.0 if self.k == 0 else (0.5 * self.dt if strang else self.dt)
        self.react(t_k, tail + (0.5 * tau if strang else 0.0))
        if tau > 0:
            self.diffuse(tau)
            self.react(t, 0.5 * tau if strang else tau)
        result = self.output_fields(t), self.masses()
        self._restore(saved)
        return result
