r"""The numba code of obstacles: a robot's step reflected off walls (2-D and 3-D).

Kernel contract
---------------
Walls (:class:`adrswarm.environment.arrays.Walls`) are straight segments and circles, each with the free side known:
``wall_seg`` float64 [n_seg, 4] = (a_x, a_y, e_x, e_y) from vertex ``a`` along ``e = b - a`` with
the free side on the left, ``wall_inv2`` [n_seg] = 1 / |e|^2; ``wall_disc`` float64 [n_disc, 3]
= (c_x, c_y, r), free outside. ``wall_kind`` int8 [n_seg + n_disc] is REFLECT or ABSORB per wall (segments
first). They are binned once in a uniform cell list (``wall_lower`` [2], ``wall_inv`` (1 / cell
size), ``wall_shape`` int64 [2] (nx, ny); the walls of flat cell c are
``wall_items[wall_starts[c]:wall_starts[c + 1]]``, each wall in every cell its bounding box
touches); ``wall_near`` uint8 [n_cells] flags the cells that have a wall in their 3 x 3
neighbourhood.

In 3-D (boxes and prisms) a segment is a vertical face over ``wall_zr[w]`` = (z0, z1) (in 2-D
every face spans all z), and ``wall_cap`` float64 [n_cap, 2] = (z, side) are the horizontal
faces: the plane z bounded by polygon ``wall_cap_poly[c]`` (vertices ``wall_poly[wall_poly_start[p]:
wall_poly_start[p + 1]]`` [., 2]), free above for side +1 and below for -1; the cell list (over
x and y only) lists caps after the segments and discs, and ``wall_kind`` too. The caps with
polygon -1 come first and are whole planes (the domain box's reflecting z sides, once there are
walls): they are not in the cell list, every flight is tested against them.

:func:`flight` takes a robot from p to q as a straight flight: the first wall the segment
p-q crosses from its free side is hit (:func:`first_hit`, one search for both dimensions: its
``zr`` argument is None in 2-D, so the z test and the caps are not compiled there); a reflecting
wall mirrors the rest of the flight about the wall's tangent at the hit point (specular
reflection) and the flight goes on from there, up to ``MAX_BOUNCES`` walls in one step; an
absorbing wall stops the robot at the hit point, ``wall_eps`` [length] off the wall on its free
side. It reads only its arguments: the same on any thread. :func:`wall_step` (2-D, ``(x, y,
absorbed)``, inlined) and :func:`wall_step3` (3-D, ``(x, y, z, absorbed)``, a call) wrap it.
"""

from __future__ import annotations

import math

import numpy as np

from adrswarm._jit import jit
from adrswarm.environment.arrays import ABSORB

MAX_BOUNCES = 64
_S_TOL = 1e-9  # a hit within this fraction past a segment's end counts (no leaks at vertices)


@jit(inline=True)
def _cell(x, lo, inv, n):
    return min(max(int(math.floor((x - lo) * inv)), 0), n - 1)


