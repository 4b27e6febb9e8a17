r"""Fields given as data: values on a grid in space and time, interpolated (docs/model.md 1.2).

A :class:`Table` holds values on the nodes of a rectilinear grid over an ordered subset of the
axes ``x, y, z, t`` and reads between them by one stated rule:

- ``"linear"``: multilinear between the nodes (exact for functions linear in each axis);
- ``"constant"``: piecewise constant, node i's value on ``[c_i, c_{i+1})``; the last node's
  value holds from ``c_{n-1}`` on (its interval is unbounded above), so n nodes are n steps.

Outside the coordinates the ``outside`` rule applies: ``"clamp"`` reads the nearest edge (the
value is continued flat), ``"error"`` refuses, before any work, a table that does not cover the
domain and the run (:meth:`Table.coverage_problems`); a ``"constant"`` table covers everything
above its first node. A table is inert, validated data; :meth:`Table.with_values` makes a new one
on the same grid (design loops build tables from optimiser vectors).

Tables enter a scenario under ``[tables.NAME]`` (:class:`TableSpec`: inline coordinates and
values, or a CF NetCDF file) and fields refer to them by name inside their expressions, e.g.
``k = "krow"`` or ``velocity = ["wind_u + 0.5", "wind_v"]`` (:mod:`adrswarm.expression`).
Kernels read them through :func:`pack` (the table as float64 data inside an expression's
constants) and :func:`adrswarm.interpreter.packed_at` (a small jitted lookup, no Python per
point), so that this module, like the expressions that read it, never imports numba.

Units: coordinates and values carry unit strings (``"m"``, ``"km"``, ``"ft"``, ``"s"``,
``"min"``, ``"h"``, ``"m/s"``, ``"m s-1"``, ``"m^2/s"``, ``"1/s"``, ``"1"``); known length and
time units are converted to the scenario's (:func:`conversion`), unknown ones refused.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

__all__ = [
    "Table",
    "TableError",
    "TableSpec",
    "AXES",
    "INTERPOLATIONS",
    "OUTSIDE",
    "parse_units",
    "conversion",
    "read_netcdf",
    "to_dataset",
    "build_tables",
    "use_problems",
    "pack",
]

AXES = ("x", "y", "z", "t")
INTERPOLATIONS = ("linear", "constant")
OUTSIDE = ("clamp", "error")
#: Largest number of values a table may hold (a 200 x 200 x 10 x 25 grid); kernels carry a
#: table inside each expression that reads it, so this bounds their memory too.
MAX_VALUES = 10**7


class TableError(ValueError):
    """A table that is not valid data; the message is one line."""


# --------------------------------------------------------------------------- units
# Known units: factor to the SI unit of their dimension (metre, second).
_LENGTH = {
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "km": 1e3,
    "cm": 1e-2,
    "mm": 1e-3,
    "ft": 0.3048,
    "foot": 0.3048,
    "feet": 0.3048,
    "in": 0.0254,
    "yd": 0.9144,
    "mi": 1609.344,
}
_TIME = {
    "s": 1.0,
    "sec": 1.0,
    "second": 1.0,
    "seconds": 1.0,
    "min": 60.0,
    "minute": 60.0,
    "minutes": 60.0,
    "h": 3600.0,
    "hr": 3600.0,
    "hour": 3600.0,
    "hours": 3600.0,
    "d": 86400.0,
    "day": 86400.0,
    "days": 86400.0,
}
_TOKEN = re.compile(r"^([A-Za-z]+)(?:(?:\^|\*\*)?([+-]?\d+))?$")


def parse_units(text: str) -> tuple[int, int, float]:
    """``(length power, time power, factor to SI)`` of a unit string such as ``"m/s"``,
    ``"m s-1"``, ``"km^2/h"``, ``"1/s"`` or ``"1"``; factors are separated by spaces, ``*`` or
    ``.``, and each part after a ``/`` divides. Raises TableError for anything else."""
    if not isinstance(text, str) or not text.strip():
        raise TableError(f"units must be a non-empty string, got {text!r}")
    length = time = 0
    factor = 1.0
    for k, part in enumerate(text.split("/")):
        tokens = [tok for tok in re.split(r"\s+|(?<!\*)\*(?!\*)|(?<=[A-Za-z0-9])\.(?=[A-Za-z])", part.strip()) if tok]
        if not tokens:
            raise TableError(f"units {text!r}: empty factor")
        sign = 1 if k == 0 else -1
        for tok in tokens:
            if tok == "1":
                continue
            match = _TOKEN.match(tok)
            if match is None or (match[1] not in _LENGTH and match[1] not in _TIME):
                raise TableError(
                    f"units {text!r}: unknown unit {tok!r}; known lengths {', '.join(sorted(_LENGTH))}, times "
                    f"{', '.join(sorted(_TIME))}, with powers such as m^2, m2 or s-1"
                )
            power = sign * int(match[2] or 1)
            if match[1] in _LENGTH:
                length += power
                factor *= _LENGTH[match[1]] ** power
            else:
                time += power
                factor *= _TIME[match[1]] ** power
    return length, time, factor


def conversion(units: str, length_unit: str, time_unit: str) -> tuple[int, int, float]:
    """``(length power, time power, factor)``: a value in ``units`` times factor is in the
    scenario's ``length_unit``/``time_unit`` of the same dimension. Identical spellings convert
    by 1 even when unknown; otherwise both must be known units."""
    if units in (length_unit, time_unit):
        return (1, 0, 1.0) if units == length_unit else (0, 1, 1.0)
    lp, tp, si = parse_units(units)
    try:
        l_si = parse_units(length_unit)[2] if lp else 1.0
        t_si = parse_units(time_unit)[2] if tp else 1.0
    except TableError:
        raise TableError(
            f"units {units!r} cannot be converted to the scenario's units ({length_unit!r}, {time_unit!r}), "
            "which are not known units"
        ) from None
    return lp, tp, si / (l_si**lp * t_si**tp)


# --------------------------------------------------------------------------- the table
def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Table:
    r"""Values on a rectilinear grid over ``axes`` (an ordered subset of x, y, z, t).

    axes : tuple of str, in the order x, y, z, t (e.g. ``("x", "y", "t")``).
    coords : one float64 [n_a] per axis, finite and strictly increasing [length or time].
    values : float64 of shape ``tuple(len(c) for c in coords)``, finite [the field's units].
    interpolation : "linear" (multilinear) or "constant" (node i on [c_i, c_{i+1}), the last
        node from c_{n-1} on).
    outside : "clamp" (the nearest edge's value) or "error" (must cover the domain and the run).
    units : the values' unit string, None when they are in the scenario's units of their field.
    dimension : (length power, time power) of the values, None when not stated (then any field
        may read the table in its own units).
    """

    axes: tuple[str, ...]
    coords: tuple[np.ndarray, ...]
    values: np.ndarray
    interpolation: Literal["linear", "constant"] = "linear"
    outside: Literal["clamp", "error"] = "clamp"
    units: str | None = None
    dimension: tuple[int, int] | None = None
    _digest: str = field(default="", repr=False, compare=False)

    def __post_init__(self):
        axes = tuple(self.axes) if not isinstance(self.axes, str) else (self.axes,)
        if not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
            raise TableError(f"axes must be distinct names among {', '.join(AXES)}, got {list(axes)}")
        if list(axes) != sorted(axes, key=AXES.index):
            raise TableError(f"axes must be in the order {', '.join(AXES)}, got {list(axes)}")
        if self.interpolation not in INTERPOLATIONS:
            raise TableError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, got {self.interpolation!r}")
        if self.outside not in OUTSIDE:
            raise TableError(f"outside must be one of {', '.join(OUTSIDE)}, got {self.outside!r}")
        coords = tuple(self.coords) if not isinstance(self.coords, np.ndarray) else (self.coords,)
        if len(coords) != len(axes):
            raise TableError(f"{len(axes)} axes need {len(axes)} coordinate arrays, got {len(coords)}")
        fixed = []
        for a, c in zip(axes, coords):
            try:
                c = np.asarray(c, dtype=np.float64)
            except (TypeError, ValueError):
                raise TableError(f"{a} must be an array of numbers") from None
            if c.ndim != 1 or len(c) < 1:
                raise TableError(f"{a} must be a 1-D array of at least one number, got shape {list(c.shape)}")
            if not np.all(np.isfinite(c)):
                raise TableError(
                    f"{a} must be finite, got {c[~np.isfinite(c)][0]} at index "
                    f"{int(np.flatnonzero(~np.isfinite(c))[0])}"
                )
            if np.any(np.diff(c) <= 0):
                i = int(np.flatnonzero(np.diff(c) <= 0)[0])
                raise TableError(f"{a} must be strictly increasing, got {c[i]:g} then {c[i + 1]:g} at index {i + 1}")
            fixed.append(_frozen(c))
        shape = tuple(len(c) for c in fixed)
        try:
            values = np.asarray(self.values, dtype=np.float64)
        except (TypeError, ValueError):
            raise TableError(f"values must be a (nested) array of numbers of shape {list(shape)}") from None
        if values.shape != shape:
            raise TableError(
                f"values must have shape {list(shape)} (one per node of {', '.join(axes)}), got {list(values.shape)}"
            )
        if values.size > MAX_VALUES:
            raise TableError(f"values has {values.size} entries; at most {MAX_VALUES:.0e}")
        if not np.all(np.isfinite(values)):
            at = np.unravel_index(int(np.argmax(~np.isfinite(values))), shape)
            raise TableError(f"values must be finite, got {values[at]} at index {list(map(int, at))}")
        values = _frozen(values)
        set_ = object.__setattr__
        set_(self, "axes", axes)
        set_(self, "coords", tuple(fixed))
        set_(self, "values", values)
        if self.dimension is not None:
            set_(self, "dimension", (int(self.dimension[0]), int(self.dimension[1])))
        h = hashlib.sha256(repr((axes, self.interpolation, self.outside, self.units, self.dimension)).encode())
        for c in fixed:
            h.update(c.tobytes())
        h.update(values.tobytes())
        set_(self, "_digest", h.hexdigest())

    # ---- identity: tables live inside expression trees, which are compared and hashed
    def __eq__(self, other):
        return isinstance(other, Table) and other._digest == self._digest

    def __hash__(self):
        return hash(self._digest)

    @property
    def digest(self) -> str:
        """sha256 of the grid, values, rules and units: equal tables have equal digests."""
        return self._digest

    @property
    def shape(self) -> tuple[int, ...]:
        return self.values.shape

    def coordinate(self, axis: str) -> np.ndarray:
        return self.coords[self.axes.index(axis)]

    def with_values(self, values) -> Table:
        """A table on the same grid with other values (any array of the same size, reshaped)."""
        v = np.asarray(values, dtype=np.float64)
        if v.size != self.values.size:
            raise TableError(f"values must have {self.values.size} entries (shape {list(self.shape)}), got {v.size}")
        return Table(
            self.axes, self.coords, v.reshape(self.shape), self.interpolation, self.outside, self.units, self.dimension
        )

    def scaled(
        self,
        factor: float,
        coordinate_factors: dict[str, float] | None = None,
        units: str | None = None,
        dimension: tuple[int, int] | None = None,
    ) -> Table:
        """Values times ``factor``, each axis' coordinates times its factor (unit conversion),
        with the given ``units`` and ``dimension``."""
        f = coordinate_factors or {}
        coords = tuple(c * f.get(a, 1.0) for a, c in zip(self.axes, self.coords))
        return Table(self.axes, coords, self.values * factor, self.interpolation, self.outside, units, dimension)

    # ---- evaluation
    def _axis_weights(self, a: int, u: np.ndarray, derivative: bool):
        """Per point: the cell index i [n] and the weights of nodes i and i + 1."""
        c = self.coords[a]
        n = len(c)
        u = np.asarray(u, dtype=np.float64)
        if n == 1:
            zeros = np.zeros(u.shape, dtype=np.int64)
            return zeros, np.full(u.shape, 0.0 if derivative else 1.0), np.zeros(u.shape)
        if self.interpolation == "constant":
            i = np.clip(np.searchsorted(c, u, side="right") - 1, 0, n - 1)
            return i, np.full(u.shape, 0.0 if derivative else 1.0), np.zeros(u.shape)
        i = np.clip(np.searchsorted(c, u, side="right") - 1, 0, n - 2)
        h = c[i + 1] - c[i]
        inside = (u >= c[0]) & (u <= c[-1])
        if derivative:  # the slope of the cell; flat (0) where the clamped extension holds
            w1 = np.where(inside, 1.0 / h, 0.0)
            return i, -w1, w1
        f = np.clip((u - c[i]) / h, 0.0, 1.0)
        f = np.where(np.isnan(u), np.nan, f)
        return i, 1.0 - f, f

    def at(self, coordinates: dict[str, Any], derivative: tuple[str, ...] = ()) -> np.ndarray:
        """Values (or the partial derivative along the axes in ``derivative``, each at most once)
        at coordinate arrays ``{"x": ..., "t": ...}`` broadcast together; axes the table lacks
        are ignored, axes it has must be given."""
        arrays = np.broadcast_arrays(*(np.asarray(coordinates[a], dtype=np.float64) for a in self.axes))
        parts = [self._axis_weights(k, u, a in derivative) for k, (a, u) in enumerate(zip(self.axes, arrays))]
        out = np.zeros(arrays[0].shape)
        for corner in np.ndindex(*(2,) * len(self.axes)):
            weight = np.ones(arrays[0].shape)
            index = []
            for (i, w0, w1), side, n in zip(parts, corner, self.shape):
                weight = weight * (w1 if side else w0)
                index.append(np.minimum(i + side, n - 1))
            out += weight * self.values[tuple(index)]
        return out

    def packed(self, derivative: tuple[str, ...] = ()) -> np.ndarray:
        """:func:`pack` of this table, computed once per derivative (read-only)."""
        cache = self.__dict__.setdefault("_packed", {})
        key = tuple(a for a in self.axes if a in derivative)
        if key not in cache:
            data = pack(self, key)
            data.setflags(write=False)
            cache[key] = data
        return cache[key]

    def evaluate(self, points, t: float = 0.0, derivative: tuple[str, ...] = ()) -> np.ndarray:
        """The field at points float64 [n, d] [length] (columns x, y, z; axes beyond d read 0,
        as in the kernels) and time t [time]: float64 [n]."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        coordinates = {a: (points[:, k] if k < points.shape[1] else 0.0) for k, a in enumerate("xyz")}
        coordinates["t"] = t
        out = self.at(coordinates, derivative)
        return np.broadcast_to(out, (points.shape[0],)).copy()

    # ---- checks against a run
    def coverage_problems(self, lower, upper, t_end: float) -> list[str]:
        """Why an ``outside = "error"`` table does not cover the box ``lower``..``upper`` [d]
        and the run [0, t_end] (one line per axis); empty for ``"clamp"``."""
        if self.outside == "clamp":
            return []
        spans = {a: (float(lo), float(hi)) for a, lo, hi in zip("xyz", lower, upper)}
        spans["t"] = (0.0, float(t_end))
        out = []
        for a, c in zip(self.axes, self.coords):
            if a not in spans:
                out.append(f"has axis {a}, which a {len(lower)}-D domain does not have")
                continue
            lo, hi = spans[a]
            tol = 1e-9 * max(abs(lo), abs(hi), hi - lo, 1e-300)
            top = math.inf if self.interpolation == "constant" else c[-1]
            if c[0] > lo + tol or top < hi - tol:
                what = "the run" if a == "t" else f"the domain along {a}"
                out.append(
                    f'{a} = {c[0]:g} .. {c[-1]:g} does not cover {what} ({lo:g} .. {hi:g}) and outside = "error"; '
                    'extend the table or set outside = "clamp"'
                )
        return out

    def minimum(self) -> float:
        """The smallest value anywhere (interpolation stays within the node values)."""
        return float(self.values.min())

    def maximum(self) -> float:
        return float(self.values.max())

    # ---- serialisation
    def to_spec(self) -> dict:
        """The inline TOML form (``[tables.NAME]``); :meth:`TableSpec.table` reads it back."""
        spec: dict[str, Any] = {"axes": list(self.axes)}
        for a, c in zip(self.axes, self.coords):
            spec[a] = c.tolist()
        spec["values"] = self.values.tolist()
        spec["interpolation"] = self.interpolation
        spec["outside"] = self.outside
        if self.units is not None:
            spec["units"] = self.units
        return spec

    def __repr__(self) -> str:
        grid = " x ".join(f"{a}[{len(c)}]" for a, c in zip(self.axes, self.coords))
        return f"Table({grid}, {self.interpolation}, outside={self.outside}, units={self.units})"


# --------------------------------------------------------------------------- NetCDF
_CF_AXIS = {"X": "x", "Y": "y", "Z": "z", "T": "t"}
_AXIS_NAMES = {
    "x": "x",
    "y": "y",
    "z": "z",
    "t": "t",
    "time": "t",
    "lon": "x",
    "lat": "y",
    "height": "z",
    "altitude": "z",
}
_STANDARD_NAMES = {
    "projection_x_coordinate": "x",
    "projection_y_coordinate": "y",
    "height": "z",
    "altitude": "z",
    "time": "t",
}


def _axis_of(name: str, attrs: dict) -> str | None:
    if str(attrs.get("axis", "")).upper() in _CF_AXIS:
        return _CF_AXIS[str(attrs["axis"]).upper()]
    if attrs.get("standard_name") in _STANDARD_NAMES:
        return _STANDARD_NAMES[attrs["standard_name"]]
    return _AXIS_NAMES.get(name.lower())


def read_netcdf(path: str | os.PathLike, variable: str) -> tuple[Table, dict[str, str | None], str | None]:
    """A table from a CF NetCDF file: ``variable`` is a variable's name or its ``standard_name``
    (e.g. ``"eastward_wind"``); its dimensions are coordinates recognised by their ``axis``
    attribute (X, Y, Z, T), their ``standard_name`` or their name (x, y, z, t, time). Returns
    the table (axes in x, y, z, t order, values as stored), each axis' ``units`` and the values'
    ``units`` (time units "s since ..." count from the reference: t = 0 there)."""
    import xarray as xr

    path = Path(path)
    if not path.is_file():
        raise TableError(f"file {str(path)!r} does not exist")
    try:
        ds = xr.open_dataset(path, decode_times=False, engine="h5netcdf")
    except Exception as exc:  # noqa: BLE001 - any reader failure is one line for the user
        raise TableError(f"file {str(path)!r} cannot be read as NetCDF: {str(exc).splitlines()[0]}") from None
    with ds:
        names = [n for n in ds.data_vars if n == variable] or [
            n for n in ds.data_vars if ds[n].attrs.get("standard_name") == variable
        ]
        if not names:
            listed = ", ".join(f"{n} ({ds[n].attrs.get('standard_name', 'no standard_name')})" for n in ds.data_vars)
            raise TableError(
                f"file {str(path)!r} has no variable named or with standard_name {variable!r}; "
                f"it has {listed or 'no variables'}"
            )
        if len(names) > 1:
            raise TableError(
                f"file {str(path)!r}: {len(names)} variables have standard_name {variable!r} "
                f"({', '.join(names)}); name one"
            )
        var = ds[names[0]]
        axes, coords, units = [], [], {}
        for dim in var.dims:
            if dim not in ds.coords:
                raise TableError(f"file {str(path)!r}: dimension {dim!r} of {names[0]!r} has no coordinate variable")
            axis = _axis_of(str(dim), ds[dim].attrs)
            if axis is None:
                raise TableError(
                    f"file {str(path)!r}: coordinate {dim!r} is not an x, y, z or t axis (give it an "
                    "axis attribute X, Y, Z or T)"
                )
            if axis in axes:
                raise TableError(f"file {str(path)!r}: two dimensions of {names[0]!r} are axis {axis}")
            u = ds[dim].attrs.get("units")
            if u is None:
                raise TableError(f"file {str(path)!r}: coordinate {dim!r} has no units attribute")
            units[axis] = str(u).split(" since ")[0].strip()
            axes.append(axis)
            coords.append(np.asarray(ds[dim].values, dtype=np.float64))
        order = sorted(range(len(axes)), key=lambda k: AXES.index(axes[k]))
        values = np.transpose(np.asarray(var.values, dtype=np.float64), order)
        value_units = var.attrs.get("units")
    table = Table(tuple(axes[k] for k in order), tuple(coords[k] for k in order), values)
    return table, units, (str(value_units) if value_units is not None else None)


def to_dataset(
    tables: dict[str, Table],
    coordinate_units: dict[str, str],
    *,
    standard_names: dict[str, str] | None = None,
    attrs: dict | None = None,
):
    """A CF dataset holding ``tables`` (all on the same grid) as variables named by the keys;
    coordinates carry ``units`` (from ``coordinate_units``, per axis), ``axis`` and
    ``standard_name``; variables carry their table's ``units`` and the ``standard_names`` given.
    :func:`read_netcdf` reads each variable back."""
    import xarray as xr

    first = next(iter(tables.values()))
    names = {"x": "projection_x_coordinate", "y": "projection_y_coordinate", "z": "height", "t": "time"}
    coords = {}
    for a, c in zip(first.axes, first.coords):
        coords[a] = (a, np.asarray(c), {"units": coordinate_units[a], "axis": a.upper(), "standard_name": names[a]})
    data = {}
    for name, table in tables.items():
        if table.axes != first.axes or any(not np.array_equal(c, d) for c, d in zip(table.coords, first.coords)):
            raise TableError(f"to_dataset: {name!r} is not on the grid of the first table")
        var_attrs = {}
        if table.units is not None:
            var_attrs["units"] = table.units
        if standard_names and name in standard_names:
            var_attrs["standard_name"] = standard_names[name]
        data[name] = (first.axes, np.asarray(table.values), var_attrs)
    return xr.Dataset(data, coords=coords, attrs={"Conventions": "CF-1.8", **(attrs or {})})


# --------------------------------------------------------------------------- TOML form
class TableSpec(BaseModel):
    """``[tables.NAME]`` of a scenario: inline (``axes``, one coordinate array per axis,
    ``values``) or from a CF NetCDF ``file`` and ``variable``; ``interpolation``, ``outside``;
    ``units`` of the values and ``coordinate_units`` per axis (default: the scenario's units;
    a file's own ``units`` attributes are used when these are not given)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    axes: tuple[str, ...] | None = None
    x: tuple[float, ...] | None = None
    y: tuple[float, ...] | None = None
    z: tuple[float, ...] | None = None
    t: tuple[float, ...] | None = None
    values: Any = None
    file: str | None = None
    variable: str | None = None
    interpolation: Literal["linear", "constant"] = "linear"
    outside: Literal["clamp", "error"] = "clamp"
    units: str | None = None
    coordinate_units: dict[str, str] = {}

    def table(self, length_unit: str = "m", time_unit: str = "s") -> Table:
        """The table in the scenario's units (coordinates and values converted); raises
        :class:`TableError` with one line."""
        for a in self.coordinate_units:
            if a not in AXES:
                raise TableError(f"coordinate_units names {a!r}, not an axis ({', '.join(AXES)})")
        if self.file is not None:
            if self.variable is None:
                raise TableError("a table read from a file needs variable (a variable's name or standard_name)")
            stray = [k for k in ("axes", *AXES, "values") if getattr(self, k) is not None]
            if stray:
                raise TableError(f"a table read from a file takes its grid from the file; remove {', '.join(stray)}")
            raw, file_units, file_value_units = read_netcdf(self.file, self.variable)
            raw = Table(raw.axes, raw.coords, raw.values, self.interpolation, self.outside)
            axis_units = {**file_units, **self.coordinate_units}
            value_units = self.units if self.units is not None else file_value_units
        else:
            if self.variable is not None:
                raise TableError("variable is only for a table read from a file")
            if self.axes is None or self.values is None:
                raise TableError("a table needs axes and values (or file and variable)")
            bad = [a for a in self.axes if a not in AXES]
            if bad:
                raise TableError(f"axes must be names among {', '.join(AXES)}, got {list(self.axes)}")
            missing = [a for a in self.axes if getattr(self, a) is None]
            extra = [a for a in AXES if a not in self.axes and getattr(self, a) is not None]
            if missing:
                raise TableError(f"axis {missing[0]} needs its coordinates ({missing[0]} = [...])")
            if extra:
                raise TableError(f"{extra[0]} is given but is not in axes {list(self.axes)}")
            try:
                values = np.asarray(self.values, dtype=np.float64)
            except (TypeError, ValueError):
                raise TableError("values must be a (nested) array of numbers, one per node") from None
            raw = Table(
                tuple(self.axes), tuple(getattr(self, a) for a in self.axes), values, self.interpolation, self.outside
            )
            axis_units = dict(self.coordinate_units)
            value_units = self.units
        factors = {}
        for a in raw.axes:
            u = axis_units.get(a)
            if u is None:
                continue
            lp, tp, f = conversion(u, length_unit, time_unit)
            want = (0, 1) if a == "t" else (1, 0)
            if (lp, tp) != want:
                raise TableError(f"coordinate {a} has units {u!r}, not a {'time' if a == 't' else 'length'}")
            factors[a] = f
        if value_units is None:
            return raw.scaled(1.0, factors)
        lp, tp, factor = conversion(value_units, length_unit, time_unit)
        return raw.scaled(factor, factors, _render_units(lp, tp, length_unit, time_unit), (lp, tp))


def _render_units(lp: int, tp: int, length_unit: str, time_unit: str) -> str:
    """The unit string of length^lp time^tp in the scenario's units, e.g. ``"m/s"``, ``"1/s"``."""

    def power(name, p):
        return name if abs(p) == 1 else f"{name}^{abs(p)}"

    top = [power(length_unit, lp)] * (lp > 0) + [power(time_unit, tp)] * (tp > 0)
    bottom = [power(length_unit, lp)] * (lp < 0) + [power(time_unit, tp)] * (tp < 0)
    text = " ".join(top) or "1"
    return text + ("/" + " ".join(bottom) if bottom else "")


# --------------------------------------------------------------------------- scenario checks
_RESERVED = ("x", "y", "z", "t", "pi", "e", "sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "sign", "atan2")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def build_tables(
    specs: dict[str, TableSpec], length_unit: str, time_unit: str, lower, upper, t_end: float
) -> tuple[dict[str, Table], list[str]]:
    """The valid tables of a scenario in its units, and one problem line per invalid one
    (``tables.NAME ...``): a bad name, bad data, units, or an ``outside = "error"`` table that
    does not cover the domain ``lower``..``upper`` [d] [length] and the run [0, t_end] [time]."""
    tables: dict[str, Table] = {}
    problems: list[str] = []
    for name, spec in specs.items():
        where = f"tables.{name}"
        if not _NAME.match(name) or name in _RESERVED:
            problems.append(f"{where}: a table's name must be an identifier other than {', '.join(_RESERVED)}")
            continue
        try:
            table = spec.table(length_unit, time_unit)
        except TableError as exc:
            problems.append(f"{where}: {exc}")
            continue
        if missing := [a for a in table.axes if a != "t" and AXES.index(a) >= len(lower)]:
            problems.append(f"{where} has axis {missing[0]}, which a {len(lower)}-D domain does not have")
            continue
        if cover := table.coverage_problems(lower, upper, t_end):
            problems += [f"{where}: {c}" for c in cover]
            continue
        tables[name] = table
    return tables, problems


def _dimension_name(dim: tuple[int, int]) -> str:
    return _render_units(dim[0], dim[1], "length", "time")


def use_problems(where: str, expr, dimension: tuple[int, int], *, nonnegative: bool = False) -> list[str]:
    """Problems of the tables a field's expression ``expr`` reads: each table's stated units
    must be the field's ``dimension`` (length power, time power) or dimensionless (``"1"``: a
    factor); with ``nonnegative``, a field that is a table alone must have no negative value
    (interpolation stays between node values, so the nodes decide)."""
    out = []
    for name, table in expr.tables().items():
        if table.dimension is not None and table.dimension not in (tuple(dimension), (0, 0)):
            out.append(
                f"{where} reads tables.{name}, whose units {table.units!r} are {_dimension_name(table.dimension)}; "
                f'it needs {_dimension_name(dimension)} (or a dimensionless table, units = "1")'
            )
    if nonnegative and expr.tree[0] == "tab" and not out:
        table = expr.tree[2]
        if table.minimum() < 0:
            at = np.unravel_index(int(np.argmin(table.values)), table.shape)
            node = ", ".join(f"{a} = {c[i]:g}" for a, c, i in zip(table.axes, table.coords, at))
            out.append(f"{where} = tables.{expr.tree[1]} must be >= 0, got {table.minimum():g} at ({node})")
    return out


# --------------------------------------------------------------------------- the kernels' layout
def pack(table: Table, derivative: tuple[str, ...] = ()) -> np.ndarray:
    """The table as float64 data for :func:`adrswarm.interpreter.packed_at`: ``[n_a,
    interpolation (0 linear, 1 constant), offset of the values, then per axis (code 0-3 for
    x, y, z, t; n nodes; derivative flag; 1 / spacing when evenly spaced, else 0; offset of its
    coordinates; stride in the values), coordinates..., values...]`` (offsets from the start,
    values in C order)."""
    na = len(table.axes)
    head_size = 3 + 6 * na
    strides = [int(np.prod(table.shape[k + 1 :], dtype=np.int64)) for k in range(na)]
    head, offset = [na, 0.0 if table.interpolation == "linear" else 1.0, 0.0], head_size
    for k, (a, c) in enumerate(zip(table.axes, table.coords)):
        h = (c[-1] - c[0]) / (len(c) - 1) if len(c) > 1 else 0.0
        even = 1.0 / h if len(c) > 1 and np.allclose(np.diff(c), h, rtol=1e-12, atol=0.0) else 0.0
        head += [AXES.index(a), len(c), 1.0 if a in derivative else 0.0, even, offset, strides[k]]
        offset += len(c)
    head[2] = offset
    return np.concatenate([np.array(head, dtype=np.float64), *table.coords, table.values.ravel()])
