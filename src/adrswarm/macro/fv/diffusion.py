r"""Exact diffusion on a grid: ``exp(D dt L_h)``, the 3-point Laplacian's semi-discrete heat flow.

Unconditionally stable, positive and mass conserving, applied axis by axis; shared by the
co-moving scheme and the flux scheme's split diffusion (docs/model.md section 8).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ive

from adrswarm.macro.fv import compiled as _k
from adrswarm.numerics import OPEN

__all__ = ["heat_stencil", "ExactDiffusion"]


def heat_stencil(r: float, tol: float = 1e-9) -> np.ndarray:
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
    weights = np.concatenate([half[:0:-1], half])
    return weights / weights.sum()


class ExactDiffusion:
    """``exp(dt D_s L)`` of the 3-point Laplacian, axis by axis (:func:`heat_stencil`), on fields
    [ns, nz, ny, nx] of grid ``n`` = (nx, ny, nz) cells of size ``h`` [length, (x, y, z)], one
    boundary ``mode`` per axis (:class:`adrswarm.numerics.Boundary` codes; at an OPEN end what
    spreads past it is lost); ``D`` [length^2/time] per field species. Stencil tables are cached per dt."""

    def __init__(self, D, h, dim: int, mode, n):
        self.D, self.h, self.dim = np.asarray(D, dtype=np.float64), h, dim
        self.mode, self.n = mode, np.asarray(n, dtype=np.int64)
        self._stencils: dict[float, list] = {}
        self.slab = np.zeros((max(self.n[1], self.n[2]), self.n[0]))

    def stencils(self, dt: float) -> list:
        """Per axis: ``(table [ns, 2 T + 1], taps int64 [ns], T)``, stencils centred at T."""
        if dt not in self._stencils:
            per_axis = []
            for a in range(3):
                stencils = [heat_stencil(D * dt / self.h[a] ** 2) if a < self.dim else np.ones(1) for D in self.D]
                t_max = max((len(k) - 1) // 2 for k in stencils) if stencils else 0
                table = np.zeros((len(stencils), 2 * t_max + 1))
                taps = np.zeros(len(stencils), dtype=np.int64)
                for s, weights in enumerate(stencils):
                    t = (len(weights) - 1) // 2
                    table[s, t_max - t : t_max + t + 1] = weights
                    taps[s] = t
                per_axis.append((table, taps, t_max))
            self._stencils[dt] = per_axis
        return self._stencils[dt]

    def apply(self, field: np.ndarray, lo: np.ndarray, hi: np.ndarray, dt: float) -> float:
        """Diffuse ``field`` for dt, in place, where box ``lo..hi`` (int64 [3], (x, y, z); grown
        in place to what the fields spread into) holds the nonzero values; returns the summed
        concentration lost through open ends."""
        lost = 0.0
        for a, (table, taps, t_max) in enumerate(self.stencils(dt)):
            if a >= self.dim or t_max == 0:
                continue
            if a == 0:
                lost += _k.diffuse_x(field, lo, hi, table, taps, self.mode[a])
            elif a == 1:  # whole rows of x at a time: unit stride
                lost += _k.diffuse_y(field, lo, hi, table, taps, self.mode[a], self.slab)
            else:  # z as the y of the view (x, z, y): rows of x again
                view = field.transpose(0, 2, 1, 3)
                lost += _k.diffuse_y(view, lo[[0, 2, 1]], hi[[0, 2, 1]], table, taps, self.mode[a], self.slab)
            if self.mode[a] == OPEN:
                lo[a], hi[a] = max(0, lo[a] - t_max), min(self.n[a], hi[a] + t_max)
            else:
                lo[a], hi[a] = 0, self.n[a]
        return lost
