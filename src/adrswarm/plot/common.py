"""What every figure of a Result shares: labels, units, the slice of a field that is drawn, its
extent on the page, colour limits and the atomic save."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from adrswarm.atomic import atomic_path

__all__ = [
    "label_of",
    "labels_for",
    "as_results",
    "species_index",
    "field_at",
    "z_index",
    "extent_of",
    "same_grid",
    "symmetric_limit",
    "upper_limit",
    "units",
    "save_figure",
    "DIVERGING",
]

#: Colour map of A - B panels (drawn with limits symmetric about 0, so white is "no difference").
DIVERGING = "RdBu_r"


def label_of(ds: xr.Dataset, default: str) -> str:
    return str(ds.attrs.get("label", ds.attrs.get("model", default)))


def as_results(results) -> list[xr.Dataset]:
    return [results] if isinstance(results, xr.Dataset) else list(results)


def labels_for(results: Sequence[xr.Dataset], labels: Sequence[str] | None) -> list[str]:
    """``labels`` checked against the Results, or each Result's label / model name."""
    if labels is None:
        return [label_of(r, f"result {i}") for i, r in enumerate(results)]
    labels = list(labels)
    if len(labels) != len(results):
        raise ValueError(f"labels must have one entry per Result ({len(results)}), got {len(labels)}")
    return labels


def units(ds: xr.Dataset, name: str) -> str:
    return str(ds[name].attrs.get("units", "")) if name in ds.variables else ""


def species_index(ds: xr.Dataset, species: str) -> int:
    names = list(ds["species"].values.astype(str))
    if species not in names:
        raise ValueError(f"species {species!r} not in the Result (it has {names})")
    return names.index(species)


def z_index(ds: xr.Dataset, z: float | None) -> int:
    """Index of the z cell drawn from a 3-D Result: the middle one, or the cell holding ``z``."""
    zs = ds["z"].values
    if z is None:
        return len(zs) // 2
    lo, hi = ds["z_bnds"].values[0, 0], ds["z_bnds"].values[-1, 1]
    if not lo <= z <= hi:
        raise ValueError(f"z = {z:g} is outside the Result's grid (z in [{lo:g}, {hi:g}])")
    return int(np.clip(np.searchsorted(ds["z_bnds"].values[:, 1], z), 0, len(zs) - 1))


def field_at(ds: xr.Dataset, species: str, time_i: int, z: float | None = None) -> np.ndarray:
    """The drawn part of ``concentration`` at output ``time_i``: [x] in 1-D, [y, x] in 2-D, and in
    3-D the [y, x] slice at :func:`z_index`."""
    c = ds["concentration"]
    s = species_index(ds, species)
    if c.ndim == 5:
        return c.values[time_i, s, z_index(ds, z)]
    if c.ndim in (3, 4):
        return c.values[time_i, s]
    raise ValueError(f"concentration has dims {c.dims}; expected (time, species, [z,] [y,] x)")


def extent_of(ds: xr.Dataset) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1): the outer cell edges of a 2-D or 3-D Result [length]."""
    xb, yb = ds["x_bnds"].values, ds["y_bnds"].values
    return float(xb[0, 0]), float(xb[-1, 1]), float(yb[0, 0]), float(yb[-1, 1])


def same_grid(a: xr.Dataset, b: xr.Dataset) -> None:
    """Refuse two Results whose fields cannot be subtracted cell by cell."""
    if a["concentration"].shape[2:] != b["concentration"].shape[2:] or any(
        not np.allclose(a[name].values, b[name].values) for name in ("x", "y", "z") if name in a.coords
    ):
        raise ValueError(
            "the difference A - B needs both Results on the same output grid "
            f"(shapes {a['concentration'].shape[2:]} and {b['concentration'].shape[2:]})"
        )


def symmetric_limit(arrays) -> float:
    """The largest |value| of the arrays (1 when all are zero): limits (-L, L) of a difference."""
    limit = max((float(np.nanmax(np.abs(a))) for a in arrays if np.size(a) and np.isfinite(a).any()), default=0.0)
    return limit if limit > 0 else 1.0


def upper_limit(arrays) -> float:
    """The largest value of the arrays (1 when none is positive): the upper colour limit."""
    vmax = max((float(np.nanmax(a)) for a in arrays if np.size(a) and np.isfinite(a).any()), default=0.0)
    return vmax if vmax > 0 else 1.0


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG (parent folders created), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path
