"""Obstacles, the field outline and an occupancy map drawn over a Result's 2-D fields."""

from __future__ import annotations

import tomllib

import numpy as np
import xarray as xr
from matplotlib.patches import Circle, Polygon, Rectangle
from pydantic import TypeAdapter

from adrswarm.environment import DiscObstacle, MapError, Obstacle, Outline, PolygonObstacle, PrismObstacle, read_map
from adrswarm.plot.common import z_index

__all__ = ["draw_environment"]

_OBSTACLES = TypeAdapter(list[Obstacle])
_FILL = {
    "reflecting": dict(facecolor="0.55", edgecolor="k"),
    "absorbing": dict(facecolor="0.2", edgecolor="r", hatch="xx"),
}


def _specs(ds: xr.Dataset):
    """(obstacles, outline, map table) of the scenario a Result records; empty without."""
    text = ds.attrs.get("scenario_toml")
    if not text:
        return [], None, None
    data = tomllib.loads(text)
    outline = Outline(**data["outline"]) if "outline" in data else None
    return _OBSTACLES.validate_python(data.get("obstacles", [])), outline, data.get("map")


def draw_environment(ax, ds: xr.Dataset, z: float | None = None) -> int:
    """Draw on ``ax`` the obstacles (grey; absorbing ones dark, hatched, red-edged), the outline
    (a black line) and the map's blocked pixels (grey) of the scenario of Result ``ds``; prisms
    and 3-D boxes as their footprint where they cut the slice ``z`` [length]. Returns the number
    of shapes drawn (0 without obstacles)."""
    obstacles, outline, map_table = _specs(ds)
    if "z" in ds.coords:  # the slice drawn (the middle cell by default)
        z = float(ds["z"].values[z_index(ds, z)])
    drawn = 0
    for ob in obstacles:
        style = dict(_FILL[ob.kind], linewidth=0.8, alpha=0.85, zorder=3)
        if isinstance(ob, PrismObstacle) or (hasattr(ob, "lower") and len(ob.lower) == 3):
            lo = ob.z[0] if isinstance(ob, PrismObstacle) else ob.lower[2]
            hi = ob.z[1] if isinstance(ob, PrismObstacle) else ob.upper[2]
            if z is not None and not lo <= z < hi:
                continue
        if isinstance(ob, DiscObstacle):
            patch = Circle(ob.center, ob.radius, **style)
        elif isinstance(ob, (PolygonObstacle, PrismObstacle)):
            patch = Polygon(np.asarray(ob.vertices), closed=True, **style)
        else:
            (x0, y0), (x1, y1) = ob.lower[:2], ob.upper[:2]
            patch = Rectangle((x0, y0), x1 - x0, y1 - y0, **style)
        ax.add_patch(patch)
        drawn += 1
    if outline is not None:
        colour = "r" if outline.kind == "absorbing" else "k"
        ax.add_patch(
            Polygon(np.asarray(outline.vertices), closed=True, fill=False, edgecolor=colour, linewidth=1.2, zorder=3)
        )
        drawn += 1
    if map_table is not None:
        try:
            occupancy = read_map(map_table["file"])
        except (MapError, KeyError, TypeError):
            return drawn  # a Result whose map file moved is still drawn, without its walls
        lo, hi = occupancy.lower, occupancy.upper
        shade = np.where(occupancy.blocked, 0.45, np.nan)
        ax.imshow(
            shade,
            origin="lower",
            extent=(lo[0], hi[0], lo[1], hi[1]),
            cmap="gray",
            vmin=0,
            vmax=1,
            alpha=0.8,
            interpolation="nearest",
            zorder=3,
        )
        drawn += 1
    return drawn
