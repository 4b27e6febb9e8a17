r"""Particle sets: lattices, neighbour lists, number density and the Laplacian (docs/model.md 4).

One set per distinct velocity field carries the concentrations of every species that follows
that field; the set of the stationary species never moves. A set whose field does not depend on
position (a *rigid* set, e.g. the paper's uniform flight) translates as a block, so its
neighbour list, number densities and Laplacian coefficients are computed once; a set in a
non-uniform field is re-meshed (cell list, neighbours, densities) at every stage.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from adrswarm.expression import padded_programs
from adrswarm.macro.sph import compiled as K
from adrswarm.macro.sph.smoothing import CubicSpline
from adrswarm.motion import VelocityField
from adrswarm.neighbors import CellList

__all__ = ["lattice", "lattice_shape", "ParticleSet", "Geometry"]

_SPATIAL = {"x", "y", "z"}


def lattice_shape(lower, upper, dr: float) -> np.ndarray:
    """Points per axis of :func:`lattice`, int64 [d]."""
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    return np.floor((upper - lower) / dr + 1e-9).astype(np.int64) + 1


def lattice(lower, upper, dr: float) -> np.ndarray:
    """Points ``lower + dr * i`` covering the box ``[lower, upper]`` (both ends included, to a
    relative tolerance of 1e-9), shape [n, d], x fastest."""
    lower = np.asarray(lower, dtype=np.float64)
    counts = lattice_shape(lower, upper, dr)
    axes = [lower[a] + dr * np.arange(counts[a]) for a in range(len(lower))]
    mesh = np.meshgrid(*reversed(axes), indexing="ij")
    return np.stack([m.ravel() for m in reversed(mesh)], axis=1)


def periodic_images(points: np.ndarray, lower, length, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The points followed by their copies shifted by one period along each periodic axis
    (``length > 0``) that fall within ``reach`` of the box; corners come from applying the axes
    in turn. Returns ``(images [N, d], owner [N])`` with ``owner[:n] = arange(n)``."""
    pts = np.asarray(points, dtype=np.float64)
    owner = np.arange(len(pts))
    lower = np.asarray(lower, dtype=np.float64)
    length = np.asarray(length, dtype=np.float64)
    for a in np.flatnonzero(length > 0):
        lo, L = lower[a], length[a]
        up = pts[:, a] < lo + reach
        down = pts[:, a] >= lo + L - reach
        add = [pts, pts[up] + L * np.eye(len(lower))[a], pts[down] - L * np.eye(len(lower))[a]]
        owner = np.concatenate([owner, owner[up], owner[down]])
        pts = np.concatenate(add)
    return np.ascontiguousarray(pts), owner


@dataclass
class Geometry:
    """Neighbour structure of a set at given positions.

    cells : CellList over ``points`` [n, d]; ptr [n+1], idx [nnz], dist [nnz] : CSR neighbours
    (self included); n [n] : number density [1/length^d]; coef [nnz] : Laplacian coefficients
    c_ij [1/length^2]; row_max : max_i sum_j c_ij [1/length^2].
    """

    points: np.ndarray
    cells: CellList
    ptr: np.ndarray
    idx: np.ndarray
    dist: np.ndarray
    n: np.ndarray
    coef: np.ndarray
    row_max: float
    pi: np.ndarray
    pj: np.ndarray
    pc: np.ndarray
    owner: np.ndarray | None = None
    _wide: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, points: np.ndarray, kernel: CubicSpline, period=None) -> Geometry:
        """Neighbours, densities and Laplacian coefficients of ``points`` [n, d].

        period : ``(lower [d], length [d])`` of a periodic box (length 0 on open axes), or None.
        Points must then lie in ``[lower, lower + length)`` on the periodic axes; ``cells`` is
        built over the points and their periodic images within the support of the box, and
        ``owner`` [n_images] maps those back to particle indices.
        """
        points = np.ascontiguousarray(points, dtype=np.float64)
        images, owner = points, None
        if period is not None:
            images, owner = periodic_images(points, period[0], period[1], kernel.radius)
        cells = CellList(images, kernel.radius)
        ptr, idx, dist = K.neighbour_csr(
            points, images, cells.starts, cells.order, cells.lower, cells.cell_size, cells.shape, kernel.radius
        )
        if owner is not None:
            idx = np.ascontiguousarray(owner[idx])
        n = np.empty(len(points))
        K.number_density(ptr, dist, kernel.hk, kernel.alpha, n)
        coef = np.empty(len(idx))
        row_max = K.laplacian_coefficients(ptr, idx, dist, n, kernel.hk, kernel.alpha, coef)
        pi, pj, pc = K.half_pairs(ptr, idx, coef)
        return cls(images, cells, ptr, idx, dist, n, coef, float(row_max), pi, pj, pc, owner)

    def wide_cells(self, cell_size: float) -> CellList:
        """A cell list over the same points with larger cells (for searches with a skin)."""
        if cell_size not in self._wide:
            self._wide[cell_size] = CellList(self.points, cell_size)
        return self._wide[cell_size]

    def laplacian(self, x: np.ndarray, D: np.ndarray | None = None) -> np.ndarray:
        """``D lap x`` at every particle (eq. (17)); x [n, m], D [m] (default 1) -> [n, m]."""
        x = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(len(self.n), -1))
        D = np.ones(x.shape[1]) if D is None else np.asarray(D, dtype=np.float64)
        out = np.zeros_like(x)
        self.add_laplacian(x, D, out)
        return out

    def add_laplacian(self, x: np.ndarray, D: np.ndarray, out: np.ndarray) -> None:
        """out += D lap x (x, out [n, m], D [m])."""
        K.add_laplacian(self.pi, self.pj, self.pc, x, D, out)