@jit(inline=True)
def first_hit(walls, px, py, pz, qx, qy, qz, zr):
    """``(t, wall, nx, ny, nz)``: the first wall crossed by p -> q from its free side, at
    p + t (q - p), with its unit normal n pointing to the free side; wall -1 if none. ``zr`` is
    None in 2-D (pz, qz ignored: no z test and no cap is compiled) or ``walls.wall_zr`` in 3-D:
    a vertical face counts over its z range widened by ``wall_eps`` (so that a flight through a
    top edge meets the side face if the cap's polygon test misses it by rounding), and the caps
    are tested too (the whole planes by every flight)."""
    seg, inv2, disc = walls.wall_seg, walls.wall_inv2, walls.wall_disc
    n_seg = seg.shape[0]
    n_flat = n_seg + disc.shape[0]
    lo, inv, shape = walls.wall_lower, walls.wall_inv, walls.wall_shape
    starts, items = walls.wall_starts, walls.wall_items
    ix0 = _cell(min(px, qx), lo[0], inv, shape[0])
    ix1 = _cell(max(px, qx), lo[0], inv, shape[0])
    iy0 = _cell(min(py, qy), lo[1], inv, shape[1])
    iy1 = _cell(max(py, qy), lo[1], inv, shape[1])
    dx, dy, dz = qx - px, qy - py, qz - pz
    best_t, best, bnx, bny, bnz = 2.0, -1, 0.0, 0.0, 0.0
    if zr is not None:
        cap = walls.wall_cap
        for j in range(cap.shape[0]):  # the whole planes
            if walls.wall_cap_poly[j] >= 0:
                break
            zc, side = cap[j, 0], cap[j, 1]
            fp, fq = side * (pz - zc), side * (qz - zc)
            if fp >= 0.0 and fq < 0.0:
                t = fp / (fp - fq)
                if t < best_t:
                    best_t, best, bnx, bny, bnz = t, n_flat + j, 0.0, 0.0, side
    for iy in range(iy0, iy1 + 1):
        for ix in range(ix0, ix1 + 1):
            c = iy * shape[0] + ix
            for k in range(starts[c], starts[c + 1]):
                w = items[k]
                if w < n_seg:
                    ax, ay, ex, ey = seg[w, 0], seg[w, 1], seg[w, 2], seg[w, 3]
                    dp = ex * (py - ay) - ey * (px - ax)
                    dq = ex * (qy - ay) - ey * (qx - ax)
                    if dp < 0.0 or dq >= 0.0:
                        continue
                    t = dp / (dp - dq)
                    if t >= best_t:
                        continue
                    s = ((px + t * dx - ax) * ex + (py + t * dy - ay) * ey) * inv2[w]
                    if s < -_S_TOL or s > 1.0 + _S_TOL:
                        continue
                    if zr is not None:
                        hz = pz + t * dz
                        if hz < zr[w, 0] - walls.wall_eps or hz > zr[w, 1] + walls.wall_eps:
                            continue
                    scale = math.sqrt(inv2[w])
                    best_t, best, bnx, bny, bnz = t, w, -ey * scale, ex * scale, 0.0
                elif w < n_flat:
                    j = w - n_seg
                    cx, cy, r = disc[j, 0], disc[j, 1], disc[j, 2]
                    fx, fy = px - cx, py - cy
                    a = dx * dx + dy * dy
                    b = fx * dx + fy * dy
                    cc = fx * fx + fy * fy - r * r
                    if b >= 0.0 or a == 0.0:
                        continue  # moving away from the centre: cannot enter
                    if cc < 0.0:
                        t = 0.0  # started a rounding error inside: stopped where it is
                    else:
                        disc2 = b * b - a * cc
                        if disc2 < 0.0:
                            continue
                        t = (-b - math.sqrt(disc2)) / a
                    if t > 1.0 or t >= best_t:
                        continue
                    hx, hy = fx + t * dx, fy + t * dy
                    norm = math.sqrt(hx * hx + hy * hy)
                    if norm == 0.0:
                        continue
                    best_t, best, bnx, bny, bnz = t, w, hx / norm, hy / norm, 0.0
                elif zr is not None:
                    j = w - n_flat
                    zc, side = walls.wall_cap[j, 0], walls.wall_cap[j, 1]
                    fp, fq = side * (pz - zc), side * (qz - zc)
                    if fp < 0.0 or fq >= 0.0:
                        continue
                    t = fp / (fp - fq)
                    if t >= best_t:
                        continue
                    p = walls.wall_cap_poly[j]
                    ps = walls.wall_poly_start
                    if not _in_poly(walls.wall_poly, ps[p], ps[p + 1], px + t * dx, py + t * dy):
                        continue
                    best_t, best, bnx, bny, bnz = t, w, 0.0, 0.0, side
    return best_t, best, bnx, bny, bnz


@jit(inline=True)
def near_walls(walls, px, py, qx, qy):
    """Whether the flight p -> q may meet a wall: a flight shorter than a cell on both axes stays
    in the 3 x 3 cells around p's, so p's cell's flag ``wall_near`` (set where any of those
    cells holds a wall) decides it; a longer one checks every cell of its bounding box. Most
    flights are short and far from walls: then :func:`wall_step` is not called."""
    lo, inv, shape = walls.wall_lower, walls.wall_inv, walls.wall_shape
    if abs(qx - px) * inv < 1.0 and abs(qy - py) * inv < 1.0:
        return walls.wall_near[_cell(py, lo[1], inv, shape[1]) * shape[0] + _cell(px, lo[0], inv, shape[0])] != 0
    starts = walls.wall_starts
    ix0 = _cell(min(px, qx), lo[0], inv, shape[0])
    ix1 = _cell(max(px, qx), lo[0], inv, shape[0])
    iy0 = _cell(min(py, qy), lo[1], inv, shape[1])
    iy1 = _cell(max(py, qy), lo[1], inv, shape[1])
    for iy in range(iy0, iy1 + 1):
        row = iy * shape[0]
        if starts[row + ix1 + 1] > starts[row + ix0]:
            return True
    return False


