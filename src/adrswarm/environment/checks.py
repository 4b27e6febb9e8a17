r"""A scenario's environment: built from its ``obstacles``, ``outline`` and ``map``, and checked.

:func:`build_environment` turns the specs into an :class:`~adrswarm.environment.walls.Environment`
(reading the map); :func:`environment_problems` lists, one line each, every rule they break:
shapes of the wrong dimension, broken polygons, an unreadable or inconsistent map, periodic sides
(a wrapped robot could land in an obstacle), an outline outside the domain, a field without a
free output cell and an initial region with no free output cell. Both read only the scenario's
plain fields, so the Scenario calls them during its own validation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from adrswarm.environment.occupancy import MapError, read_map
from adrswarm.environment.shapes import (
    DiscObstacle,
    PolygonObstacle,
    PrismObstacle,
    RectangleObstacle,
    polygon_problems,
)
from adrswarm.environment.walls import Environment

__all__ = ["build_environment", "environment_problems", "has_environment"]

_SHAPES_BY_DIM = {2: "rectangle, disc, polygon", 3: "rectangle (a box), prism"}


def has_environment(s) -> bool:
    """The scenario states obstacles, an outline or a map."""
    return bool(s.obstacles) or s.outline is not None or s.map is not None


def build_environment(s) -> Environment:
    """The scenario's Environment (an empty one without obstacles, outline or map); raises
    :class:`MapError` when the map cannot be read."""
    occupancy = read_map(Path(s.map.file)) if s.map is not None else None
    bounds = s.domain.boundaries()
    return Environment(
        s.domain.dim,
        tuple(float(v) for v in s.domain.lower),
        tuple(float(v) for v in s.domain.upper),
        obstacles=tuple(s.obstacles),
        outline=s.outline,
        occupancy=occupancy,
        map_kind=s.map.kind if s.map is not None else "reflecting",
        box_reflecting=tuple((lo == "reflecting", hi == "reflecting") for lo, hi in bounds),
    )


def _shape_problems(where: str, ob, d: int) -> list[str]:
    if isinstance(ob, RectangleObstacle):
        if len(ob.lower) != d or len(ob.upper) != d:
            return [f"{where}.lower and .upper need {d} coordinates each, got {len(ob.lower)} and {len(ob.upper)}"]
        if np.any(np.asarray(ob.lower) >= np.asarray(ob.upper)):
            return [f"{where}.lower must be < upper on every axis, got {list(ob.lower)} and {list(ob.upper)}"]
        return []
    if isinstance(ob, DiscObstacle) and d != 2:
        return [f"{where}: a disc obstacle is 2-D; in 3-D use {_SHAPES_BY_DIM[3]}"]
    if isinstance(ob, PolygonObstacle) and d != 2:
        return [f'{where}: a polygon obstacle is 2-D; in 3-D extrude it as shape = "prism" with z = [z0, z1]']
    if isinstance(ob, PrismObstacle):
        if d != 3:
            return [f"{where}: a prism is 3-D; in 2-D use {_SHAPES_BY_DIM[2]}"]
        if not ob.z[0] < ob.z[1]:
            return [f"{where}.z must be [z0, z1] with z0 < z1, got {list(ob.z)}"]
    if isinstance(ob, (PolygonObstacle, PrismObstacle)):
        return polygon_problems(where, ob.vertices)
    return []


def environment_problems(s) -> list[str]:
    """Every rule the scenario's obstacles, outline and map break (empty when they are fine or
    absent); call only once the domain and output grid are valid."""
    if not has_environment(s):
        return []
    d = s.domain.dim
    if d == 1:
        return ["obstacles, outline and map need a 2-D or 3-D domain (in 1-D, shrink the domain instead)"]
    p: list[str] = []
    for i, ob in enumerate(s.obstacles):
        p += _shape_problems(f"obstacles[{i}]", ob, d)
    lower, upper = np.asarray(s.domain.lower, dtype=float), np.asarray(s.domain.upper, dtype=float)
    if s.outline is not None:
        if d != 2:
            p.append("outline is a 2-D polygon; in 3-D describe the walls as obstacles")
        else:
            p += polygon_problems("outline", s.outline.vertices)
            lo, hi = s.outline.bounds()
            tol = 1e-9 * (upper[:2] - lower[:2])
            if np.any(lo < lower[:2] - tol) or np.any(hi > upper[:2] + tol):
                p.append(f"outline reaches outside the domain {list(s.domain.lower)} .. {list(s.domain.upper)}")
    if s.map is not None and d != 2:
        p.append("map: an occupancy map is 2-D; the domain is 3-D")
    if any("periodic" in pair for pair in s.domain.boundaries()):
        p.append("domain.boundary: periodic sides cannot be combined with obstacles, an outline or a map")
    if p:
        return p
    try:
        env = build_environment(s)
    except MapError as exc:
        return [str(exc)]
    centres = s.grid.centers()
    free = ~env.blocked(centres)
    if not free.any():
        return [
            "the field has no free output cell: every cell centre lies in an obstacle, outside the outline "
            "or in a wall of the map"
        ]
    for i, ic in enumerate(s.initial):
        if any(len(r.lower if hasattr(r, "lower") else r.center) != d for r in ic.regions):
            continue  # reported with the initial conditions
        inside = ic.contains(centres)
        if inside.any() and not (inside & free).any():
            p.append(
                f"initial[{i}].region lies entirely inside obstacles (no free output cell centre in it), so its "
                f"{ic.species} has nowhere to start"
            )
    return p
