"""Campaign summaries on disk: :func:`save_campaign` (NetCDF, atomic) and :func:`load_campaign`."""

from __future__ import annotations

from pathlib import Path

import xarray as xr

__all__ = ["save_campaign", "load_campaign"]


def save_campaign(ds: xr.Dataset, path, overwrite: bool = False) -> Path:
    """Write a campaign summary to NetCDF atomically (variable names with ``:`` are kept as attributes)."""
    from adrswarm.atomic import atomic_path
    from adrswarm.result import ENGINE

    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    renamed = ds.rename({v: v.replace(":", "_") for v in ds.data_vars if ":" in v})
    for v in ds.data_vars:
        if ":" in v:
            renamed[v.replace(":", "_")].attrs["decision"] = v.split(":", 1)[1]
    with atomic_path(path) as tmp:
        renamed.to_netcdf(tmp, engine=ENGINE)
    return path


def load_campaign(path) -> xr.Dataset:
    """Read a summary written by :func:`save_campaign` (decision variables named ``decision:NAME`` again)."""
    from adrswarm.result import ENGINE

    with xr.open_dataset(path, engine=ENGINE) as ds:
        ds = ds.load()
    return ds.rename({v: f"decision:{ds[v].attrs['decision']}" for v in ds.data_vars if "decision" in ds[v].attrs})
