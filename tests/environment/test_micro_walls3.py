"""The micro walls in 3-D (boxes and prisms): never inside, specular, absorbing (the flight
kernel; micro runs in 3-D still refuse obstacles, see micro/run.py check)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from adrswarm.environment import Environment, PrismObstacle, RectangleObstacle, polygon_problems
from adrswarm.environment.compiled import wall_steps3

BOX3 = ((0.0, 0.0, 0.0), (10.0, 10.0, 10.0))


def _flights3(env, start, end):
    walls = env.walls()
    out = np.empty_like(end)
    absorbed = np.zeros(len(end), dtype=bool)
    wall_steps3(walls, np.ascontiguousarray(start), np.ascontiguousarray(end), out, absorbed)
    return out, absorbed


def _star(values, centre, n):
    angles = 2 * np.pi * (np.arange(n) + 0.4 * values[:n]) / n
    radii = 0.3 + 1.2 * values[n : 2 * n]
    return [(centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)) for a, r in zip(angles, radii)]


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_vertices=st.integers(3, 8), step=st.floats(0.05, 4.0))
def test_random_prisms_no_flight_ends_inside_and_reflection_keeps_the_length(seed, n_vertices, step):
    rng = np.random.default_rng(seed)
    obstacles = [RectangleObstacle(lower=(4.0, 4.0, 0.0), upper=(6.0, 6.0, 3.0))]
    for c in ((2.5, 2.5), (7.5, 2.5), (2.5, 7.5), (7.5, 7.5)):
        vertices = _star(rng.uniform(size=2 * n_vertices), c, n_vertices)
        assert polygon_problems("p", vertices) == []
        z0 = rng.uniform(0.0, 6.0)
        obstacles.append(PrismObstacle(vertices=vertices, z=(z0, z0 + rng.uniform(0.5, 4.0))))
    env = Environment(3, *BOX3, obstacles=tuple(obstacles))
    start = rng.uniform(0.5, 9.5, size=(4000, 3))
    start = start[~env.blocked(start)]
    end = start + step * rng.normal(size=start.shape)
    out, absorbed = _flights3(env, start, end)
    assert not absorbed.any()
    assert not env.blocked(out).any()
    # Specular reflection keeps the path length, so the end lies at most |q - p| from p, and a
    # flight that met no wall is unchanged. Flights that met a wall end elsewhere than q.
    moved = np.linalg.norm(end - start, axis=1)
    assert np.all(np.linalg.norm(out - start, axis=1) <= moved * (1 + 1e-9) + 1e-9)
    hit = env.blocked(end)
    assert np.all(np.any(out[hit] != end[hit], axis=1))


def test_flight_onto_a_box_top_reflects_specularly_and_an_absorbing_prism_stops_it():
    env = Environment(
        3,
        *BOX3,
        obstacles=(
            RectangleObstacle(lower=(2.0, 2.0, 0.0), upper=(4.0, 4.0, 2.0)),
            PrismObstacle(vertices=((6.0, 6.0), (8.0, 6.0), (7.0, 8.0)), z=(1.0, 5.0), kind="absorbing"),
        ),
    )
    start = np.array([[3.0, 3.0, 3.0], [1.0, 3.0, 1.0], [7.0, 7.0, 6.0]])
    end = np.array([[3.5, 3.0, 1.0], [3.0, 3.0, 1.5], [7.0, 7.0, 4.0]])
    out, absorbed = _flights3(env, start, end)
    # down onto the top at z = 2: mirrored to z = 3; into the side x = 2: mirrored to x = 1
    np.testing.assert_allclose(out[0], [3.5, 3.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(out[1], [1.0, 3.0, 1.5], atol=1e-12)
    assert list(absorbed) == [False, False, True]
    np.testing.assert_allclose(out[2], [7.0, 7.0, 5.0], atol=1e-6)  # stopped at the top, off it
    assert out[2, 2] > 5.0
