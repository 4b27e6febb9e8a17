r"""The Result: one xarray.Dataset schema for every model, with NetCDF save and load.

Variables
---------
concentration(time, species, [z,] [y,] x) : fields on the scenario's output grid (cell centres)
    [mass/length^d]
mass(time, species) : total mass per species [mass]
count(time, species) : number of elements (micro model only)

Coordinates ``time``, ``species``, ``x``, ``y``, ``z`` carry ``units`` attributes; the Dataset's
attributes record the model, its options, the seed, the package version, the scenario hash and
the scenario itself (as TOML), so a saved file says exactly how it was made.
"""

from __future__ import annotations

import json
import os
import platform
import threading
import time as _time
from pathlib import Path

import numpy as np
import xarray as xr

from adrswarm.geometry import AXES

__all__ = ["make_result", "save_result", "load_result", "scenario_of"]

ENGINE = "h5netcdf"


def make_result(
    scenario,
    model: str,
    times: np.ndarray,
    concentration: np.ndarray,
    mass: np.ndarray,
    *,
    count: np.ndarray | None = None,
    options: dict | None = None,
    seed: int | None = None,
    wall_time: float | None = None,
    extra_vars: dict[str, xr.DataArray] | None = None,
    attrs: dict | None = None,
) -> xr.Dataset:
    """Assemble a Result.

    times : [n_t] [time]; concentration : [n_t, n_s, *grid.shape]; mass : [n_t, n_s];
    count : [n_t, n_s] or None; options : the model's numerical settings (JSON-serialisable).
    """
    from adrswarm import __version__

    grid = scenario.grid
    length, time_unit = scenario.units.length, scenario.units.time
    d = scenario.dim
    coords = {
        "time": ("time", np.asarray(times, dtype=np.float64), {"units": time_unit, "long_name": "time"}),
        "species": ("species", np.array(scenario.species_names, dtype=object)),
    }
    for a in range(d):
        coords[AXES[a]] = (
            AXES[a],
            grid.axis_centers(a),
            {"units": length, "long_name": f"cell-centre {AXES[a]}"},
        )
    conc_units = f"mass/{length}^{d}"
    data_vars = {
        "concentration": (
            ("time", "species") + grid.dims,
            np.asarray(concentration, dtype=np.float64),
            {"units": conc_units, "long_name": "concentration on the output grid"},
        ),
        "mass": (("time", "species"), np.asarray(mass, dtype=np.float64), {"units": "mass", "long_name": "total mass"}),
    }
    if count is not None:
        data_vars["count"] = (
            ("time", "species"),
            np.asarray(count, dtype=np.int64),
            {"long_name": "number of elements"},
        )
    ds = xr.Dataset(data_vars, coords=coords)
    for name, var in (extra_vars or {}).items():
        ds[name] = var
    ds.attrs.update(
        {
            "model": model,
            "options": json.dumps(options or {}, sort_keys=True),
            "seed": "none" if seed is None else int(seed),
            "adrswarm_version": __version__,
            "scenario_name": scenario.name,
            "scenario_hash": scenario.hash,
            "scenario_toml": scenario.to_toml(),
            "element_mass": float(scenario.mass),
            "cell_volume": float(grid.cell_volume),
            "created": _time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "python": platform.python_version(),
        }
    )
    if wall_time is not None:
        ds.attrs["wall_time_s"] = float(wall_time)
    for key, value in (attrs or {}).items():
        ds.attrs[key] = value if isinstance(value, (int, float, str)) else json.dumps(value)
    return ds


def save_result(ds: xr.Dataset, path: str | os.PathLike, overwrite: bool = False, compress: bool = False) -> Path:
    """Write a Result to NetCDF atomically (temporary name, then rename).

    Refuses to replace an existing file unless ``overwrite``. ``compress``: zlib (level 4) on
    the numeric variables. The temporary name is unique per process and thread.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    out = ds.copy()
    if "species" in out.coords:
        out = out.assign_coords(species=out["species"].values.astype(str))
    encoding = (
        {name: {"zlib": True, "complevel": 4} for name, var in out.data_vars.items() if var.dtype.kind in "fiu"}
        if compress
        else None
    )
    try:
        out.to_netcdf(tmp, engine=ENGINE, invalid_netcdf=False, encoding=encoding)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_result(path: str | os.PathLike) -> xr.Dataset:
    """Read a Result written by :func:`save_result` (fully loaded; the file is closed)."""
    with xr.open_dataset(path, engine=ENGINE) as ds:
        ds = ds.load()
    return ds.assign_coords(species=ds["species"].values.astype(str))


def scenario_of(ds: xr.Dataset):
    """The Scenario a Result was made from (parsed from its ``scenario_toml`` attribute)."""
    import tomllib

    from adrswarm.scenario import Scenario

    return Scenario.from_dict(tomllib.loads(ds.attrs["scenario_toml"]))
