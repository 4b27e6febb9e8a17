r"""Boxes, regions and grids: the plain-array geometry shared by every model.

Conventions: a point is a row of ``d`` coordinates ``(x, y, z)``; grid arrays are indexed in
reverse axis order, ``[iz, iy, ix]``, so that a 2-D field has shape ``[ny, nx]`` and prints with
``y`` down the rows, as xarray and matplotlib expect. A point belongs to a rectangle when
``lower <= q < upper`` on every axis (half-open, so adjacent regions never share a point) and to a
disc (interval, ball) when ``|q - center| < radius``.
"""

from __future__ import annotations

import math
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

    # ---- counting cells without building their centres (validation must not allocate a field)
    def axis_centre(self, axis: int, index) -> np.ndarray:
        """Centre coordinate of cell ``index`` along ``axis``: the same floats as :meth:`axis_centers`."""
        return self.lower[axis] + self.spacing[axis] * (np.asarray(index, dtype=np.float64) + 0.5)

    def first_centre_at_least(self, axis: int, value: float) -> int:
        """The smallest index ``i`` along ``axis`` whose centre is ``>= value`` (``cells[axis]`` if none)."""
        n = self.cells[axis]
        with np.errstate(all="ignore"):
            guess = (value - self.lower[axis]) / self.spacing[axis] - 0.5
        i = int(min(max(math.ceil(guess), 0), n)) if math.isfinite(guess) else (0 if guess < 0 else n)
        while i > 0 and self.axis_centre(axis, i - 1) >= value:
            i -= 1
        while i < n and self.axis_centre(axis, i) < value:
            i += 1
        return i

    def axis_range(self, axis: int, lower: float, upper: float) -> tuple[int, int]:
        """Indices ``[start, stop)`` of the cells along ``axis`` with ``lower <= centre < upper``."""
        start = self.first_centre_at_least(axis, lower)
        return start, max(start, self.first_centre_at_least(axis, upper))

    def count_in_rectangle(self, lower, upper) -> int:
        """Cells whose centre lies in the half-open box ``[lower, upper)``, as ``in_rectangle`` counts them."""
        count = 1
        for a in range(self.dim):
            start, stop = self.axis_range(a, float(lower[a]), float(upper[a]))
            count *= stop - start
        return count

    def count_in_disc(self, center, radius: float, chunk: int = 1 << 18) -> int:
        """Cells whose centre lies in the open ball ``|q - center| < radius``, as ``in_disc``
        counts them, in memory of order ``chunk``: along the axis with the most cells in the
        ball's box (the run axis) the cells of one row are one contiguous run (the squared distance
        falls, then rises), found by bisection per row, so the rows are as few as they can be."""
        center = [float(c) for c in center]
        r2 = float(radius) ** 2
        boxes = []
        for a in range(self.dim):
            start, stop = self.axis_range(a, center[a] - radius, center[a] + radius)
            boxes.append((max(start - 1, 0), min(stop + 1, self.cells[a])))
        if any(stop <= start for start, stop in boxes):
            return 0
        run = max(range(self.dim), key=lambda a: boxes[a][1] - boxes[a][0])
        others = [a for a in range(self.dim) if a != run]
        slow = [np.arange(*boxes[a]) for a in others]
        n_rows = int(np.prod([len(s) for s in slow])) if slow else 1
        x0, x1 = boxes[run]
        total = 0
        for begin in range(0, n_rows, chunk):
            rows = np.arange(begin, min(begin + chunk, n_rows))
            parts = np.unravel_index(rows, [len(s) for s in slow]) if slow else ()
            offsets = {a: self.axis_centre(a, s[p]) - center[a] for a, s, p in zip(others, slow, parts)}

            def inside(i, offsets=offsets):
                # the same float operations, in the same order (axis 0 first), as in_disc's row sum
                terms = [
                    ((self.axis_centre(run, i) - center[run]) if a == run else offsets[a]) ** 2 for a in range(self.dim)
                ]
                acc = terms[0]
                for term in terms[1:]:
                    acc = acc + term
                return acc < r2

            nearest = np.clip(self.first_centre_at_least(run, center[run]), x0, x1 - 1)
            best = np.full(len(rows), nearest, dtype=np.int64)
            for cand in (nearest - 1, nearest + 1):
                if x0 <= cand < x1:
                    better = inside(np.full(len(rows), cand)) & ~inside(best)
                    best[better] = cand
            hit = inside(best)
            left = _bisect(inside, np.full(len(rows), x0), best, hit, first_true=True)
            right = _bisect(inside, best, np.full(len(rows), x1), hit, first_true=False)
            total += int(np.sum(np.where(hit, right - left, 0)))
        return total

    def centres_in_box(self, box, chunk: int = 1 << 18):
        """The centres of the cells ``box`` = ``[(start, stop)]`` per axis, in pieces of at most
        ``chunk`` rows of the slow axes: yields float64 arrays [n, d]."""
        ranges = [np.arange(start, stop) for start, stop in box]
        xs = self.axis_centre(0, ranges[0])
        slow = [len(r) for r in ranges[1:]]
        n_rows = int(np.prod(slow)) if slow else 1
        step = max(1, chunk // max(len(xs), 1))
        for begin in range(0, n_rows, step):
            rows = np.arange(begin, min(begin + step, n_rows))
            parts = np.unravel_index(rows, slow) if slow else ()
            cols = [np.repeat(self.axis_centre(a + 1, ranges[a + 1][p]), len(xs)) for a, p in enumerate(parts)]
            yield np.stack([np.tile(xs, len(rows))] + cols, axis=1)


def _bisect(inside, lo: np.ndarray, hi: np.ndarray, active: np.ndarray, *, first_true: bool) -> np.ndarray:
    """Per row, the boundary of a run: with ``first_true`` the first index in ``[lo, hi]`` where
    ``inside`` holds (it holds at ``hi``); else the first index in ``(lo, hi]`` where it fails
    (it holds at ``lo``; ``hi`` is one past the range). Rows not ``active`` are left as they are."""
    lo, hi = lo.copy(), hi.copy()
    if not first_true:
        lo = lo + 1
    while True:
        busy = active & (lo < hi)
        if not busy.any():
            return hi if first_true else lo
        mid = (lo + hi) // 2
        ok = inside(np.where(busy, mid, lo))
        move_hi = busy & (ok if first_true else ~ok)
        move_lo = busy & ~move_hi
        hi = np.where(move_hi, mid, hi)
        lo = np.where(move_lo, mid + 1, lo)
