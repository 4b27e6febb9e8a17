r"""Error metrics between two Results on the same output grid (docs/model.md 5.7).

``eps_s(t) = (1/G) || x_s^a - x_s^b ||_1`` over the G cell centres is the paper's metric (Fig. 4).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adrswarm.result import is_complete

__all__ = ["compare", "common_times"]


def common_times(a: xr.Dataset, b: xr.Dataset, rtol: float = 1e-9) -> np.ndarray:
    """Output times present in both Results (to a relative tolerance)."""
    ta, tb = a["time"].values, b["time"].values
    scale = max(np.max(np.abs(ta), initial=1.0), np.max(np.abs(tb), initial=1.0))
    keep = [t for t in ta if np.any(np.abs(tb - t) <= rtol * scale)]
    return np.asarray(keep)


def compare(a: xr.Dataset, b: xr.Dataset) -> xr.Dataset:
    """Compare Result ``a`` with reference ``b`` at their common times and species.

    Returns a Dataset over (time, species) with
    ``eps`` [mass/length^d]: mean absolute difference over cells (the paper's eps_s);
    ``rel_l1`` : ``sum|a-b| / sum|b|`` (NaN where b is zero everywhere);
    ``max_abs`` : largest cell difference; ``mass_a``, ``mass_b``, ``mass_rel_diff``.
    Attributes ``a_complete``, ``b_complete`` are 0 where a Result is partial (an interrupted run).
    Raises ValueError, naming what differs, for Datasets that are not Results or not comparable.
    """
    for label, ds in (("a", a), ("b", b)):
        missing = [v for v in ("concentration", "mass") if v not in ds.data_vars]
        if missing or "species" not in ds.coords or "time" not in ds.coords:
            kind = f" (a {ds.attrs['kind']} Dataset)" if "kind" in ds.attrs else ""
            raise ValueError(
                f"{label} is not a Result{kind}: it has no {', '.join(missing or ['time/species coordinates'])}; "
                "compare takes Results saved by 'adrswarm run' or simulate()"
            )
    spatial = [d for d in a["concentration"].dims if d not in ("time", "species")]
    spatial_b = [d for d in b["concentration"].dims if d not in ("time", "species")]
    if spatial != spatial_b or any(a.sizes[d] != b.sizes[d] for d in spatial):
        raise ValueError(
            "Results must share an output grid: "
            f"{ {d: a.sizes[d] for d in spatial} } vs { {d: b.sizes[d] for d in spatial_b} }"
        )
    for d in spatial:
        if not np.allclose(a[d].values, b[d].values):
            raise ValueError(f"Results have different {d} cell centres")
    times = common_times(a, b)
    if len(times) == 0:
        raise ValueError("Results have no output time in common")
    species = [s for s in a["species"].values if s in set(b["species"].values)]
    if not species:
        raise ValueError(
            f"Results have no species in common: {', '.join(map(str, a['species'].values))} vs "
            f"{', '.join(map(str, b['species'].values))}"
        )
    ca = _at(a, times, species)
    cb = _at(b, times, species)
    diff = np.abs(ca - cb)
    total_b = np.abs(cb).sum(spatial)
    ma = a["mass"].sel(species=species).sel(time=times, method="nearest").values
    mb = b["mass"].sel(species=species).sel(time=times, method="nearest").values
    out = xr.Dataset(
        {
            "eps": diff.mean(spatial),
            "rel_l1": diff.sum(spatial) / total_b.where(total_b > 0),
            "max_abs": diff.max(spatial),
            "mass_a": (("time", "species"), ma),
            "mass_b": (("time", "species"), mb),
            "mass_rel_diff": (("time", "species"), np.where(mb != 0, (ma - mb) / np.where(mb != 0, mb, 1), np.nan)),
        },
        coords={"time": times, "species": species},
    )
    out.attrs.update(
        {
            "a_model": a.attrs.get("model", "?"),
            "b_model": b.attrs.get("model", "?"),
            "a_complete": int(is_complete(a)),
            "b_complete": int(is_complete(b)),
        }
    )
    return out


def _at(ds: xr.Dataset, times: np.ndarray, species: list[str]) -> xr.DataArray:
    c = ds["concentration"].sel(species=species).sel(time=times, method="nearest")
    return c.assign_coords(time=times)
