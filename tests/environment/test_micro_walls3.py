"""The micro walls in 3-D (boxes and prisms): never inside, specular, absorbing, the same on 1
and 2 threads, the exponential layer on a box top (the run that once crashed)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import adrswarm
from adrswarm.environment import Environment, PrismObstacle, RectangleObstacle, polygon_problems
from adrswarm.environment.compiled import wall_steps
from adrswarm.micro.compiled import LEFT
from adrswarm.micro.run import Simulation, check
from adrswarm.options.micro import MicroOptions
from box_scenarios import box_scenario, star_polygon

BOX3 = ((0.0, 0.0, 0.0), (10.0, 10.0, 10.0))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_vertices=st.integers(3, 8), step=st.floats(0.05, 4.0))
def test_random_prisms_no_flight_ends_inside_and_reflection_keeps_the_length(seed, n_vertices, step):
    rng = np.random.default_rng(seed)
    obstacles = [RectangleObstacle(lower=(4.0, 4.0, 0.0), upper=(6.0, 6.0, 3.0))]
    for c in ((2.5, 2.5), (7.5, 2.5), (2.5, 7.5), (7.5, 7.5)):
        vertices = star_polygon(rng.uniform(size=2 * n_vertices), c, n_vertices)
        assert polygon_problems("p", vertices) == []
        z0 = rng.uniform(0.0, 6.0)
        obstacles.append(PrismObstacle(vertices=vertices, z=(z0, z0 + rng.uniform(0.5, 4.0))))
    env = Environment(3, *BOX3, obstacles=tuple(obstacles))
    start = rng.uniform(0.5, 9.5, size=(4000, 3))
    start = start[~env.blocked(start)]
    end = start + step * rng.normal(size=start.shape)
    out, absorbed = wall_steps(env.walls(), start, end)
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
    out, absorbed = wall_steps(env.walls(), start, end)
    # down onto the top at z = 2: mirrored to z = 3; into the side x = 2: mirrored to x = 1
    np.testing.assert_allclose(out[0], [3.5, 3.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(out[1], [1.0, 3.0, 1.5], atol=1e-12)
    assert list(absorbed) == [False, False, True]
    np.testing.assert_allclose(out[2], [7.0, 7.0, 5.0], atol=1e-6)  # stopped at the top, off it
    assert out[2, 2] > 5.0


CLOSED3 = {"lower": [0.0, 0.0, 0.0], "upper": [1.0, 1.0, 1.0], "boundary": "reflecting"}
SOLIDS = [
    {"shape": "rectangle", "lower": [0.1, 0.1, 0.0], "upper": [0.4, 0.35, 0.5]},  # on the floor
    {"shape": "prism", "vertices": [[0.6, 0.55], [0.9, 0.6], [0.75, 0.9], [0.7, 0.7]], "z": [0.3, 0.8]},
    {"shape": "rectangle", "lower": [0.55, 0.1, 0.2], "upper": [0.9, 0.3, 0.4], "kind": "absorbing"},  # floating
]


def _solids(n_robots, **extra):
    return box_scenario(
        dim=3,
        domain=CLOSED3,
        obstacles=SOLIDS,
        population={"n_robots": n_robots},
        motions={"m": {"velocity": ["0.3 * sin(6 * y)", 0.2, -0.1], "D_act": 0.02}},
        output={"cells": [5, 5, 5]},
        **extra,
    )


def test_micro_runs_accept_3d_obstacles():
    assert check(_solids(100), MicroOptions()) == []


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_closed_3d_box_with_solids_keeps_every_robot_outside_them_and_counts_every_robot(encounter):
    s = _solids(4000)
    sim = Simulation(s, MicroOptions(encounter=encounter), seed=3)
    env = s.environment
    assert not env.blocked(sim.state.pos).any()  # placed in the free part of each cell
    absorbing = SOLIDS[2]
    for _ in range(5):
        sim.advance(20)
        active = sim.state.status != LEFT
        assert not env.blocked(sim.state.pos[active]).any()
        # closed box: a robot leaves only by stopping at the absorbing solid, just off its faces
        stopped = sim.state.pos[~active]
        lo, hi = np.array(absorbing["lower"]), np.array(absorbing["upper"])
        gap = np.maximum(lo - stopped, stopped - hi).max(axis=1)  # > 0 outside the solid
        assert np.all((gap > 0) & (gap < 1e-6))
    # every robot is somewhere: active ones plus stopped ones is the count placed (exact)
    assert np.count_nonzero(active) + np.count_nonzero(~active) == 4000 and np.count_nonzero(~active) > 0


def test_results_identical_on_one_and_two_threads_in_3d():
    s = _solids(50_000, time={"dt": 0.01, "t_end": 0.3, "output_every": 0.1})
    runs = [adrswarm.simulate(s, model="micro", seed=5, threads=n, chunk=4096) for n in (1, 2)]
    assert np.array_equal(runs[0]["concentration"].values, runs[1]["concentration"].values)
    assert np.array_equal(runs[0]["count_left"].values, runs[1]["count_left"].values)


@pytest.mark.parametrize("encounter", ["shortcut", "policy"])
def test_drift_pressing_robots_onto_a_box_top_for_2000_steps_gives_the_exponential_layer(encounter):
    # The run that once crashed (a segmentation fault inside advance after ~1000 steps): drift
    # v = -0.2 in z presses every robot onto the top z = 0.5 of a box filling z < 0.5 (wider
    # than the domain), D = 0.01. The height d = z - 0.5 is then exponential with mean D / v =
    # 0.05 (truncated at 0.5: e^-10). Robots start in 0.5 < z < 0.6, near the layer, so that
    # 2000 steps (4 time units, 16 times ell / v) reach it whatever their start.
    D, v = 0.01, 0.2
    s = box_scenario(
        dim=3,
        domain=CLOSED3,
        obstacles=[{"shape": "rectangle", "lower": [-0.1, -0.1, -0.1], "upper": [1.1, 1.1, 0.5]}],
        motions={"m": {"velocity": ["0.0 * sin(6 * y)", 0.0, -v], "D_act": D}},
        initial=[
            {
                "species": "A",
                "region": {"shape": "rectangle", "lower": [0.0, 0.0, 0.5], "upper": [1.0, 1.0, 0.6]},
                "concentration": 1.0,
            }
        ],
        population={"n_robots": 10_000},
        time={"dt": 0.002, "t_end": 4.0, "output_times": [4.0]},
        output={"cells": [1, 1, 10]},
    )
    sim = Simulation(s, MicroOptions(encounter=encounter), seed=11)
    for _ in range(4):
        sim.advance(500)
        assert not s.environment.blocked(sim.state.pos).any()
    assert np.count_nonzero(sim.state.status == LEFT) == 0
    d = sim.state.pos[:, 2] - 0.5
    assert d.min() >= 0.0
    ell, n = D / v, len(d)
    # standard error of the mean ell / sqrt(n); the reflected Euler step's sqrt(dt) weak error
    # lifts the layer by a fraction of sigma = sqrt(2 D dt) (0.35 sigma measured in 2-D), so
    # sigma / 2 is allowed, as in tests/environment/test_micro_walls.py
    sigma = np.sqrt(2 * D * s.time.dt)
    assert abs(d.mean() - ell) < 5 * ell / np.sqrt(n) + 0.5 * sigma
