r"""Eulerian finite-volume solver of eq. (7): the second macro backend (``method="fv"``).

    dx_s/dt + div(v_s x_s) = D_s lap(x_s) + R_s(K, x)                                  (7)

Two schemes, chosen by ``FiniteVolumeOptions.advection``:

**Co-moving** (every mobile species shares one uniform, constant velocity ``v``). Stationary
species live on a fixed grid of cell size ``h`` over the domain; mobile species on a grid of the
same cell size that moves with ``v``, so advection is exact: after time ``t`` the robot grid sits
``v t / h`` cells further on, a whole number plus a fraction ``f``. Uniform diffusion on the
moving grid is the exact semi-discrete heat kernel ``exp(D dt L_h)`` (``L_h`` the 3-point
Laplacian per axis; entries ``e^{-2r} I_n(2r)``, ``r = D dt / h^2``), unconditionally stable,
positive and mass conserving, applied axis by axis. Reactions couple the two grids through their
overlaps: a robot cell covers fixed cells with volume fractions ``1 - f`` and ``f`` per axis, and
each overlap reacts with its own pair of cell values, so reaction terms are exact integrals of the
piecewise-constant fields and every conservation law of the stoichiometry holds to rounding.
Transport (shift + diffusion) and reactions are split (Strang by default); reactions are
integrated by Heun (RK2) or classical RK4. An output time between two steps gets one partial
step taken on a copy of the state. Open axes are free space: the robot grid reaches ``margin``
standard deviations of the total spread beyond the initial robots (and as far as the discrete
kernel's tail), robots may leave the domain (they keep their mass, and there are no stationary
species out there). Reflecting walls are allowed across axes the flow does not move along.

**Flux** (any velocity field, and networks in which stationary species create mobile ones).
Every species on the fixed grid; conservative MUSCL upwind fluxes
``v.n x`` at cell faces (so the ``- x div v`` part of ``div(v x)`` is carried exactly), central
diffusive fluxes, local reactions, all integrated together by Heun or RK4 under a Courant limit.

Mass: the ``mass`` variable is the total of each species in the model; the concentration on the
output grid covers the domain only, so robots that left an open domain count in ``mass`` but not
in ``concentration``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.special import ive

from adrswarm.macro import finite_volume_kernels as _k
from adrswarm.result import make_result

__all__ = ["run", "plan", "heat_kernel"]

_MODES = {"open": 0, "periodic": 1, "reflecting": 2}
_RK = {
    "rk2": (np.array([0.0, 1.0]), np.array([0.5, 0.5])),
    "rk4": (np.array([0.0, 0.5, 0.5, 1.0]), np.array([1.0, 2.0, 2.0, 1.0]) / 6.0),
}
_SNAP = 1e-9  # fractions of a cell closer than this to a face are put on it (a 1e-9 h shift)


def heat_kernel(r: float, tol: float = 1e-9) -> np.ndarray:
    r"""Entries ``e^{-2r} I_n(2r)``, n = -T..T, of ``exp(r L)`` for the 3-point Laplacian L.

    r : D dt / h^2 [-]; T is the first n whose entry is below ``tol`` times the centre (that entry
    is kept: the dropped tail's share of the variance 2 r is then below ~1e-7 for any r).
    Returns float64 [2T + 1], renormalised to sum to 1 exactly.
    """
    if r <= 0:
        return np.ones(1)
    values = [float(ive(0, 2.0 * r))]
    while values[-1] >= tol * values[0]:
        values.append(float(ive(len(values), 2.0 * r)))
    half = np.array(values)
    kern = np.concatenate([half[:0:-1], half])
    return kern / kern.sum()


class ExactDiffusion:
    """``exp(dt D_s L)`` of the 3-point Laplacian, axis by axis (:func:`heat_kernel`), on fields
    [ns, nz, ny, nx] of grid ``n`` = (nx, ny, nz) cells of size ``h`` [length, (x, y, z)], one
    boundary ``mode`` per axis (0 open: what spreads past the ends is lost, 1 periodic,
    2 reflecting); ``D`` [length^2/time] per field species. Kernel tables are cached per dt."""

    def __init__(self, D, h, dim: int, mode, n):
        self.D, self.h, self.dim = np.asarray(D, dtype=np.float64), h, dim
        self.mode, self.n = mode, np.asarray(n, dtype=np.int64)
        self._kernels: dict[float, list] = {}
        self.slab = np.zeros((max(self.n[1], self.n[2]), self.n[0]))

    def kernels(self, dt: float) -> list:
        """Per axis: ``(table [ns, 2 T + 1], taps int64 [ns], T)``, kernels centred at T."""
        if dt not in self._kernels:
            per_axis = []
            for a in range(3):
                kerns = [heat_kernel(D * dt / self.h[a] ** 2) if a < self.dim else np.ones(1) for D in self.D]
                t_max = max((len(k) - 1) // 2 for k in kerns) if kerns else 0
                table = np.zeros((len(kerns), 2 * t_max + 1))
                taps = np.zeros(len(kerns), dtype=np.int64)
                for s, kern in enumerate(kerns):
                    t = (len(kern) - 1) // 2
                    table[s, t_max - t : t_max + t + 1] = kern
                    taps[s] = t
                per_axis.append((table, taps, t_max))
            self._kernels[dt] = per_axis
        return self._kernels[dt]

    def apply(self, field: np.ndarray, lo: np.ndarray, hi: np.ndarray, dt: float) -> float:
        """Diffuse ``field`` for dt, in place, where box ``lo..hi`` (int64 [3], (x, y, z); grown
        in place to what the fields spread into) holds the nonzero values; returns the summed
        concentration lost through open ends."""
        lost = 0.0
        for a, (table, taps, t_max) in enumerate(self.kernels(dt)):
            if a >= self.dim or t_max == 0:
                continue
            if a == 0:
                lost += _k.diffuse_x(field, lo, hi, table, taps, self.mode[a])
            elif a == 1:  # whole rows of x at a time: unit stride
                lost += _k.diffuse_y(field, lo, hi, table, taps, self.mode[a], self.slab)
            else:  # z as the y of the view (x, z, y): rows of x again
                view = field.transpose(0, 2, 1, 3)
                lost += _k.diffuse_y(view, lo[[0, 2, 1]], hi[[0, 2, 1]], table, taps, self.mode[a], self.slab)
            if self.mode[a] == 0:
                lo[a], hi[a] = max(0, lo[a] - t_max), min(self.n[a], hi[a] + t_max)
            else:
                lo[a], hi[a] = 0, self.n[a]
        return lost


@dataclass(frozen=True)
class _Network:
    """The reaction network split for the kernels (species indices are global)."""

    k: np.ndarray
    reactants: np.ndarray
    mob_rx: np.ndarray  # reactions with a mobile reactant (react on pieces)
    stat_rx: np.ndarray  # reactions of stationary species only (react on fixed cells)
    ptr: np.ndarray  # nonzero stoichiometry entries of reaction r: ptr[r]:ptr[r+1]
    ent_s: np.ndarray
    ent_v: np.ndarray
    is_mob: np.ndarray
    local: np.ndarray  # index of a species inside its grid's array
    any_mobile_only: bool

    def kernel_args(self, rx: np.ndarray) -> tuple:
        """The ``net`` argument of the reaction kernels for the reactions ``rx``."""
        return (
            self.k,
            self.reactants,
            rx,
            self.ptr,
            self.ent_s,
            self.ent_v,
            self.is_mob,
            self.local,
            self.any_mobile_only,
        )

    @property
    def mobile_tuple(self) -> tuple:
        """Kernel argument of :func:`react_cells_rk`: the reactions with a mobile reactant."""
        return self.kernel_args(self.mob_rx)

    @property
    def fixed_tuple(self) -> tuple:
        """Kernel argument of :func:`react_fixed_rk`: the reactions of stationary species alone."""
        return self.kernel_args(self.stat_rx)


def _split_network(network, is_mob: np.ndarray) -> _Network:
    reactants = network.reactants.astype(np.int64)
    has_mob = np.array([any(is_mob[s] for s in row if s >= 0) for row in reactants], dtype=bool)
    mobile_only = np.array([all(is_mob[s] for s in row if s >= 0) for row in reactants], dtype=bool)
    ptr, ent_s, ent_v = [0], [], []
    for r in range(network.n_reactions):
        for s in np.flatnonzero(network.stoich[r]):
            ent_s.append(int(s))
            ent_v.append(float(network.stoich[r, s]))
        ptr.append(len(ent_s))
    local = np.zeros(len(is_mob), dtype=np.int64)
    local[is_mob] = np.arange(int(is_mob.sum()))
    local[~is_mob] = np.arange(int((~is_mob).sum()))
    return _Network(
        k=network.k.astype(np.float64),
        reactants=reactants,
        mob_rx=np.flatnonzero(has_mob).astype(np.int64),
        stat_rx=np.flatnonzero(~has_mob).astype(np.int64),
        ptr=np.array(ptr, dtype=np.int64),
        ent_s=np.array(ent_s, dtype=np.int64),
        ent_v=np.array(ent_v, dtype=np.float64),
        is_mob=is_mob.copy(),
        local=local,
        any_mobile_only=bool(np.any(mobile_only & has_mob)),
    )


def _pad3(values, fill) -> np.ndarray:
    out = [fill] * 3
    out[: len(values)] = list(values)
    return np.array(out)


@dataclass(frozen=True)
class Plan:
    """What the solver will do: scheme, grid and step, decided before any work starts."""

    scheme: str  # "comoving" or "flux"
    reason: str
    cell_size: tuple[float, ...]  # [length] per axis
    dt_max: float  # [time], the step (comoving) or its upper bound (flux)
    velocity: tuple[float, ...] | None  # the shared uniform velocity (comoving)
    split_diffusion: bool = False  # flux scheme: diffusion by exact Strang half steps


def _uniform_velocity(scenario):
    """The one constant velocity shared by every mobile species, or None."""
    vectors = []
    for name in scenario.mobile_species:
        field = scenario.motion_of(name).field
        if not field.is_uniform or field.is_time_dependent:
            return None
        vectors.append(tuple(field.vector))
    if not vectors:
        return (0.0,) * scenario.dim
    return vectors[0] if all(v == vectors[0] for v in vectors) else None


def plan(scenario, options) -> Plan:
    """Choose and check the scheme, cell size and step for ``scenario`` (``options``: MacroOptions).

    Raises ValueError naming the option when the requested configuration cannot be run.
    """
    fv = options.fv
    h = tuple(float(s) / fv.refine for s in scenario.grid.spacing)
    v = _uniform_velocity(scenario)
    bounds = scenario.domain.boundaries()
    comoving_ok, reason = v is not None, "every mobile species shares one uniform, constant velocity"
    if v is None:
        reason = "the mobile species do not share one uniform, constant velocity"
    else:
        for a, (lo, hi) in enumerate(bounds):
            if lo != hi:
                comoving_ok, reason = False, f"axis {a} has different boundary kinds on its two sides"
            elif lo == "reflecting" and v[a] != 0.0:
                comoving_ok, reason = False, f"a reflecting wall lies across the flow on axis {a}"
    net = scenario.network
    for r in range(net.n_reactions):
        reactants = [q for q in net.reactants[r] if q >= 0]
        products = [q for q in net.products[r] if q >= 0]
        if not any(net.mobile[q] for q in reactants) and any(net.mobile[q] for q in products):
            # the robot grid covers only where robots are; such a source may lie anywhere
            comoving_ok = False
            reason = f"reaction {r} makes a mobile species from stationary ones"
    scheme = fv.advection
    if scheme == "auto":
        scheme = "comoving" if comoving_ok else "flux"
    elif scheme == "comoving" and not comoving_ok:
        raise ValueError(f"options.macro.fv.advection = 'comoving' is not possible: {reason}; use 'flux' or 'auto'")
    if scheme == "flux":
        if any(lo != hi for lo, hi in bounds):
            raise ValueError("the flux scheme needs the same boundary kind on both sides of each axis")
        reason = reason if fv.advection == "auto" else "requested"

    courant = fv.courant if fv.courant is not None else (2.0 if scheme == "comoving" else 0.4)
    speeds = _max_speeds(scenario, scheme, v)
    limits = [h[a] / speeds[a] for a in range(scenario.dim) if speeds[a] > 0]
    split = False
    if scheme == "flux":
        if courant > 1.0:
            raise ValueError(f"options.macro.fv.courant must be <= 1 for the flux scheme, got {courant}")
        D = float(np.max(scenario.diffusion(), initial=0.0))
        # Diffusion and advection together: the most negative eigenvalue of the semi-discrete
        # operator is about -(4 D sum 1/h_a^2 + 2 sum |v_a| / h_a) (central diffusion, upwinded
        # advection), and it must lie within the integrator's real stability interval (with a
        # 0.9 safety). Bounding the two terms apart let Heun's steps diverge.
        # With diffusion split off (solved exactly, any step is stable) only advection bounds it.
        diffusive = 4.0 * D * sum(1.0 / ha**2 for ha in h)
        advective = 2.0 * sum(speeds[a] / h[a] for a in range(scenario.dim))
        split = fv.diffusion == "split" or (fv.diffusion == "auto" and diffusive > advective)
        rate = advective + (0.0 if split else diffusive)
        if rate > 0:
            limits.append(0.9 * _STABLE[fv.reaction_integrator] / rate / courant)
    dt_max = courant * min(limits) if limits else scenario.time.dt
    if fv.dt is not None:
        dt_max = min(dt_max, fv.dt) if scheme == "flux" else fv.dt
    _check_reaction_step(scenario, dt_max, fv.reaction_integrator)
    return Plan(scheme, reason, h, float(dt_max), v if scheme == "comoving" else None, split)


def _max_speeds(scenario, scheme, v) -> np.ndarray:
    if scheme == "comoving":
        return np.abs(np.asarray(v, dtype=np.float64))
    lower, upper = np.asarray(scenario.domain.lower), np.asarray(scenario.domain.upper)
    probe = scenario.grid.centers()
    speeds = np.zeros(scenario.dim)
    times = np.linspace(0.0, scenario.time.t_end, 5)
    for name in scenario.mobile_species:
        field = scenario.motion_of(name).field
        for t in times:
            speeds = np.maximum(speeds, np.max(np.abs(field(np.vstack([probe, lower, upper]), t)), axis=0))
    return speeds


_STABLE = {"rk2": 2.0, "rk4": 2.78}  # |z| of the RK stability interval on the negative real axis


def _check_reaction_step(scenario, dt: float, integrator: str) -> None:
    """Refuse steps past the explicit reaction update's stability bound (initial concentrations).

    The loss rate of a species is estimated as ``lambda = sum_r k_r x_other`` over its reactions,
    with ``x_other`` the largest initial concentration of the partner (1 for a unimolecular one);
    Heun is stable for ``lambda dt <= 2``, classical RK4 for ``lambda dt <= 2.78``, and both keep
    a decaying species positive there.
    """
    net = scenario.network
    x0 = scenario.initial_concentration()
    top = x0.reshape(len(x0), -1).max(axis=1)
    lam = np.zeros(net.n_species)
    for r in range(net.n_reactions):
        a, b = net.reactants[r]
        lam[a] += net.k[r] * (top[b] if b >= 0 else 1.0)
        if b >= 0:
            lam[b] += net.k[r] * top[a]
    worst = float(lam.max(initial=0.0)) * dt
    if worst > _STABLE[integrator]:
        raise ValueError(
            f"the finite-volume step {dt:.4g} is too long for the reaction rates (lambda dt = {worst:.3g} > "
            f"{_STABLE[integrator]} for {integrator}); set options.macro.fv.dt or courant smaller"
        )


def block_mean(field: np.ndarray, refine: int, dim: int, shift=(0, 0, 0), weight: float = 1.0, out=None):
    """Average fine cells [ns, NZ, NY, NX] (cell i placed on fine cell ``shift + i``) onto the
    output grid, adding ``weight`` times it to ``out`` [ns, nz, ny, nx] (new zeros if None)."""
    if out is None:
        coarse = [field.shape[3 - a] // (refine if a < dim else 1) for a in range(3)]
        out = np.zeros((field.shape[0], coarse[2], coarse[1], coarse[0]))
    per_axis = np.where(np.arange(3) < dim, refine, 1)
    nfix = np.array([out.shape[3], out.shape[2], out.shape[1]], dtype=np.int64) * per_axis
    _k.deposit(field, np.asarray(shift, dtype=np.int64), weight, nfix, np.zeros(3, dtype=np.int64), refine, out)
    return out


class _Comoving:
    """State and steps of the co-moving scheme (see the module docstring)."""

    def __init__(self, scenario, fv, p: Plan):
        self.dim = d = scenario.dim
        self.refine = fv.refine
        names = scenario.species_names
        self.is_mob = np.array([scenario.motion_of(s) is not None for s in names], dtype=bool)
        self.net = _split_network(scenario.network, self.is_mob)
        self.h = _pad3(p.cell_size, 1.0)
        self.nfix = _pad3([c * fv.refine for c in scenario.grid.cells], 1).astype(np.int64)
        self.v = _pad3(p.velocity, 0.0)
        kinds = [lo for lo, _ in scenario.domain.boundaries()] + ["open"] * (3 - d)
        self.mode = np.array([_MODES[kd] for kd in kinds], dtype=np.int64)
        self.periodic = (self.mode == 1).astype(np.int64)
        self.D = scenario.diffusion()[self.is_mob]
        self.fixed_volume = float(np.prod(self.h[:d]))
        self.rk_c, self.rk_b = _RK[fv.reaction_integrator]
        self.splitting = fv.splitting

        x0 = _refined_initial(scenario, fv.refine)  # [ns, NZ, NY, NX]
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
            if self.mode[a] != 0:
                nrob[a] = self.nfix[a]
                continue
            lo, hi = (support[:, ax].min(), support[:, ax].max() + 1) if len(support) else (0, 1)
            # On coarse cells the discrete kernel's tail is heavier than the Gaussian's: also reach
            # where exp(D t_end L_h), the whole run's diffusion, falls below 1e-16.
            whole_run = heat_kernel(float(self.D.max(initial=0.0)) * scenario.time.t_end / self.h[a] ** 2, 1e-16)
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
        if self.net.k.size == 0 or tau <= 0:
            return
        if self.net.stat_rx.size:
            _k.react_fixed_rk(self.fix, 0.5 * tau, self.rk_c, self.rk_b, self.net.fixed_tuple)
        if self.net.mob_rx.size and np.all(self.box_hi > self.box_lo):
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
                    self.net.mobile_tuple,
                )
        if self.net.stat_rx.size:
            _k.react_fixed_rk(self.fix, 0.5 * tau, self.rk_c, self.rk_b, self.net.fixed_tuple)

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


def _refined_initial(scenario, refine: int) -> np.ndarray:
    """The output-grid initial concentrations copied onto the fine grid, [ns, NZ, NY, NX].

    The scenario defines initial conditions cell by cell on its output grid (model.md 5.4), so the
    refined field holds exactly the scenario's initial mass.
    """
    x0 = scenario.initial_concentration()
    d = scenario.dim
    for ax in range(1, d + 1):
        x0 = np.repeat(x0, refine, axis=ax)
    return x0.reshape((x0.shape[0],) + (1,) * (3 - d) + x0.shape[1:])


def run(scenario, *, seed=None, progress=False, options) -> xr.Dataset:
    """Solve eq. (7) for ``scenario`` by finite volumes; ``options`` is the MacroOptions object.

    Returns a Result (``model="macro"``) whose attrs record the method, the scheme chosen and why,
    the cell size, the steps and the mass that left the computational grids.
    """
    p = plan(scenario, options)
    times = scenario.output_times()
    n_steps = int(math.floor(scenario.time.t_end / p.dt_max + 1e-9))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, desc="macro fv", unit="step")

    def tick():
        if bar is not None:
            bar.update(1)

    start = _time.perf_counter()
    if p.scheme == "comoving":
        solver = _Comoving(scenario, options.fv, p)
    else:
        from adrswarm.macro.finite_volume_flux import FluxSolver

        solver = FluxSolver(scenario, options.fv, p)
    conc, mass = [], []
    for t in times:
        solver.step_to(float(t), tick)
        c, m = solver.output(float(t))
        conc.append(c)
        mass.append(m)
    wall = _time.perf_counter() - start
    if bar is not None:
        bar.close()
    attrs = {
        "macro_method": "fv",
        "fv_scheme": p.scheme,
        "fv_scheme_reason": p.reason,
        "fv_cell_size": list(p.cell_size),
        "fv_dt_max": p.dt_max,
        "fv_steps": int(n_steps),
        "fv_mass_lost_off_grid": float(solver.mass_lost),
        "fv_stationary_mass_created_outside": float(np.sum(solver.stationary_lost) * solver.fixed_volume),
    }
    return make_result(
        scenario,
        "macro",
        times,
        np.asarray(conc),
        np.asarray(mass),
        options=options.model_dump(),
        seed=None,
        wall_time=wall,
        attrs=attrs,
    )
