r"""The Result: one xarray.Dataset schema for every model, with NetCDF save and load.

Variables
---------
concentration(time, species, [z,] [y,] x) : fields on the scenario's output grid (cell centres)
    [length^-d], units e.g. "ft-2"
mass(time, species) : total mass per species [1]
count(time, species) : number of elements, int64 [1] (micro model only)

Models may add variables (``extra_vars``); each gets a ``long_name`` (from its name when the model
gave none), but only the model states its units. The micro model's robot tracks (option
``track``, :mod:`adrswarm.micro.tracks`) are such variables:

positions(time, robot, axis) : tracked robots' positions [length], NaN once a robot was consumed
    or left through an open side
robot_species(time, robot) : int8 index into ``species``, -1 ("none") once gone; CF
    ``flag_values`` / ``flag_meanings`` name every code
robot : the tracked robots' indices in the run (int64); axis : "x", "y", "z" labels

CF metadata
-----------
A Result follows the CF conventions (``Conventions = "CF-1.10"``) where they apply:

- Global ``title``, ``source`` ("adrswarm <version>, model <model>") and ``history`` (a UTC ISO
  timestamp and what made the Result), next to the provenance attributes (model, options, seed,
  package version, scenario hash and the scenario itself as TOML), so a saved file says exactly
  how it was made.
- Every data variable has ``long_name`` and a UDUNITS-2 ``units`` string. The element mass ``m``
  (docs/model.md 5.4) is dimensionless: the concentration scale is fixed by the initial robot
  distribution, so ``mass`` and ``count`` are in "1" and ``concentration`` in the scenario's
  length unit to the power ``-d`` ("ft-2" in 2-D feet, "m-1" in 1-D metres, "m-3" in 3-D).
- ``x``, ``y``, ``z`` are the generic spatial coordinates of a local Cartesian frame with no grid
  mapping: CF gives them no standard name, so they carry ``long_name``, ``units`` (the
  scenario's length unit) and ``axis`` ("X", "Y", "Z"); ``z`` is taken as the vertical,
  increasing upwards (``positive = "up"``, which CF requires of a vertical coordinate in length
  units). Each has cell bounds ``<a>_bnds(<a>, nv)`` (``nv`` = 2: lower and upper cell edge)
  named by its ``bounds`` attribute. The bounds are coordinates of the Dataset, not data
  variables, so ``ds.data_vars`` lists only the model output; as CF recommends, they carry no
  ``units`` of their own (they inherit their coordinate's).
- ``time`` has ``standard_name = "time"``, ``axis = "T"`` and plain duration units (the
  scenario's time unit, e.g. "s") with ``long_name = "time since the start of the flight"``.
  CF 4.4 would write the units of a time coordinate as "<unit> since <reference time>"; a
  scenario has no calendar date, and a made-up epoch would make xarray decode the coordinate to
  datetimes, so the numeric coordinate stays a plain duration (a valid UDUNITS-2 unit of time;
  "s" is the canonical unit of the standard name ``time``).
- ``species`` is a string label coordinate with a ``long_name`` (it has no units).

:func:`save_result` writes the coordinates without ``_FillValue`` (CF allows no missing values in
coordinates) and links the bounds only through the ``bounds`` attributes; :func:`load_result`
makes the bounds coordinates again, so a saved and loaded Result has the same structure.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import re
import time as _time
from pathlib import Path

import numpy as np
import xarray as xr

from adrswarm.atomic import atomic_path
from adrswarm.geometry import AXES

__all__ = [
    "make_result",
    "save_result",
    "load_result",
    "is_complete",
    "ResultFileError",
    "scenario_of",
    "length_power",
    "cell_bounds",
]

log = logging.getLogger(__name__)

ENGINE = "h5netcdf"
CONVENTIONS = "CF-1.10"
BOUNDS_DIM = "nv"
_AXIS_NAMES = ("X", "Y", "Z")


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

    times : [n_t] [time]; concentration : ``[n_t, n_s, *grid.shape]``; mass : [n_t, n_s];
    count : [n_t, n_s] or None; options : the model's numerical settings (JSON-serialisable).
    The Result is marked ``complete = 1``; a model that returns the outputs of an interrupted
    run sets ``complete = 0`` (:func:`load_result` warns on such files).
    """
    from adrswarm._version import __version__

    grid = scenario.grid
    length, time_unit = scenario.units.length, scenario.units.time
    d = scenario.dim
    coords = {
        "time": (
            "time",
            np.asarray(times, dtype=np.float64),
            {
                "units": time_unit,
                "standard_name": "time",
                "long_name": "time since the start of the flight",
                "axis": "T",
            },
        ),
        "species": ("species", np.array(scenario.species_names, dtype=object), {"long_name": "species"}),
    }
    for a in range(d):
        name = AXES[a]
        attrs_a = {"units": length, "long_name": f"cell-centre {name}", "axis": _AXIS_NAMES[a]}
        if name == "z":
            attrs_a["positive"] = "up"
        attrs_a["bounds"] = f"{name}_bnds"
        coords[name] = (name, grid.axis_centers(a), attrs_a)
        coords[f"{name}_bnds"] = ((name, BOUNDS_DIM), cell_bounds(grid, a))
    data_vars = {
        "concentration": (
            ("time", "species") + grid.dims,
            np.asarray(concentration, dtype=np.float64),
            {"units": length_power(length, -d), "long_name": "concentration on the output grid"},
        ),
        "mass": (("time", "species"), np.asarray(mass, dtype=np.float64), {"units": "1", "long_name": "total mass"}),
    }
    if count is not None:
        data_vars["count"] = (
            ("time", "species"),
            np.asarray(count, dtype=np.int64),
            {"units": "1", "long_name": "number of elements"},
        )
    ds = xr.Dataset(data_vars, coords=coords)
    for name, var in (extra_vars or {}).items():
        ds[name] = var.copy(deep=False) if isinstance(var, xr.DataArray) else var  # the caller's attrs stay
        v = ds.variables[name]
        if "long_name" not in v.attrs:
            v.attrs = {**v.attrs, "long_name": name.replace("_", " ")}
    stamp = _time.strftime("%Y-%m-%dT%H:%M:%SZ", _time.gmtime())
    ds.attrs.update(
        {
            "Conventions": CONVENTIONS,
            "title": f"adrswarm {model} model Result for scenario {scenario.name!r}",
            "source": f"adrswarm {__version__}, model {model}",
            "history": f"{stamp} adrswarm {__version__} {model} model run of scenario {scenario.name!r}"
            f" (seed {'none' if seed is None else int(seed)})",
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
            "complete": 1,
        }
    )
    if scenario.description:
        ds.attrs["comment"] = scenario.description
    if wall_time is not None:
        ds.attrs["wall_time_s"] = float(wall_time)
    for key, value in (attrs or {}).items():
        ds.attrs[key] = value if isinstance(value, (int, float, str)) else json.dumps(value)
    return ds


