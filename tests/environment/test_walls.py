"""A robot's flight off walls (adrswarm.environment.compiled): never inside, specular, absorbing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adrswarm.environment import DiscObstacle, Environment, PolygonObstacle, RectangleObstacle, polygon_problems
from adrswarm.environment.compiled import wall_steps

BOX = ((0.0, 0.0), (10.0, 10.0))


def _flights(env, start, end):
    walls = env.walls()
    out = np.empty_like(end)
    absorbed = np.zeros(len(end), dtype=bool)
    wall_steps(walls, np.ascontiguousarray(start), np.ascontiguousarray(end), out, absorbed)
    return out, absorbed


def _star(rng_values, centre, n):
    """A simple polygon, star-shaped about centre: n vertices at jittered, increasing angles
    (gaps below pi, so the polygon is simple), radii from rng_values."""
    angles = 2 * np.pi * (np.arange(n) + 0.4 * rng_values[:n]) / n
    radii = 0.3 + 1.2 * rng_values[n : 2 * n]
    return [(centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)) for a, r in zip(angles, radii)]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_vertices=st.integers(3, 9), step=st.floats(0.05, 4.0))
def test_random_polygons_no_robot_ever_inside(seed, n_vertices, step):
    rng = np.random.default_rng(seed)
    obstacles = []
    for c in ((2.5, 2.5), (7.5, 2.5), (2.5, 7.5), (7.5, 7.5), (5.0, 5.0)):
        vertices = _star(rng.uniform(size=2 * n_vertices), c, n_vertices)
        assert polygon_problems("p", vertices) == []
        obstacles.append(PolygonObstacle(vertices=vertices))
    obstacles.append(DiscObstacle(center=(5.0, 1.0), radius=0.6))
    env = Environment(2, *BOX, obstacles=tuple(obstacles), box_reflecting=((True, True), (True, True)))
    pos = rng.uniform(0.0, 10.0, size=(4000, 2))
    pos = pos[~env.blocked(pos)]
    for _ in range(5):  # several steps: each starts where the last ended
        end = pos + step * rng.standard_normal(pos.shape)
        pos, absorbed = _flights(env, pos, end)
        assert not absorbed.any()
        assert not env.blocked(pos).any()
        assert np.all((pos >= 0.0) & (pos <= 10.0))


def test_reflection_is_specular_and_keeps_the_flight_length():
    env = Environment(2, *BOX, obstacles=(RectangleObstacle(lower=(5.0, 0.0), upper=(6.0, 10.0)),))
    # from (4, 5) to (6, 6): hits x = 5 at y = 5.5, continues mirrored to (4, 6)
    out, absorbed = _flights(env, np.array([[4.0, 5.0]]), np.array([[6.0, 6.0]]))
    assert np.allclose(out, [[4.0, 6.0]], atol=1e-12) and not absorbed[0]
    # off a disc: radial flight straight back by the overshoot
    env = Environment(2, *BOX, obstacles=(DiscObstacle(center=(5.0, 5.0), radius=1.0),))
    out, _ = _flights(env, np.array([[2.0, 5.0]]), np.array([[4.5, 5.0]]))
    assert np.allclose(out, [[3.5, 5.0]], atol=1e-12)
    # into a corner (two walls in one step): both components reversed
    env = Environment(
        2,
        *BOX,
        box_reflecting=((True, True), (True, True)),
        obstacles=(RectangleObstacle(lower=(8.0, 8.0), upper=(9.0, 9.0)),),
    )
    out, _ = _flights(env, np.array([[9.5, 9.5]]), np.array([[10.3, 10.2]]))
    assert np.allclose(out, [[9.7, 9.8]], atol=1e-12)


def test_absorbing_walls_stop_the_robot_on_the_free_side():
    env = Environment(2, *BOX, obstacles=(RectangleObstacle(lower=(5.0, 0.0), upper=(6.0, 10.0), kind="absorbing"),))
    out, absorbed = _flights(env, np.array([[4.0, 5.0], [1.0, 1.0]]), np.array([[6.0, 6.0], [2.0, 2.0]]))
    assert absorbed.tolist() == [True, False]
    assert out[0, 0] < 5.0 and out[0, 0] == pytest.approx(5.0, abs=1e-6) and out[0, 1] == pytest.approx(5.5)
    assert np.allclose(out[1], [2.0, 2.0])
