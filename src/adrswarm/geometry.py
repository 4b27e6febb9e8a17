r"""Boxes, regions and grids: the plain-array geometry shared by every model.

Conventions: a point is a row of ``d`` coordinates ``(x, y, z)``; grid arrays are indexed in
reverse axis order, ``[iz, iy, ix]``, so that a 2-D field has shape ``[ny, nx]`` and prints with
``y`` down the rows, as xarray and matplotlib expect. A point belongs to a rectangle when
``lower <= q < upper`` on every axis (half-open, so adjacent regions never share a point) and to a
disc (interval, ball) when ``|q - center| < radius``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AXES", "Grid", "in_rectangle", "in_disc"]

AXES = ("x", "y", "z")


def in_rectangle(points: np.ndarray, lower, upper) -> np.ndarray:
    """Boolean mask [n] of points [n, d] inside the half-open box ``[lower, upper)``."""
    points = np.atleast_2d(points)
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    return np.all((points >= lower) & (points < upper), axis=1)


def in_disc(points: np.ndarray, center, radius: float) -> np.ndarray:
    """Boolean mask [n] of points [n, d] strictly inside the ball of ``radius`` about ``center``."""
    points = np.atleast_2d(points)
    return np.sum((points - np.asarray(center)) ** 2, axis=1) < radius**2


@dataclass(frozen=True)
class Grid:
    """A regular grid of cells over the box ``[lower, upper]``.

    lower, upper : [d] corners [length]; cells : [d] number of cells per axis (x, y, z order).
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    cells: tuple[int, ...]

    @property
    def dim(self) -> int:
        return len(self.cells)

    @property
    def spacing(self) -> np.ndarray:
        """Cell edge lengths [d] [length]."""
        return (np.asarray(self.upper) - np.asarray(self.lower)) / np.asarray(self.cells)

    @property
    def cell_volume(self) -> float:
        """V_c [length^d]."""
        return float(np.prod(self.spacing))

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.cells))

    @property
    def shape(self) -> tuple[int, ...]:
        """Array shape of a field, reverse axis order: ``(nz, ny, nx)``."""
        return tuple(reversed(self.cells))

    @property
    def dims(self) -> tuple[str, ...]:
        """Dimension names of a field, matching :attr:`shape`: ``("y", "x")`` in 2-D."""
        return tuple(reversed(AXES[: self.dim]))

    def axis_centers(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along ``axis`` (0 = x), shape [cells[axis]]."""
        h = self.spacing[axis]
        return self.lower[axis] + h * (np.arange(self.cells[axis]) + 0.5)

    def centers(self) -> np.ndarray:
        """All cell centres, shape [n_cells, d], in the C order of :attr:`shape`."""
        mesh = np.meshgrid(*[self.axis_centers(a) for a in reversed(range(self.dim))], indexing="ij")
        return np.stack([m.ravel() for m in reversed(mesh)], axis=1)

    def cell_index(self, points: np.ndarray) -> np.ndarray:
        """Flat cell index [n] of points [n, d]; -1 for points outside the grid."""
        points = np.atleast_2d(points)
        ij = np.floor((points - np.asarray(self.lower)) / self.spacing).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < np.asarray(self.cells)), axis=1)
        flat = np.zeros(len(points), dtype=np.int64)
        stride = 1
        for a in range(self.dim):
            flat += ij[:, a] * stride
            stride *= self.cells[a]
        return np.where(inside, flat, -1)
