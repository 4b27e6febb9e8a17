"""A robot's flight off walls (adrswarm.environment.compiled): never inside, specular, absorbing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adrswarm.environment import DiscObstacle, Environment, PolygonObstacle, RectangleObstacle, polygon_problems
from adrswarm.environment.compiled import wall_steps
from box_scenarios import star_polygon

BOX = ((0.0, 0.0), (10.0, 10.0))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_vertices=st.integers(3, 9), step=st.floats(0.05, 4.0))
def test_random_polygons_no_robot_ever_inside(seed, n_vertices, step):
    rng = np.random.default_rng(seed)
    obstacles = []
    for c in ((2.5, 2.5), (7.5, 2.5), (2.5, 7.5), (7.5, 7.5), (5.0, 5.0)):
        vertices = star_polygon(rng.uniform(size=2 * n_vertices), c, n_vertices)
        assert polygon_problems("p", vertices) == []
        obstacles.append(PolygonObstacle(vertices=vertices))
    obstacles.append(DiscObstacle(center=(5.0, 1.0), radius=0.6))
    env = Environment(2, *BOX, obstacles=tuple(obstacles), box_reflecting=((True, True), (True, True)))
    pos = rng.uniform(0.0, 10.0, size=(4000, 2))
    pos = pos[~env.blocked(pos)]
    for _ in range(5):  # several steps: each starts where the last ended
        end = pos + step * rng.standard_normal(pos.shape)
        pos, absorbed = wall_steps(env.walls(), pos, end)
        assert not absorbed.any()
        assert not env.blocked(pos).any()
        assert np.all((pos >= 0.0) & (pos <= 10.0))


def test_reflection_is_specular_and_keeps_the_flight_length():
    env = Environment(2, *BOX, obstacles=(RectangleObstacle(lower=(5.0, 0.0), upper=(6.0, 10.0)),))
    # from (4, 5) to (6, 6): hits x = 5 at y = 5.5, continues mirrored to (4, 6)
    out, absorbed = wall_steps(env.walls(), np.array([[4.0, 5.0]]), np.array([[6.0, 6.0]]))
    assert np.allclose(out, [[4.0, 6.0]], atol=1e-12) and not absorbed[0]
    # off a disc: radial flight straight back by the overshoot
    env = Environment(2, *BOX, obstacles=(DiscObstacle(center=(5.0, 5.0), radius=1.0),))
    out, _ = wall_steps(env.walls(), np.array([[2.0, 5.0]]), np.array([[4.5, 5.0]]))
    assert np.allclose(out, [[3.5, 5.0]], atol=1e-12)
    # into a corner (two walls in one step): both components reversed
    env = Environment(
        2,
        *BOX,
        box_reflecting=((True, True), (True, True)),
        obstacles=(RectangleObstacle(lower=(8.0, 8.0), upper=(9.0, 9.0)),),
    )
    out, _ = wall_steps(env.walls(), np.array([[9.5, 9.5]]), np.array([[10.3, 10.2]]))
    assert np.allclose(out, [[9.7, 9.8]], atol=1e-12)


def test_absorbing_walls_stop_the_robot_on_the_free_side():
    env = Environment(2, *BOX, obstacles=(RectangleObstacle(lower=(5.0, 0.0), upper=(6.0, 10.0), kind="absorbing"),))
    out, absorbed = wall_steps(env.walls(), np.array([[4.0, 5.0], [1.0, 1.0]]), np.array([[6.0, 6.0], [2.0, 2.0]]))
    assert absorbed.tolist() == [True, False]
    assert out[0, 0] < 5.0 and out[0, 0] == pytest.approx(5.0, abs=1e-6) and out[0, 1] == pytest.approx(5.5)
    assert np.allclose(out[1], [2.0, 2.0])
