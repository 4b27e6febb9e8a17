r"""A scenario's environment assembled: which points are blocked, and the walls robots meet.

:class:`Environment` gathers the obstacles, the outline and the occupancy map of a scenario (all
optional) over its domain box. ``blocked_kind(points)`` tells every model where robots and mass
may be (0 free, REFLECT or ABSORB blocked; where an absorbing and a reflecting obstacle overlap
the point is absorbing); ``walls(...)`` gives the micro model's 2-D segments and circles with
their cell list (:mod:`adrswarm.environment.compiled`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from adrswarm.environment.arrays import ABSORB, REFLECT, Walls
from adrswarm.environment.occupancy import OccupancyMap
from adrswarm.environment.shapes import (
    DiscObstacle,
    Outline,
    PolygonObstacle,
    RectangleObstacle,
    signed_area,
)

__all__ = ["Environment", "REFLECT", "ABSORB"]

_CODE = {"reflecting": REFLECT, "absorbing": ABSORB}
MAX_WALL_CELLS = 1 << 20  # cells of the walls' cell list (8 MB of starts)


@dataclass(frozen=True, eq=False)  # compared by identity: it holds arrays and a cache
class Environment:
    """Obstacles, outline and map over the box ``lower .. upper`` [length] of ``dim`` axes;
    ``box_reflecting`` bool [d, 2] marks the box's reflecting sides (walls too, once there are
    walls, so a fold at the box never lands inside an obstacle that touches it)."""

    dim: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    obstacles: tuple = ()
    outline: Outline | None = None
    occupancy: OccupancyMap | None = None
    map_kind: str = "reflecting"
    box_reflecting: tuple = field(default=())
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def empty(self) -> bool:
        return not self.obstacles and self.outline is None and self.occupancy is None

    def blocked_kind(self, points: np.ndarray) -> np.ndarray:
        """int8 [n]: 0 where points [n, d] are free, else the blocking wall kind (ABSORB wins)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        out = np.zeros(len(p), dtype=np.int8)
        parts = [(ob.contains(p), _CODE[ob.kind]) for ob in self.obstacles]
        if self.outline is not None:
            parts.append((~self.outline.contains(p), _CODE[self.outline.kind]))
        if self.occupancy is not None:
            parts.append((self.occupancy.contains(p), _CODE[self.map_kind]))
        for mask, code in parts:
            np.maximum(out, np.where(mask, np.int8(code), np.int8(0)), out=out)
        return out

    def free_centres(self, grid) -> np.ndarray:
        """bool [n_cells] (x fastest), read-only: the cells of ``grid`` whose centre is free."""
        key = ("free", grid)
        if key not in self._cache:
            mask = ~self.blocked(grid.centers())
            mask.flags.writeable = False
            self._cache[key] = mask
        return self._cache[key]

    def blocked(self, points: np.ndarray) -> np.ndarray:
        """bool [n]: points [n, d] inside an obstacle, outside the outline or in a map's wall."""
        return self.blocked_kind(points) > 0

    # ------------------------------------------------------------------ the micro model's walls
    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(seg [n, 4] as (x0, y0, x1, y1) with the free side on the left, seg kind int8 [n],
        disc [m, 3], disc kind int8 [m])`` of a 2-D environment."""
        segs, kinds, discs, dkinds = [], [], [], []

        def add_polygon(vertices, free_inside, code):
            v = np.asarray(vertices, dtype=np.float64)
            ccw = signed_area(v) > 0
            if ccw != free_inside:  # free on the left: CCW around free space, CW around a hole
                v = v[::-1]
            nxt = np.roll(v, -1, axis=0)
            segs.append(np.hstack([v, nxt]))
            kinds.append(np.full(len(v), code, dtype=np.int8))

        for ob in self.obstacles:
            code = _CODE[ob.kind]
            if isinstance(ob, DiscObstacle):
                discs.append((*ob.center, ob.radius))
                dkinds.append(code)
            elif isinstance(ob, RectangleObstacle):
                (x0, y0), (x1, y1) = ob.lower[:2], ob.upper[:2]
                add_polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], False, code)
            elif isinstance(ob, PolygonObstacle):
                add_polygon(ob.vertices, False, code)
            else:
                raise ValueError(f"{type(ob).__name__} obstacles are 3-D; the wall segments are 2-D")
        if self.outline is not None:
            add_polygon(self.outline.vertices, True, _CODE[self.outline.kind])
        if self.occupancy is not None:
            e = self.occupancy.edges()
            segs.append(e)
            kinds.append(np.full(len(e), _CODE[self.map_kind], dtype=np.int8))
        if (segs or discs) and self.box_reflecting:
            (x0, y0), (x1, y1) = self.lower, self.upper
            sides = [((x0, y1), (x0, y0)), ((x1, y0), (x1, y1)), ((x0, y0), (x1, y0)), ((x1, y1), (x0, y1))]
            for (axis, end), (a, b) in zip([(0, 0), (0, 1), (1, 0), (1, 1)], sides):
                if self.box_reflecting[axis][end]:
                    segs.append(np.array([[*a, *b]], dtype=np.float64))
                    kinds.append(np.array([REFLECT], dtype=np.int8))
        seg = np.vstack(segs) if segs else np.zeros((0, 4))
        disc = np.asarray(discs, dtype=np.float64).reshape(-1, 3)
        kind = np.concatenate(kinds) if kinds else np.zeros(0, dtype=np.int8)
        return seg, kind, disc, np.asarray(dkinds, dtype=np.int8)

    def walls(self, step_length: float = 0.0) -> Walls | None:
        """The micro kernel's :class:`Walls`, binned in cells of a quarter of the median wall length
        (a disc's radius counts as its length), but at least two typical steps ``step_length``
        [length] and at most ``MAX_WALL_CELLS`` cells: a robot away from every wall then finds
        its cells empty and tests no wall at all. None without obstacles (no wall code is compiled)."""
        if self.empty or self.dim != 2:
            return None
        seg, kind, disc, dkind = self.segments()
        lo, hi = np.asarray(self.lower, dtype=np.float64), np.asarray(self.upper, dtype=np.float64)
        span = hi - lo
        n_items = len(seg) + len(disc)
        lengths = np.concatenate([np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]), disc[:, 2]])
        size = max(
            0.25 * float(np.median(lengths)), 2.0 * float(step_length), math.sqrt(span[0] * span[1] / MAX_WALL_CELLS)
        )
        shape = np.maximum(np.ceil(span / size).astype(np.int64), 1)
        inv = 1.0 / size
        eps = 1e-9 * float(span.max())
        # bounding boxes of every wall, widened by eps against rounding at cell borders
        box_lo = np.vstack([np.minimum(seg[:, :2], seg[:, 2:]), disc[:, :2] - disc[:, 2:3]])
        box_hi = np.vstack([np.maximum(seg[:, :2], seg[:, 2:]), disc[:, :2] + disc[:, 2:3]])
        c_lo = np.clip(np.floor((box_lo - eps - lo) * inv).astype(np.int64), 0, shape - 1)
        c_hi = np.clip(np.floor((box_hi + eps - lo) * inv).astype(np.int64), 0, shape - 1)
        cells, items = [], []
        for w in range(n_items):
            ix, iy = np.meshgrid(np.arange(c_lo[w, 0], c_hi[w, 0] + 1), np.arange(c_lo[w, 1], c_hi[w, 1] + 1))
            flat = (iy * shape[0] + ix).ravel()
            cells.append(flat)
            items.append(np.full(len(flat), w, dtype=np.int32))
        cells = np.concatenate(cells)
        items = np.concatenate(items)
        order = np.lexsort((items, cells))  # by cell, walls in increasing index within a cell
        starts = np.zeros(int(shape.prod()) + 1, dtype=np.int64)
        np.add.at(starts, cells + 1, 1)
        e = seg[:, 2:] - seg[:, :2]
        has = (np.diff(np.cumsum(starts)) > 0).reshape(shape[1], shape[0])
        near = np.pad(has, 1)
        near = np.max(
            [
                near[1 + dy : near.shape[0] - 1 + dy, 1 + dx : near.shape[1] - 1 + dx]
                for dy in (-1, 0, 1)
                for dx in (-1, 0, 1)
            ],
            axis=0,
        )
        return Walls(
            wall_seg=np.ascontiguousarray(np.hstack([seg[:, :2], e])),
            wall_inv2=1.0 / np.sum(e * e, axis=1),
            wall_disc=np.ascontiguousarray(disc),
            wall_kind=np.concatenate([kind, dkind]).astype(np.int8),
            wall_lower=lo,
            wall_inv=float(inv),
            wall_shape=shape,
            wall_starts=np.cumsum(starts),
            wall_items=np.ascontiguousarray(items[order]),
            wall_near=np.ascontiguousarray(near.ravel().astype(np.uint8)),
            wall_eps=eps,
        )


def resample_free(points: np.ndarray, grid, env: Environment, key: int) -> None:
    """Move, in place, every point [n, d] that lies in an obstacle to a uniform point of the
    free part of its own output cell of ``grid`` (rejection; seeded by ``key``, so placement is
    reproducible). A cell holds points only if its centre is free, so its free part is not empty."""
    bad = np.flatnonzero(env.blocked(points)) if len(points) else np.zeros(0, dtype=np.int64)
    if not len(bad):
        return
    spacing = grid.spacing
    corner = np.asarray(grid.lower) + spacing * np.floor((points[bad] - np.asarray(grid.lower)) / spacing)
    rng = np.random.default_rng([int(key) & (2**63 - 1), 0x0B57AC1E])
    for _ in range(10_000):
        trial = corner + spacing * rng.uniform(size=corner.shape)
        ok = ~env.blocked(trial)
        points[bad[ok]] = trial[ok]
        bad, corner = bad[~ok], corner[~ok]
        if not len(bad):
            return
    raise ValueError(f"{len(bad)} elements found no free point in their output cell")