def length_power(length: str, power: int) -> str:
    """The UDUNITS-2 string of ``length`` to an integer ``power``: ``("ft", -2)`` gives "ft-2".

    A unit that is not a single name (e.g. "0.3048 m") is parenthesised: "(0.3048 m)-2".
    """
    if power == 1:
        return length
    base = length if re.fullmatch(r"[A-Za-z_]+", length) else f"({length})"
    return f"{base}{power}"


def cell_bounds(grid, axis: int) -> np.ndarray:
    """Lower and upper edges [cells[axis], 2] of the output cells along ``axis`` (0 = x) [length]."""
    h = grid.spacing[axis]
    lower = grid.lower[axis] + h * np.arange(grid.cells[axis], dtype=np.float64)
    return np.stack([lower, lower + h], axis=1)


def save_result(ds: xr.Dataset, path: str | os.PathLike, overwrite: bool = False, compress: bool = False) -> Path:
    """Write a Result to NetCDF atomically (a unique temporary name, then rename: see
    :mod:`adrswarm.atomic`), so a crash never leaves a half file under ``path``.

    Refuses to replace an existing file unless ``overwrite``. ``compress``: zlib (level 4) on
    the numeric variables.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    out = ds.copy()
    if "species" in out.coords:
        out = out.assign_coords(species=("species", out["species"].values.astype(str), out["species"].attrs))
    for name in out.coords:
        var = out.variables[name]  # a copy of ds's Variable: changing it leaves ds alone
        encoding = dict(var.encoding)
        if var.dtype.kind == "f":
            encoding["_FillValue"] = None  # CF: coordinates have no missing values
        if "bounds" in var.attrs:
            # As encoding, the link is written as the ``bounds`` attribute without xarray also
            # listing the bounds in a global ``coordinates`` attribute.
            attrs = dict(var.attrs)
            encoding["bounds"] = attrs.pop("bounds")
            var.attrs = attrs
        var.encoding = encoding
    encoding = (
        {name: {"zlib": True, "complevel": 4} for name, var in out.data_vars.items() if var.dtype.kind in "fiu"}
        if compress
        else None
    )
    with atomic_path(path) as tmp:
        out.to_netcdf(tmp, engine=ENGINE, invalid_netcdf=False, encoding=encoding)
    log.debug("saved %s (%d bytes%s)", path, path.stat().st_size, ", compressed" if compress else "")
    return path


class ResultFileError(ValueError):
    """A file that is not a readable Result (not NetCDF, truncated, empty); the message names it."""


def is_complete(ds: xr.Dataset) -> bool:
    """False for a Result saved from an interrupted run (attribute ``complete = 0``)."""
    return int(ds.attrs.get("complete", 1)) != 0


def load_result(path: str | os.PathLike) -> xr.Dataset:
    """Read a Result written by :func:`save_result` (fully loaded; the file is closed).

    Raises :class:`ResultFileError` for a file that is not NetCDF (or is empty or truncated) and
    logs a warning for a partial Result (``complete = 0``, saved when a run was interrupted).
    """
    path = Path(path)
    if path.is_file() and path.stat().st_size == 0:
        raise ResultFileError(f"{path} is empty, not a Result (NetCDF) file")
    try:
        with xr.open_dataset(path, engine=ENGINE, decode_timedelta=False) as ds:
            ds = ds.load()
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        # h5py and h5netcdf report a foreign or truncated file in several ways.
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ResultFileError(f"{path} is not a readable Result (NetCDF) file: {reason}") from None
    bounds = [b for b in (v.attrs.get("bounds") for v in ds.coords.values()) if b in ds.data_vars]
    ds = ds.set_coords(bounds)
    if "species" in ds.coords:
        ds = ds.assign_coords(species=("species", ds["species"].values.astype(str), ds["species"].attrs))
    if not is_complete(ds):
        last = float(ds["time"][-1]) if "time" in ds.coords and ds.sizes["time"] else float("nan")
        log.warning("%s is a partial Result (complete = 0): its run was interrupted after t = %g", path, last)
    return ds


def scenario_of(ds: xr.Dataset):
    """The Scenario a Result was made from (parsed from its ``scenario_toml`` attribute)."""
    import tomllib

    from adrswarm.scenario import Scenario

    return Scenario.from_dict(tomllib.loads(ds.attrs["scenario_toml"]))


def left_variable(left: np.ndarray) -> xr.DataArray:
    """The Result variable ``left(time, species)``: mass [same units as ``mass``] that has left
    through open sides by each output time. Every model fills it the same way: what crosses an
    open side stops interacting, leaves ``mass`` and is counted here (docs/model.md 10)."""
    return xr.DataArray(
        np.asarray(left, dtype=np.float64),
        dims=("time", "species"),
        attrs={"units": "1", "long_name": "mass that left through open boundaries"},
    )
