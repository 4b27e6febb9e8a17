"""The finite-volume grids: padding to three axes, the refined initial fields, block means."""

from __future__ import annotations

import numpy as np

from adrswarm.geometry import Grid
from adrswarm.macro.fv import compiled as _k

__all__ = ["pad3", "refined_initial", "block_mean", "obstacle_cells"]


def pad3(values, fill) -> np.ndarray:
    """``values`` (one per axis) padded with ``fill`` to three entries, (x, y, z)."""
    out = [fill] * 3
    out[: len(values)] = list(values)
    return np.array(out)


def refined_initial(scenario, refine: int) -> np.ndarray:
    """The output-grid initial concentrations copied onto the fine grid, [ns, NZ, NY, NX].

    The scenario defines initial conditions cell by cell on its output grid (docs/model.md 5.4), so the
    refined field holds exactly the scenario's initial mass.
    """
    x0 = scenario.initial_concentration()
    d = scenario.dim
    for ax in range(1, d + 1):
        x0 = np.repeat(x0, refine, axis=ax)
    return x0.reshape((x0.shape[0],) + (1,) * (3 - d) + x0.shape[1:])


def obstacle_cells(scenario, refine: int, x: np.ndarray) -> np.ndarray:
    """The fine cells' obstacle kinds int8 [NZ, NY, NX] (0 free, else REFLECT or ABSORB of
    :mod:`adrswarm.environment`, by the fine cell's centre), with the initial fields x [ns, NZ,
    NY, NX] moved, in place, off blocked fine cells onto the free fine cells of the same output
    cell (so each output cell keeps the mass the scenario gives it, as the micro model places its
    robots in the cell's free part)."""
    d = scenario.dim
    grid = scenario.grid
    fine = Grid(grid.lower, grid.upper, tuple(c * refine for c in grid.cells))
    kinds = scenario.environment.blocked_kind(fine.centers()).reshape(x.shape[1:])
    free = (kinds == 0).astype(np.float64)
    share = block_mean(free[None], refine, d)  # free fraction of each output cell [1, nz, ny, nx]
    scale = np.where(share > 0, 1.0 / np.where(share > 0, share, 1.0), 0.0)
    for ax in range(1, d + 1):
        scale = np.repeat(scale, refine, axis=4 - ax)
    x *= scale * free[None]
    return np.ascontiguousarray(kinds)


def block_mean(field: np.ndarray, refine: int, dim: int, box=None, out=None) -> np.ndarray:
    """The means of the fine cells [ns, NZ, NY, NX] over each output cell, [ns, nz, ny, nx]
    (``refine`` fine cells per output cell on each of the first ``dim`` axes).

    box : ``(lo, hi)`` int64 [3] (x, y, z) output cells: only those are recomputed, into
    ``out`` (the means of the rest kept). The one block mean of the finite-volume method, by
    :func:`adrswarm.macro.fv.compiled.deposit_box` (a sum of ``v / refine^dim`` in cell order).
    """
    per_axis = np.where(np.arange(3) < dim, refine, 1)
    nfix = np.array([field.shape[3], field.shape[2], field.shape[1]], dtype=np.int64)
    if out is None:
        out = np.zeros((field.shape[0],) + tuple(int(n) for n in (nfix // per_axis)[::-1]))
    if box is None:
        lo, hi = np.zeros(3, dtype=np.int64), nfix // per_axis
    else:
        lo, hi = (np.asarray(b, dtype=np.int64) for b in box)
        out[:, lo[2] : hi[2], lo[1] : hi[1], lo[0] : hi[0]] = 0.0
    origin = np.zeros(3, dtype=np.int64)
    _k.deposit_box(field, lo * per_axis, hi * per_axis, origin, 1.0, nfix, origin, int(refine), out)
    return out