@dataclass
class ParticleSet:
    """The particles of one velocity field and the species they carry.

    name : motion name, or "stationary"; species : global species indices [m];
    points : initial positions [n, d] [length]; values : initial concentrations [n, m];
    D : diffusion coefficient per species of the set [m] [length^2/time];
    velocity : the field (None for the stationary set); region : (lower, upper) of the lattice
    it was built on, if any; grid : ``(origin [d], shape int64 [d], dr)`` when ``points`` is
    exactly ``lattice(origin, ..., dr)`` (enables the lattice fast paths), else None.
    """

    name: str
    species: np.ndarray
    points: np.ndarray
    values: np.ndarray
    D: np.ndarray
    velocity: VelocityField | None = None
    region: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    grid: tuple[np.ndarray, np.ndarray, float] | None = None
    _compiled: object = field(default=None, repr=False)

    def __post_init__(self):
        self.species = np.asarray(self.species, dtype=np.int64)
        self.points = np.ascontiguousarray(self.points, dtype=np.float64)
        self.values = np.ascontiguousarray(self.values, dtype=np.float64).reshape(len(self.points), len(self.species))
        self.D = np.asarray(self.D, dtype=np.float64)
        v = self.velocity
        self._moving = v is not None and not all(c.is_constant and c.constant == 0.0 for c in v.components)
        self._rigid = not self._moving or all(not (c.variables() & _SPATIAL) for c in v.components)
        self._divergent = self._moving and not v.is_divergence_free

    @classmethod
    def on_lattice(cls, name, species, lower, upper, dr, values_of, D, velocity=None) -> ParticleSet:
        """A set on ``lattice(lower, upper, dr)``; ``values_of(points)`` gives its values [n, m]."""
        pts = lattice(lower, upper, dr)
        grid = (np.asarray(lower, dtype=np.float64), lattice_shape(lower, upper, dr), float(dr))
        region = (tuple(map(float, lower)), tuple(map(float, upper)))
        return cls(name, species, pts, values_of(pts), D, velocity, region, grid)

    @property
    def n(self) -> int:
        return len(self.points)

    @property
    def m(self) -> int:
        return len(self.species)

    @property
    def moving(self) -> bool:
        """False for the stationary set (no field, or v = 0)."""
        return self._moving

    @property
    def rigid(self) -> bool:
        """True when v does not depend on position: the set translates as a block."""
        return self._rigid

    @property
    def divergent(self) -> bool:
        """True when div v is not identically 0 (the ``- x div v`` term is then added)."""
        return self._divergent

    def programs(self):
        """Compiled velocity and divergence programs for kernels (cached)."""
        if self._compiled is None:
            cf = self.velocity.compile()
            div = padded_programs([self.velocity.divergence_expression()])[:4]
            self._compiled = ((cf.ops, cf.args, cf.consts, cf.lengths), div)
        return self._compiled
