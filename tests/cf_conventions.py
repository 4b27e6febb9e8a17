"""A checker of the CF conventions a Result follows (see :mod:`adrswarm.result`).

``cf_problems(ds)`` lists what is wrong, one sentence each; an empty list means the Result passes.
Unit strings are parsed by UDUNITS-2 itself, through ``cf_units`` (a ``dev`` dependency).
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from cf_units import Unit

__all__ = ["cf_problems", "udunits_problem"]

SPATIAL_AXES = {"x": "X", "y": "Y", "z": "Z"}
LABEL_COORDS = {"species", "axis"}  # string labels: no units


def udunits_problem(units) -> str | None:
    """Why ``units`` is not a valid UDUNITS-2 unit string, or None when it is."""
    if not isinstance(units, str) or not units.strip():
        return f"units {units!r} is not a non-empty string"
    try:
        unit = Unit(units)
    except ValueError as exc:
        return f"units {units!r} is not a UDUNITS-2 unit ({exc})"
    if unit.is_unknown() or unit.is_no_unit():  # cf_units' own words ("unknown", "no_unit"), not UDUNITS
        return f"units {units!r} is not a UDUNITS-2 unit"
    return None


def _bounds_of(ds: xr.Dataset) -> dict[str, str]:
    """``{bounds variable: its coordinate}`` for every ``bounds`` attribute in ``ds``."""
    return {str(v.attrs["bounds"]): str(name) for name, v in ds.variables.items() if "bounds" in v.attrs}


def cf_problems(ds: xr.Dataset) -> list[str]:
    """Every way in which the Result ``ds`` falls short of the CF conventions it claims."""
    problems: list[str] = []
    conventions = ds.attrs.get("Conventions")
    if not (isinstance(conventions, str) and conventions.startswith("CF-")):
        problems.append(f"global attribute Conventions is {conventions!r}, not 'CF-<version>'")
    for key in ("title", "source", "history"):
        value = ds.attrs.get(key)
        if not (isinstance(value, str) and value.strip()):
            problems.append(f"global attribute {key} is {value!r}, not a non-empty string")

    bounds_of = _bounds_of(ds)
    for name, var in ds.variables.items():
        name = str(name)
        if name in bounds_of:
            # CF 7.1: a boundary variable inherits its coordinate's units; if it has its own they
            # must agree exactly.
            parent = ds[bounds_of[name]]
            if "units" in var.attrs and var.attrs["units"] != parent.attrs.get("units"):
                problems.append(f"{name}: units {var.attrs['units']!r} differ from {bounds_of[name]}'s")
            continue
        if name in LABEL_COORDS:
            if "long_name" not in var.attrs:
                problems.append(f"{name}: no long_name")
            continue
        if "units" not in var.attrs:
            problems.append(f"{name}: no units")
        else:
            why = udunits_problem(var.attrs["units"])
            if why:
                problems.append(f"{name}: {why}")
        if name in ds.data_vars and "long_name" not in var.attrs and "standard_name" not in var.attrs:
            problems.append(f"{name}: no long_name or standard_name")

    for name, axis in SPATIAL_AXES.items():
        if name not in ds.coords:
            continue
        coord = ds[name]
        if coord.attrs.get("axis") != axis:
            problems.append(f"{name}: axis is {coord.attrs.get('axis')!r}, not {axis!r}")
        if name == "z" and str(coord.attrs.get("positive", "")).lower() not in ("up", "down"):
            problems.append("z: a vertical coordinate in length units needs positive = 'up' or 'down'")
        problems += _bounds_problems(ds, name)

    if "time" not in ds.coords:
        problems.append("no time coordinate")
    else:
        t = ds["time"]
        if t.attrs.get("standard_name") != "time":
            problems.append(f"time: standard_name is {t.attrs.get('standard_name')!r}, not 'time'")
        if t.attrs.get("axis") != "T":
            problems.append(f"time: axis is {t.attrs.get('axis')!r}, not 'T'")
        if "units" in t.attrs and udunits_problem(t.attrs["units"]) is None:
            if not Unit(t.attrs["units"]).is_convertible("s"):
                problems.append(f"time: units {t.attrs['units']!r} are not a unit of time")
    if "count" in ds.data_vars and ds["count"].dtype.kind not in "iu":
        problems.append(f"count: dtype {ds['count'].dtype} is not an integer type")
    return problems


def _bounds_problems(ds: xr.Dataset, name: str) -> list[str]:
    coord = ds[name]
    bname = coord.attrs.get("bounds")
    if bname is None:
        return [f"{name}: no bounds attribute"]
    if bname not in ds.variables:
        return [f"{name}: bounds variable {bname!r} does not exist"]
    b = ds[bname]
    n = coord.size
    if b.shape != (n, 2) or b.dims[0] != name:
        return [f"{bname}: dims {b.dims} shape {b.shape}, not ({name}, nv) of shape ({n}, 2)"]
    lo, hi = np.asarray(b.values[:, 0]), np.asarray(b.values[:, 1])
    c = np.asarray(coord.values)
    out = []
    if not np.all((lo < c) & (c < hi)):
        out.append(f"{bname}: rows do not bracket the {name} centres")
    if n > 1 and not np.allclose(hi[:-1], lo[1:], rtol=0, atol=1e-12 * max(1.0, float(np.max(np.abs(b.values))))):
        out.append(f"{bname}: cells are not contiguous")
    return out
