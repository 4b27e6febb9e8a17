"""The micro model's walls in 3-D (boxes and prisms): never inside, specular, absorbing, the layer."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adrswarm.environment import Environment, PrismObstacle, RectangleObstacle, polygon_problems
from adrswarm.environment.compiled import wall_steps3
from adrswarm.micro.compiled import LEFT
from adrswarm.micro.run import Simulation
from adrswarm.options.micro import MicroOptions
from box_scenarios import box_scenario

BOX3 = ((0.0, 0.0, 0.0), (10.0, 10.0, 10.0))
CLOSED3 = {"lower": [0.0, 0.0, 0.0], "upper": [1.0, 1.0, 1.0], "boundary": "reflecting"}
SOLIDS = [
    {"shape": "rectangle", "lower": [0.1, 0.1, 0.0], "upper": [0.4, 0.35, 0.5]},  # on the floor
    {"shape": "prism", "vertices": [[0.6, 0.55], [0.9, 0.6], [0.75, 0.9], [0.7, 0.7]], "z": [0.3, 0.8]},
]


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


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_closed_3d_box_with_solids_keeps_every_robot_outside_them(encounter):
    s = box_scenario(
        dim=3,
        domain=CLOSED3,
        obstacles=SOLIDS,
        population={"n_robots": 4000},
        motions={"m": {"velocity": ["0.3 * sin(6 * y)", 0.2, -0.1], "D_act": 0.02}},
        output={"cells": [5, 5, 5]},
    )
    sim = Simulation(s, MicroOptions(encounter=encounter), seed=3)
    env = s.environment
    assert not env.blocked(sim.state.pos).any()
    for _ in range(5):
        sim.advance(20)
        assert not env.blocked(sim.state.pos).any()
    assert np.count_nonzero(sim.state.status == LEFT) == 0  # closed: nobody leaves


def test_drift_onto_a_box_top_gives_the_exponential_layer_in_3d():
    # drift v = -0.2 in z onto the top z = 0.5 of a box filling z < 0.5, D = 0.01: the height
    # d = z - 0.5 is exponential with mean D / v = 0.05 (truncated at 0.5: e^-10).
    D, v = 0.01, 0.2
    s = box_scenario(
        dim=3,
        domain=CLOSED3,
        obstacles=[{"shape": "rectangle", "lower": [-0.1, -0.1, -0.1], "upper": [1.1, 1.1, 0.5]}],
        # the velocity as an expression: the same compiled step as the test above
        motions={"m": {"velocity": ["0.0 * sin(6 * y)", 0.0, -v], "D_act": D}},
        population={"n_robots": 10_000},
        time={"dt": 0.002, "t_end": 2.0, "output_times": [2.0]},
        output={"cells": [1, 1, 10]},
    )
    sim = Simulation(s, MicroOptions(encounter="shortcut"), seed=11)
    sim.advance(1000)  # 2 time units: 8 relaxation times (D / v^2 = 0.25) from a layer <= 0.5 thick
    d = sim.state.pos[:, 2] - 0.5
    assert d.min() >= 0.0
    ell, n = D / v, len(d)
    # standard error of the mean ell / sqrt(n); the reflected Euler step's sqrt(dt) weak error
    # lifts the layer by a fraction of sigma = sqrt(2 D dt) (as in 2-D), so sigma / 2 is allowed
    sigma = np.sqrt(2 * D * s.time.dt)
    assert abs(d.mean() - ell) < 5 * ell / np.sqrt(n) + 0.5 * sigma