@jit(inline=True)
def flight(walls, px, py, pz, qx, qy, qz, zr):
    """The flight p -> q with every wall on the way applied: ``(x, y, z, absorbed)`` [length];
    ``zr`` None in 2-D (z is ignored and returned as qz), ``walls.wall_zr`` in 3-D
    (:func:`first_hit`)."""
    nx, ny, nz = 0.0, 0.0, 0.0
    for _ in range(MAX_BOUNCES):
        t, w, nx, ny, nz = first_hit(walls, px, py, pz, qx, qy, qz, zr)
        if w < 0:
            return qx, qy, qz, False
        hx, hy, hz = px + t * (qx - px), py + t * (qy - py), pz + t * (qz - pz)
        e = walls.wall_eps
        if walls.wall_kind[w] == ABSORB:
            return hx + e * nx, hy + e * ny, hz + e * nz, True
        depth = (qx - hx) * nx + (qy - hy) * ny + (qz - hz) * nz  # < 0: how far behind the wall q lies
        qx -= 2.0 * depth * nx
        qy -= 2.0 * depth * ny
        qz -= 2.0 * depth * nz
        px, py, pz = hx, hy, hz
    # A flight caught between walls for MAX_BOUNCES hits ends at its last hit point, off the wall.
    e = walls.wall_eps
    return px + e * nx, py + e * ny, pz + e * nz, False


@jit(inline=True)
def wall_step(walls, px, py, qx, qy):
    """:func:`flight` in 2-D: ``(x, y, absorbed)`` [length]."""
    x, y, _, absorbed = flight(walls, px, py, 0.0, qx, qy, 0.0, None)
    return x, y, absorbed


@jit(inline=True)
def _in_poly(poly, lo, hi, x, y):
    """Even-odd rule: (x, y) inside the polygon ``poly[lo:hi]`` [., 2]."""
    inside = False
    j = hi - 1
    for i in range(lo, hi):
        ay, by = poly[i, 1], poly[j, 1]
        if (ay > y) != (by > y):
            if x < poly[i, 0] + (y - ay) * (poly[j, 0] - poly[i, 0]) / (by - ay):
                inside = not inside
        j = i
    return inside


@jit(inline=True)
def near_walls3(walls, px, py, pz, qx, qy, qz):
    """:func:`near_walls` in 3-D: the cells over x and y, or a whole plane crossed."""
    if near_walls(walls, px, py, qx, qy):
        return True
    cap = walls.wall_cap
    for j in range(cap.shape[0]):
        if walls.wall_cap_poly[j] >= 0:
            break
        if cap[j, 1] * (qz - cap[j, 0]) < 0.0:
            return True
    return False


@jit
def wall_step3(walls, px, py, pz, qx, qy, qz):
    """:func:`flight` in 3-D: ``(x, y, z, absorbed)`` [length] (a call, not inlined: a 2-D step
    compiles it without inlining its code)."""
    return flight(walls, px, py, pz, qx, qy, qz, walls.wall_zr)


@jit
def _wall_steps(walls, start, end, out, absorbed):
    for i in range(start.shape[0]):
        if start.shape[1] == 3:
            x, y, z, a = wall_step3(walls, start[i, 0], start[i, 1], start[i, 2], end[i, 0], end[i, 1], end[i, 2])
            out[i, 2] = z
        else:
            x, y, a = wall_step(walls, start[i, 0], start[i, 1], end[i, 0], end[i, 1])
        out[i, 0] = x
        out[i, 1] = y
        absorbed[i] = a


def wall_steps(walls, start, end):
    """The flights from rows of ``start`` to rows of ``end`` [n, d] (d 2 or 3) off ``walls``:
    ``(out [n, d], absorbed bool [n])`` (tests and the Python side; the step loop calls
    :func:`wall_step` or :func:`wall_step3` per robot)."""
    start = np.ascontiguousarray(start, dtype=np.float64)
    end = np.ascontiguousarray(end, dtype=np.float64)
    out = np.empty_like(end)
    absorbed = np.zeros(len(end), dtype=np.bool_)
    _wall_steps(walls, start, end, out, absorbed)
    return out, absorbed
