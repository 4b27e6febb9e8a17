"""The one probe: where and when a field given as an expression of x, y, z, t is sampled.

Validation (finite velocities, divergences and rates), the rate bounds, the policy's and the
design's speeds and the finite-volume plan's steps all read a field at the same places: a
lattice over the closed domain (its corners included) joined with the output cell centres
(every one on a small grid, an even selection along each axis on a large one, so the probe never
builds a large grid), at 257 times over the run and the output times (with ``every_step``, also
every step's start and middle for runs of up to 4096 steps). A field that does not read ``t`` is
read at ``t = 0`` only. Exact for uniform fields; for others, the largest sampled value is a
lower bound of the true maximum that a finer probe can only raise.

``scenario`` is anything with ``dim``, ``domain.lower/upper``, ``output.cells``, ``grid``,
``time`` and ``output_times()`` (a :class:`~adrswarm.scenario.Scenario`); a field is a callable
``f(points [n, d], t) -> [n]`` or ``[n, d]`` that tells whether it reads ``t``
(``Expression.variables()`` or ``VelocityField.is_time_dependent``).

A field that reads tables (:mod:`adrswarm.tables`) is also read at the tables' nodes inside the
domain and at their times in the run: interpolation stays between node values, so the extremes
of a table, alone or scaled, are among the probes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["points", "times", "first_nonfinite", "max_abs", "max_speed", "max_speed_per_axis"]

#: lattice points per axis, by dimension
PER_AXIS = {1: 257, 2: 65, 3: 17}
#: evenly spaced times over [0, t_end]
N_TIMES = 257
#: runs of at most this many steps are probed at every step's start and middle (``every_step``)
EVERY_STEP_UP_TO = 4096


def points(scenario, field=None) -> np.ndarray:
    """Where fields are read, float64 [n, d] [length]: the lattice over the closed domain joined
    with the output cell centres, and the nodes of the tables ``field`` reads (see the module
    docstring)."""
    d = scenario.dim
    per_axis = PER_AXIS[d]
    axes = []
    for a in range(d):
        lattice = np.linspace(scenario.domain.lower[a], scenario.domain.upper[a], per_axis)
        n = scenario.output.cells[a]
        picks = np.unique(np.linspace(0, n - 1, min(n, per_axis)).round().astype(np.int64))
        axes.append(np.union1d(lattice, scenario.grid.axis_centre(a, picks)))
    mesh = np.meshgrid(*axes, indexing="ij")
    lattice_points = np.stack([m.ravel() for m in mesh], axis=1)
    nodes = _table_nodes(scenario, field)
    return lattice_points if nodes is None else np.unique(np.vstack([lattice_points, nodes]), axis=0)


def _tables_of(field) -> dict:
    return field.tables() if field is not None and hasattr(field, "tables") else {}


def _table_nodes(scenario, field) -> np.ndarray | None:
    """The nodes [n, d] of the tables ``field`` reads that lie in the closed domain (a space axis
    a table lacks takes the domain's ends), or None when it reads none."""
    tables = _tables_of(field)
    if not any(set(t.axes) - {"t"} for t in tables.values()):
        return None
    lo, hi = scenario.domain.lower, scenario.domain.upper
    out = []
    for table in tables.values():
        axes = []
        for a in range(scenario.dim):
            name = "xyz"[a]
            c = table.coordinate(name) if name in table.axes else np.array([lo[a], hi[a]])
            axes.append(np.concatenate([[lo[a], hi[a]], c[(c >= lo[a]) & (c <= hi[a])]]))
        mesh = np.meshgrid(*axes, indexing="ij")
        out.append(np.stack([m.ravel() for m in mesh], axis=1))
    return np.vstack(out)


def _reads_t(field) -> bool:
    if hasattr(field, "is_time_dependent"):
        return bool(field.is_time_dependent)
    return "t" in field.variables()


def times(scenario, field=None, *, every_step: bool = False) -> np.ndarray:
    """When fields are read, float64 [n_t] [time], sorted: ``N_TIMES`` times over [0, t_end] and
    the output times (with ``every_step``, each step's start and middle for up to
    ``EVERY_STEP_UP_TO`` steps); only ``t = 0`` for a ``field`` that does not read t."""
    if field is not None and not _reads_t(field):
        return np.zeros(1)
    t_end, dt = scenario.time.t_end, scenario.time.dt
    extra = [scenario.output_times()]
    for table in _tables_of(field).values():
        if "t" in table.axes:
            c = table.coordinate("t")
            extra.append(c[(c >= 0.0) & (c <= t_end)])
    if every_step and scenario.time.n_steps <= EVERY_STEP_UP_TO:
        extra.append(dt * np.arange(0.0, scenario.time.n_steps + 0.5, 0.5))
    return np.unique(np.concatenate([np.linspace(0.0, t_end, N_TIMES), *extra]))


def first_nonfinite(field, pts: np.ndarray, ts) -> tuple[np.ndarray, float] | None:
    """The first probe point [d] and time where ``field`` is not finite, or None; an evaluation
    that raises (on some folded constants) counts as not finite at the first point."""
    for t in ts:
        try:
            values = field(pts, float(t))
        except (ArithmeticError, ValueError, TypeError, RecursionError):
            return pts[0], float(t)
        bad = np.flatnonzero(~np.all(np.isfinite(values.reshape(len(pts), -1)), axis=1))
        if len(bad):
            return pts[bad[0]], float(t)
    return None


def max_abs(scenario, field, shift=None) -> np.ndarray:
    """``max |f_a - shift_a(t)|`` per component of a vector field over the probe, float64 [d];
    ``shift(t)`` [d] (e.g. a moving frame's velocity) defaults to zero."""
    pts = points(scenario, field)
    out = np.zeros(scenario.dim)
    for t in times(scenario, field):
        values = field(pts, float(t))
        if shift is not None:
            values = values - shift(float(t))
        out = np.maximum(out, np.max(np.abs(values), axis=0))
    return out


def max_speed(scenario, motion) -> float:
    """``max |v|`` of a motion over the domain and the run [length/time]: exact for a uniform steady
    field, the largest value on the probe otherwise."""
    field = motion.field
    if field.is_uniform and not field.is_time_dependent:
        return float(np.linalg.norm(field.vector))
    pts = points(scenario, field)
    return float(max(np.linalg.norm(field(pts, t), axis=1).max() for t in times(scenario, field)))


def max_speed_per_axis(scenario, fields) -> np.ndarray:
    """``max |v_a|`` per axis over several velocity fields, the domain and the run, float64 [d]."""
    speeds = np.zeros(scenario.dim)
    for field in fields:
        speeds = np.maximum(speeds, max_abs(scenario, field))
    return speeds
