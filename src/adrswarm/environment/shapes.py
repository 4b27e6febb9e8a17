r"""Obstacles and the field outline as data, and the plane geometry they need.

A scenario's ``obstacles`` are rectangles, discs and polygons in 2-D, boxes (a 3-D
``rectangle``) and prisms (a polygon extruded over ``z = [z0, z1]``) in 3-D; each is
``reflecting`` (the default: robots bounce off it, no mass crosses it) or ``absorbing`` (robots
that hit it stop there and are counted with those that left). ``outline`` is a polygon that
bounds the field inside the domain box: outside it is blocked like an obstacle of its kind.

Membership follows ``adrswarm.geometry``: a rectangle holds ``lower <= q < upper``, a disc
``|q - c| < r``; a polygon holds the points strictly inside it by the even-odd rule (a point on
an edge counts as inside or outside as the rounding of the ray test decides; robots are kept a
rounding distance off every edge, docs/model.md 14).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from adrswarm.options.types import Real

__all__ = [
    "WallKind",
    "RectangleObstacle",
    "DiscObstacle",
    "PolygonObstacle",
    "PrismObstacle",
    "Obstacle",
    "Outline",
    "polygon_problems",
    "signed_area",
    "in_polygon",
]

WallKind = Literal["reflecting", "absorbing"]
_MAX_VERTICES = 100_000  # keeps the O(n^2) self-intersection check of one polygon bounded


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RectangleObstacle(_Spec):
    """A half-open box ``[lower, upper)``: a rectangle in 2-D, a box in 3-D [length]."""

    shape: Literal["rectangle"] = "rectangle"
    lower: tuple[Real, ...] = Field(min_length=2, max_length=3)
    upper: tuple[Real, ...] = Field(min_length=2, max_length=3)
    kind: WallKind = "reflecting"

    def contains(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(points)
        return np.all((p >= np.asarray(self.lower)) & (p < np.asarray(self.upper)), axis=1)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.lower, dtype=float), np.asarray(self.upper, dtype=float)


class DiscObstacle(_Spec):
    """An open disc ``|q - center| < radius`` (2-D only) [length]."""

    shape: Literal["disc"] = "disc"
    center: tuple[Real, ...] = Field(min_length=2, max_length=2)
    radius: Real = Field(gt=0)
    kind: WallKind = "reflecting"

    def contains(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(points)
        return np.sum((p - np.asarray(self.center)) ** 2, axis=1) < self.radius**2

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center, dtype=float)
        return c - self.radius, c + self.radius


class _Polygonal(_Spec):
    """A simple polygon ``vertices`` [n >= 3, 2], either orientation [length]; ``contains``
    holds its inside (even-odd rule)."""

    vertices: tuple[tuple[Real, Real], ...] = Field(min_length=3, max_length=_MAX_VERTICES)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return in_polygon(np.atleast_2d(points)[:, :2], np.asarray(self.vertices, dtype=float))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        v = np.asarray(self.vertices, dtype=float)
        return v.min(axis=0), v.max(axis=0)


class PolygonObstacle(_Polygonal):
    """A simple polygon obstacle (2-D)."""

    shape: Literal["polygon"] = "polygon"
    kind: WallKind = "reflecting"


class PrismObstacle(_Spec):
    """A simple polygon ``vertices`` [n, 2] extruded over ``z0 <= z < z1`` (3-D) [length]."""

    shape: Literal["prism"] = "prism"
    vertices: tuple[tuple[Real, Real], ...] = Field(min_length=3, max_length=_MAX_VERTICES)
    z: tuple[Real, Real]
    kind: WallKind = "reflecting"

    def contains(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(points)
        inside = (p[:, 2] >= self.z[0]) & (p[:, 2] < self.z[1])
        return inside & in_polygon(p[:, :2], np.asarray(self.vertices, dtype=float))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        v = np.asarray(self.vertices, dtype=float)
        return np.append(v.min(axis=0), self.z[0]), np.append(v.max(axis=0), self.z[1])


Obstacle = Annotated[RectangleObstacle | DiscObstacle | PolygonObstacle | PrismObstacle, Field(discriminator="shape")]


class Outline(_Polygonal):
    """The field's border: a simple polygon inside the domain box (2-D); ``contains`` holds the
    field, and outside it is blocked, reflecting (default) or absorbing like an obstacle."""

    kind: WallKind = "reflecting"


# --------------------------------------------------------------------------- plane geometry
def signed_area(vertices: np.ndarray) -> float:
    """Shoelace area of a closed polygon [n, 2]: positive when counter-clockwise [length^2]."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def in_polygon(points: np.ndarray, vertices: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Even-odd rule: bool [n] for points [n, 2] strictly inside the polygon [m, 2]."""
    points = np.asarray(points, dtype=float)
    a = vertices
    b = np.roll(vertices, -1, axis=0)
    out = np.zeros(len(points), dtype=bool)
    for lo in range(0, len(points), chunk):
        px = points[lo : lo + chunk, 0:1]
        py = points[lo : lo + chunk, 1:2]
        straddles = (a[:, 1] > py) != (b[:, 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        out[lo : lo + chunk] = np.count_nonzero(straddles & (px < x_cross), axis=1) % 2 == 1
    return out


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def polygon_problems(where: str, vertices) -> list[str]:
    """Why ``vertices`` [n, 2] is not a simple polygon: repeated vertices, zero area, or two
    edges that cross or touch (other than neighbours at their shared vertex)."""
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    nxt = np.roll(v, -1, axis=0)
    span = float(np.max(np.ptp(v, axis=0))) if n else 0.0
    lengths = np.hypot(*(nxt - v).T)
    if span == 0.0 or np.any(lengths <= 1e-12 * span):
        i = int(np.argmax(lengths <= 1e-12 * span))
        return [f"{where}.vertices is degenerate: vertex {i} repeats vertex {(i + 1) % n} ({_pt(v[i])})"]
    # every pair of edges (i, j), i < j; neighbours share a vertex and must not overlap
    i, j = np.triu_indices(n, 1)
    a, b, c, e = v[i], nxt[i], v[j], nxt[j]
    d1, d2 = _cross(a, b, c), _cross(a, b, e)
    d3, d4 = _cross(c, e, a), _cross(c, e, b)
    tol = 1e-12 * span * span
    proper = (((d1 > tol) & (d2 < -tol)) | ((d1 < -tol) & (d2 > tol))) & (
        ((d3 > tol) & (d4 < -tol)) | ((d3 < -tol) & (d4 > tol))
    )
    neighbour = (j == i + 1) | ((i == 0) & (j == n - 1))
    touch = np.zeros_like(proper)
    for p, q, r, dd in ((a, b, c, d1), (a, b, e, d2), (c, e, a, d3), (c, e, b, d4)):
        on = (np.abs(dd) <= tol) & _on_segment(p, q, r)
        touch |= on
    # neighbours touch at their shared vertex; they are bad only if they fold back onto each other
    shared_ok = neighbour & ~_folds(a, b, c, e, i, j, n, tol)
    bad = proper | (touch & ~shared_ok)
    if not np.any(proper) and abs(signed_area(v)) <= 1e-12 * span * span:
        return [f"{where}.vertices is degenerate: the polygon has zero area"]
    if np.any(bad):
        k = int(np.argmax(bad))
        return [
            f"{where}.vertices is self-intersecting: edge {i[k]} ({_pt(a[k])} - {_pt(b[k])}) meets "
            f"edge {j[k]} ({_pt(c[k])} - {_pt(e[k])})"
        ]
    if abs(signed_area(v)) <= 1e-12 * span * span:
        return [f"{where}.vertices is degenerate: the polygon has zero area"]
    return []


def _on_segment(p, q, r):
    """r lies within the bounding box of segment p-q (used once r is collinear with it)."""
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    return np.all((r >= lo) & (r <= hi), axis=-1)


def _folds(a, b, c, e, i, j, n, tol):
    """Neighbouring edges that overlap along a line (the polygon doubles back on itself)."""
    # consecutive i -> j = i + 1 share b == c; the closing pair (0, n-1) shares a == e
    first = j == i + 1
    u = np.where(first[:, None], a - b, b - a)
    w = np.where(first[:, None], e - c, c - e)
    collinear = np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]) <= tol
    return collinear & (np.sum(u * w, axis=1) > 0)


def _pt(p) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in p) + ")"
