"""The finite-volume grids: padding to three axes, the refined initial fields, block means."""

from __future__ import annotations

import numpy as np

from adrswarm.macro.fv import compiled as _k

__all__ = ["pad3", "refined_initial", "block_mean"]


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
