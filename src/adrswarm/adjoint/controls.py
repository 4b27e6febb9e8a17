r"""Controls of a macro-model design: fields given by values on a grid, and single constants.

A :class:`ControlField` is a field over some of the axes ``x, y, z, t`` given by ``values`` on a
grid: piecewise constant on cells (``interpolation="constant"``: ``coords`` are the cell edges,
a point belongs to cell ``j`` when ``e_j <= q < e_{j+1}``, the half-open rule of every region;
points beyond the first or last edge take the first or last cell) or piecewise linear between
nodes (``"linear"``: ``coords`` are the nodes, constant beyond the end nodes). Either way the
field is *linear in its values*, ``f(q, t) = sum_ij w_i(q) w_j(t) V_ij``, so the differentiated
model reads it through the weights ``w`` alone (docs/optimal-control.md 1).

Its ``target`` says what it replaces in the scenario:

* ``("velocity", motion, axis)``: component ``axis`` (0 = x) of a motion's velocity [length/time];
* ``("rate", reactions)``: the rate constant of the reactions with these indices (one field for
  all of them, as the pollination scenario's one ``k``).

A :class:`Constant` is one number: ``("k", reactions)`` a rate constant shared by the reactions,
``("D_act", motion)`` the controller's noise of a motion [length^2/time].
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["ControlField", "Constant", "Controls", "AXES", "apply_controls"]

AXES = ("x", "y", "z", "t")


def _weights_1d(coords: np.ndarray, q: np.ndarray, interpolation: str) -> np.ndarray:
    """Weights [len(q), n] of the n values of one axis at the points ``q`` (see the module)."""
    q = np.asarray(q, dtype=np.float64)
    if interpolation == "constant":
        n = len(coords) - 1
        j = np.clip(np.searchsorted(coords, q, side="right") - 1, 0, n - 1)
        w = np.zeros((q.size, n))
        w[np.arange(q.size), j] = 1.0
        return w
    n = len(coords)
    w = np.zeros((q.size, n))
    if n == 1:
        w[:, 0] = 1.0
        return w
    qc = np.clip(q, coords[0], coords[-1])
    j = np.clip(np.searchsorted(coords, qc, side="right") - 1, 0, n - 2)
    s = (qc - coords[j]) / (coords[j + 1] - coords[j])
    w[np.arange(q.size), j] = 1.0 - s
    w[np.arange(q.size), j + 1] += s
    return w


@dataclass(frozen=True, eq=False)
class ControlField:
    """A designed field (see the module docstring). ``values`` has one axis per entry of
    ``axes`` (in that order), ``lower``/``upper`` bound every value (scalars or arrays of the
    values' shape)."""

    target: tuple
    axes: tuple[str, ...]
    coords: tuple[np.ndarray, ...]
    values: np.ndarray
    interpolation: str = "constant"
    lower: float | np.ndarray = -np.inf
    upper: float | np.ndarray = np.inf
    name: str = ""

    def __post_init__(self):
        problems = []
        if self.interpolation not in ("constant", "linear"):
            problems.append(f"interpolation must be 'constant' or 'linear', got {self.interpolation!r}")
        if len(set(self.axes)) != len(self.axes) or any(a not in AXES for a in self.axes):
            problems.append(f"axes must be distinct names among {AXES}, got {self.axes}")
        elif list(self.axes) != sorted(self.axes, key=AXES.index):
            problems.append(f"axes must be in the order x, y, z, t, got {self.axes}")
        coords = tuple(np.asarray(c, dtype=np.float64) for c in self.coords)
        object.__setattr__(self, "coords", coords)
        values = np.asarray(self.values, dtype=np.float64)
        object.__setattr__(self, "values", values)
        if len(coords) != len(self.axes):
            problems.append(f"coords: give one array per axis ({len(self.axes)}), got {len(coords)}")
        else:
            extra = 1 if self.interpolation == "constant" else 0
            shape = tuple(len(c) - extra for c in coords)
            if values.shape != shape:
                problems.append(f"values: shape must be {shape} for these coords, got {values.shape}")
            for a, c in zip(self.axes, coords):
                if c.ndim != 1 or len(c) < 1 + extra or not np.all(np.isfinite(c)) or np.any(np.diff(c) <= 0):
                    problems.append(f"coords[{a}] must be finite and strictly increasing, got {c.tolist()}")
        if not np.all(np.isfinite(values)):
            problems.append("values must be finite")
        kind = self.target[0] if self.target else None
        if kind not in ("velocity", "rate"):
            problems.append(f"target must be ('velocity', motion, axis) or ('rate', reactions), got {self.target!r}")
        if problems:
            raise ValueError(f"control {self.label}: " + "; ".join(problems))

    @property
    def label(self) -> str:
        return self.name or ":".join(str(t) for t in self.target)

    @property
    def space_axes(self) -> tuple[str, ...]:
        return tuple(a for a in self.axes if a != "t")

    @property
    def n_space(self) -> int:
        return int(np.prod([self.values.shape[i] for i, a in enumerate(self.axes) if a != "t"]))

    @property
    def n_time(self) -> int:
        return self.values.shape[self.axes.index("t")] if "t" in self.axes else 1

    @property
    def size(self) -> int:
        return int(self.values.size)

    def matrix(self, values=None) -> np.ndarray:
        """The values as [n_space, n_time] (space axes in order, flattened C-wise)."""
        v = self.values if values is None else np.asarray(values).reshape(self.values.shape)
        if "t" in self.axes:
            v = np.moveaxis(v, self.axes.index("t"), -1)
        return v.reshape(self.n_space, self.n_time)

    def from_matrix(self, m) -> np.ndarray:
        """Inverse of :meth:`matrix`: an array of the values' shape."""
        space_shape = [self.values.shape[i] for i, a in enumerate(self.axes) if a != "t"]
        v = np.asarray(m).reshape(space_shape + ([self.n_time] if "t" in self.axes else []))
        if "t" in self.axes:
            v = np.moveaxis(v, -1, self.axes.index("t"))
        return v.reshape(self.values.shape)

    def space_weights(self, points: np.ndarray) -> np.ndarray:
        """Weights [n_points, n_space] at ``points`` [n, d] (x, y, z columns)."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        w = np.ones((points.shape[0], 1))
        for a, c in zip(self.axes, self.coords):
            if a == "t":
                continue
            col = AXES.index(a)
            if col >= points.shape[1]:
                raise ValueError(f"control {self.label}: axis {a!r} is not an axis of a {points.shape[1]}-D domain")
            wa = _weights_1d(c, points[:, col], self.interpolation)
            w = (w[:, :, None] * wa[:, None, :]).reshape(points.shape[0], -1)
        return w

    def time_weights(self, t) -> np.ndarray:
        """Weights [len(t), n_time] at the times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if "t" not in self.axes:
            return np.ones((t.size, 1))
        return _weights_1d(self.coords[self.axes.index("t")], t, self.interpolation)

    def __call__(self, points, t: float = 0.0, values=None) -> np.ndarray:
        """The field at ``points`` [n, d] and time ``t`` (numpy)."""
        return self.space_weights(points) @ self.matrix(values) @ self.time_weights(t)[0]

    def with_values(self, values) -> ControlField:
        return replace(self, values=np.asarray(values, dtype=np.float64).reshape(self.values.shape))

    def table(self):
        """The field as an :class:`adrswarm.tables.Table` that reads exactly the same values
        (``"constant"``: one node per cell at its lower edge; both rules clamp beyond the ends)."""
        from adrswarm.tables import Table

        nodes = tuple(c[:-1] if self.interpolation == "constant" else c for c in self.coords)
        return Table(self.axes, nodes, self.values, self.interpolation, "clamp")

    @classmethod
    def from_table(cls, target, table, lower=-np.inf, upper=np.inf, name: str = "") -> ControlField:
        """Every entry of ``table`` (a :class:`adrswarm.tables.Table` that clamps) as a control."""
        if table.outside != "clamp":
            raise ValueError(f"control {name or target}: the table must clamp beyond its ends (outside='clamp')")
        coords = []
        for c in table.coords:
            if table.interpolation == "constant":  # the last node's cell reaches past every point: any upper edge
                c = np.append(c, c[-1] + (c[-1] - c[-2] if len(c) > 1 else 1.0))
            coords.append(c)
        return cls(target, table.axes, tuple(coords), np.array(table.values), table.interpolation, lower, upper, name)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bound of every value, flattened like ``values.ravel()``."""
        lo = np.broadcast_to(np.asarray(self.lower, dtype=np.float64), self.values.shape).ravel()
        hi = np.broadcast_to(np.asarray(self.upper, dtype=np.float64), self.values.shape).ravel()
        return lo.copy(), hi.copy()


@dataclass(frozen=True, eq=False)
class Constant:
    """One designed number: ``("k", reactions)`` or ``("D_act", motion)`` (see the module)."""

    target: tuple
    value: float
    lower: float = -np.inf
    upper: float = np.inf
    name: str = ""

    def __post_init__(self):
        if not self.target or self.target[0] not in ("k", "D_act"):
            raise ValueError(
                f"constant {self.label}: target must be ('k', reactions) or ('D_act', motion), got {self.target!r}"
            )
        if not np.isfinite(self.value):
            raise ValueError(f"constant {self.label}: value must be finite, got {self.value!r}")

    @property
    def label(self) -> str:
        return self.name or ":".join(str(t) for t in self.target)

    @property
    def size(self) -> int:
        return 1

    @property
    def values(self) -> np.ndarray:
        return np.array([self.value], dtype=np.float64)

    def with_values(self, values) -> Constant:
        return replace(self, value=float(np.asarray(values).ravel()[0]))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([self.lower], dtype=np.float64), np.array([self.upper], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Controls:
    """An ordered set of controls and the flat vector of all their values (each control's values
    raveled C-wise, in order)."""

    items: tuple = field(default_factory=tuple)

    def __post_init__(self):
        object.__setattr__(self, "items", tuple(self.items))
        labels = [c.label for c in self.items]
        if len(set(labels)) != len(labels):
            raise ValueError(f"controls must have distinct names, got {labels}")

    @property
    def size(self) -> int:
        return int(sum(c.size for c in self.items))

    def slices(self) -> list[slice]:
        out, start = [], 0
        for c in self.items:
            out.append(slice(start, start + c.size))
            start += c.size
        return out

    def vector(self) -> np.ndarray:
        return np.concatenate([c.values.ravel() for c in self.items]) if self.items else np.zeros(0)

    def with_vector(self, p) -> Controls:
        p = np.asarray(p, dtype=np.float64)
        if p.shape != (self.size,):
            raise ValueError(f"the control vector must have shape ({self.size},), got {p.shape}")
        return Controls(tuple(c.with_values(p[s]) for c, s in zip(self.items, self.slices())))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.items:
            return np.zeros(0), np.zeros(0)
        lo, hi = zip(*(c.bounds() for c in self.items))
        return np.concatenate(lo), np.concatenate(hi)

    def names(self) -> list[str]:
        """One name per entry of the vector: ``label[i, j, ...]`` or ``label``."""
        out = []
        for c in self.items:
            if isinstance(c, Constant):
                out.append(c.label)
            else:
                out += [f"{c.label}[{', '.join(map(str, idx))}]" for idx in np.ndindex(c.values.shape)]
        return out


def _table_name(prefix: str, label: str) -> str:
    slug = "".join(ch if ch.isalnum() else "_" for ch in label).strip("_") or "field"
    return f"{prefix}_{slug}"


def apply_controls(scenario, controls: Controls, prefix: str = "design"):
    """A copy of ``scenario`` that runs the controls in every model: each field becomes an inline
    table ``<prefix>_<label>`` read by the velocity component or the rate constants it
    replaces, each constant its number. The copy is validated like any scenario."""
    from adrswarm.scenario import Scenario

    data = scenario.to_dict()
    tables = data.setdefault("tables", {})
    for c in controls.items:
        kind = c.target[0]
        if isinstance(c, ControlField):
            name = _table_name(prefix, c.label)
            t = c.table()
            spec = {
                "axes": list(t.axes),
                "values": t.values.tolist(),
                "interpolation": t.interpolation,
                "outside": "clamp",
            }
            spec.update({a: [float(v) for v in co] for a, co in zip(t.axes, t.coords)})
            tables[name] = spec
            if kind == "velocity":
                velocity = list(data["motions"][c.target[1]]["velocity"])
                velocity[int(c.target[2])] = name
                data["motions"][c.target[1]]["velocity"] = velocity
            else:
                for r in c.target[1]:
                    data["reactions"][int(r)]["k"] = name
        elif kind == "k":
            for r in c.target[1]:
                data["reactions"][int(r)]["k"] = float(c.value)
        else:
            data["motions"][c.target[1]]["D_act"] = float(c.value)
    return Scenario.from_dict(data)
