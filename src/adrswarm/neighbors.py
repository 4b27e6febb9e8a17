r"""Cell lists: the neighbour search shared by the micro and macro models.

Points are sorted into cubic cells of edge ``cell_size`` covering ``[lower, lower + shape *
cell_size)``; points outside are clamped into the edge cells (so a query never misses them, it
only tests more candidates). A query for neighbours within ``r <= cell_size`` of ``q`` visits the
3^d cells around ``q``'s cell and tests the points listed there.

Kernel contract: ``build_cell_list`` returns ``(starts int64[n_cells + 1], order int64[n])``; the
points of flat cell ``c`` are ``order[starts[c]:starts[c + 1]]`` in increasing index order, so
every loop over candidates is deterministic.
"""

from __future__ import annotations

import numpy as np

from adrswarm._jit import jit

__all__ = ["BUFFER_OVERFLOW", "CellList", "build_cell_list", "cell_coords", "flat_cell", "query_radius"]

#: What a kernel returns instead of a count when its fixed output buffer is too small: the
#: caller grows the buffer and calls again (kernels never raise).
BUFFER_OVERFLOW = -1


@jit
def cell_coords(q, lower, cell_size, shape, out):
    """Integer cell coordinates of point q [d] into out [d], clamped to the grid."""
    for a in range(q.shape[0]):
        c = int(np.floor((q[a] - lower[a]) / cell_size))
        if c < 0:
            c = 0
        elif c >= shape[a]:
            c = shape[a] - 1
        out[a] = c


@jit
def flat_cell(ijk, shape):
    """Flat index of integer cell coordinates ijk [d] (x fastest)."""
    flat = 0
    stride = 1
    for a in range(ijk.shape[0]):
        flat += ijk[a] * stride
        stride *= shape[a]
    return flat


@jit
def build_cell_list(points, lower, cell_size, shape):
    """Counting sort of points [n, d] into cells; see the module docstring for the contract."""
    n, d = points.shape
    n_cells = 1
    for a in range(d):
        n_cells *= shape[a]
    cell = np.empty(n, dtype=np.int64)
    ijk = np.empty(d, dtype=np.int64)
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n):
        cell_coords(points[i], lower, cell_size, shape, ijk)
        c = flat_cell(ijk, shape)
        cell[i] = c
        counts[c + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return starts, order


@jit
def query_radius(points, starts, order, lower, cell_size, shape, q, r, out):
    """Write into out the indices of points within r (<= cell_size) of q; return how many.

    Returns BUFFER_OVERFLOW if out is too small (a fixed buffer with a flag, not an exception).
    """
    d = q.shape[0]
    base = np.empty(d, dtype=np.int64)
    ijk = np.empty(d, dtype=np.int64)
    cell_coords(q, lower, cell_size, shape, base)
    n_found = 0
    r2 = r * r
    n_nb = 3**d
    for m in range(n_nb):
        code = m
        ok = True
        for a in range(d):
            ijk[a] = base[a] + code % 3 - 1
            code //= 3
            if ijk[a] < 0 or ijk[a] >= shape[a]:
                ok = False
        if not ok:
            continue
        c = flat_cell(ijk, shape)
        for p in range(starts[c], starts[c + 1]):
            j = order[p]
            dist2 = 0.0
            for a in range(d):
                diff = points[j, a] - q[a]
                dist2 += diff * diff
            if dist2 < r2:
                if n_found >= out.shape[0]:
                    return BUFFER_OVERFLOW
                out[n_found] = j
                n_found += 1
    return n_found


class CellList:
    """A cell list over fixed points [n, d] with cells of edge ``cell_size`` [length].

    Attributes (arrays for kernels): ``lower`` float64 [d], ``shape`` int64 [d],
    ``starts`` int64 [n_cells + 1], ``order`` int64 [n].
    """

    def __init__(self, points: np.ndarray, cell_size: float, lower=None, upper=None):
        points = np.ascontiguousarray(np.atleast_2d(points), dtype=np.float64)
        if cell_size <= 0:
            raise ValueError(f"cell_size must be > 0, got {cell_size}")
        lo = points.min(axis=0) if lower is None else np.asarray(lower, dtype=np.float64)
        hi = points.max(axis=0) if upper is None else np.asarray(upper, dtype=np.float64)
        if len(points) == 0:
            lo = np.zeros(points.shape[1]) if lower is None else lo
            hi = lo + cell_size if upper is None else hi
        self.points = points
        self.cell_size = float(cell_size)
        self.lower = np.ascontiguousarray(lo, dtype=np.float64)
        self.shape = np.maximum(1, np.ceil((hi - lo) / cell_size).astype(np.int64) + 1)
        self.starts, self.order = build_cell_list(points, self.lower, self.cell_size, self.shape)

    def neighbours(self, q, r: float) -> np.ndarray:
        """Sorted indices of points within distance r (<= cell_size) of q [d]."""
        if r > self.cell_size:
            raise ValueError(f"r ({r}) must be <= cell_size ({self.cell_size})")
        out = np.empty(len(self.points), dtype=np.int64)
        q = np.ascontiguousarray(q, dtype=np.float64)
        n = query_radius(self.points, self.starts, self.order, self.lower, self.cell_size, self.shape, q, float(r), out)
        return np.sort(out[:n])
