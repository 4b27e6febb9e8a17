"""Obstacle shapes, polygon checks and occupancy maps (adrswarm.environment)."""

from __future__ import annotations

import numpy as np
import pytest

from adrswarm.environment import Environment, MapError, Outline, PolygonObstacle, polygon_problems, read_map
from adrswarm.environment.occupancy import write_pgm
from adrswarm.environment.shapes import in_polygon, signed_area

SQUARE = [(0, 0), (1, 0), (1, 1), (0, 1)]


def test_simple_polygons_pass_and_broken_ones_are_named():
    assert polygon_problems("obstacles[0]", SQUARE) == []
    assert polygon_problems("p", [(0, 0), (2, 0), (2, 2), (1, 1), (0, 2)]) == []  # concave is fine
    bowtie = polygon_problems("obstacles[1]", [(0, 0), (1, 1), (1, 0), (0, 1)])
    assert bowtie and "obstacles[1].vertices is self-intersecting" in bowtie[0]
    assert "repeats" in polygon_problems("p", [(0, 0), (0, 0), (1, 0), (0, 1)])[0]
    assert "zero area" in polygon_problems("p", [(0, 0), (1, 0), (2, 0)])[0]
    # a spike that doubles back along its own edge, and a vertex touching another edge
    assert polygon_problems("p", [(0, 0), (2, 0), (1, 0), (1, 1)])
    assert polygon_problems("p", [(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)])


def test_in_polygon_against_the_exact_area():
    # fraction of a uniform sample inside an L-shape: area 3 of the 2x2 box's 4, binomial SE
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 2, size=(40_000, 2))
    ell = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], dtype=float)
    assert signed_area(ell) == pytest.approx(3.0)
    frac = in_polygon(pts, ell).mean()
    se = np.sqrt(0.75 * 0.25 / len(pts))
    assert abs(frac - 0.75) < 5 * se
    # the membership is exact away from the edges
    assert in_polygon(np.array([[0.5, 1.5], [1.5, 1.5], [1.5, 0.5]]), ell).tolist() == [True, False, True]


def test_environment_blocked_kinds():
    env = Environment(
        2,
        (0.0, 0.0),
        (10.0, 10.0),
        obstacles=(
            PolygonObstacle(vertices=SQUARE),
            PolygonObstacle(vertices=[(5, 5), (6, 5), (6, 6)], kind="absorbing"),
        ),
        outline=Outline(vertices=[(0, 0), (9, 0), (9, 9), (0, 9)]),
    )
    kinds = env.blocked_kind(np.array([[0.5, 0.5], [5.9, 5.1], [3, 3], [9.5, 1]]))
    assert kinds.tolist() == [1, 2, 0, 1]


def _write_map(tmp_path, pixels, **meta):
    write_pgm(tmp_path / "m.pgm", pixels)
    fields = {
        "image": "m.pgm",
        "resolution": 0.5,
        "origin": [1.0, 2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    } | meta
    text = "\n".join(f"{k}: {v}" for k, v in fields.items())
    (tmp_path / "m.yaml").write_text(text)
    return tmp_path / "m.yaml"


def test_map_reading_orientation_thresholds_and_walls(tmp_path):
    # 3 rows x 4 columns; image row 0 is the top of the map. 0 = black = occupied.
    pix = np.array([[0, 254, 254, 254], [254, 205, 254, 254], [254, 254, 254, 0]], dtype=np.uint8)
    m = read_map(_write_map(tmp_path, pix))
    # unknown (205: occupancy 0.196 is not below free_thresh) is blocked like occupied
    assert m.blocked.tolist() == [[False, False, False, True], [False, True, False, False], [True, False, False, False]]
    assert np.allclose(m.upper, [3.0, 3.5])
    assert m.contains(np.array([[1.1, 3.4], [1.1, 2.1], [0.0, 0.0]])).tolist() == [True, False, True]
    # walls: the free area's perimeter, each segment with free on its left
    e = m.edges()
    length = np.hypot(e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]).sum()
    free = ~m.blocked
    # perimeter in pixel edges: every free pixel side facing a blocked pixel or the border
    b = np.pad(m.blocked, 1, constant_values=True)
    f = np.pad(free, 1)
    sides = (
        (f[1:-1, 1:-1] & b[:-2, 1:-1]).sum()
        + (f[1:-1, 1:-1] & b[2:, 1:-1]).sum()
        + (f[1:-1, 1:-1] & b[1:-1, :-2]).sum()
        + (f[1:-1, 1:-1] & b[1:-1, 2:]).sum()
    )
    assert length == pytest.approx(sides * 0.5)
    mid = 0.5 * (e[:, :2] + e[:, 2:])
    left = np.stack([-(e[:, 3] - e[:, 1]), e[:, 2] - e[:, 0]], axis=1)
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    assert not m.contains(mid + 1e-3 * left).any() and m.contains(mid - 1e-3 * left).all()


def test_negated_ascii_map(tmp_path):
    (tmp_path / "a.pgm").write_text("P2\n# comment\n2 1\n255\n0 255\n")
    (tmp_path / "a.yaml").write_text("image: a.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 1\n")
    assert read_map(tmp_path / "a.yaml").blocked.tolist() == [[False, True]]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"resolution": -1}, "resolution must be > 0"),
        ({"origin": "[0, 0, 0.5]"}, "yaw must be 0"),
        ({"free_thresh": 0.9}, "free_thresh <= occupied_thresh"),
        ({"image": "missing.pgm"}, "does not exist"),
        ({"colour": 1}, "unknown keys"),
    ],
)
def test_broken_maps_are_refused_in_one_line(tmp_path, change, message):
    path = _write_map(tmp_path, np.full((2, 2), 254, dtype=np.uint8), **change)
    with pytest.raises(MapError, match=message) as info:
        read_map(path)
    assert "\n" not in str(info.value)


def test_missing_truncated_and_full_maps(tmp_path):
    with pytest.raises(MapError, match="no map YAML"):
        read_map(tmp_path / "none.yaml")
    path = _write_map(tmp_path, np.zeros((2, 2), dtype=np.uint8))
    with pytest.raises(MapError, match="no free pixel"):
        read_map(path)
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n\x00\x00")
    with pytest.raises(MapError, match="fewer pixels"):
        read_map(path)
