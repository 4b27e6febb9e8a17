"""The micro model among obstacles: never inside, absorbed robots counted, the wall's boundary layer."""

from __future__ import annotations

import numpy as np
import pytest

import adrswarm
from adrswarm.micro.compiled import LEFT
from adrswarm.micro.run import Simulation
from adrswarm.options.micro import MicroOptions
from box_scenarios import box_scenario

CLOSED = {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": "reflecting"}
HOLES = [
    {"shape": "rectangle", "lower": [0.2, 0.2], "upper": [0.4, 0.5]},
    {"shape": "disc", "center": [0.7, 0.7], "radius": 0.12},
    {"shape": "polygon", "vertices": [[0.6, 0.1], [0.9, 0.15], [0.75, 0.35], [0.7, 0.2]]},
]


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_closed_domain_with_holes_keeps_every_robot_outside_them(encounter):
    s = box_scenario(
        domain=CLOSED,
        obstacles=HOLES,
        population={"n_robots": 5000},
        motions={"m": {"velocity": ["0.3 * sin(6 * y)", 0.2], "D_act": 0.02}},
    )
    sim = Simulation(s, MicroOptions(encounter=encounter), seed=3)
    env = s.environment
    assert not env.blocked(sim.state.pos).any()  # placed in the free part of each cell
    for _ in range(10):
        sim.advance(10)
        assert not env.blocked(sim.state.pos).any()
    assert np.count_nonzero(sim.state.status == LEFT) == 0  # closed: nobody leaves


def test_absorbing_obstacle_counts_the_robots_it_stops():
    pond = {"shape": "disc", "center": [0.5, 0.5], "radius": 0.15, "kind": "absorbing"}
    s = box_scenario(domain=CLOSED, obstacles=[pond], population={"n_robots": 4000})
    r = adrswarm.simulate(s, model="micro", seed=1)
    left = r["count_left"].values[:, 0]
    assert left[0] == 0 and left[-1] > 100 and np.all(np.diff(left) >= 0)
    # robots that stayed plus robots stopped at the pond: all of them
    counts = r["concentration"].values[-1, 0].sum() * s.grid.cell_volume / s.mass
    assert counts + left[-1] == pytest.approx(4000)


def test_results_identical_on_one_and_two_threads():
    s = box_scenario(domain=CLOSED, obstacles=HOLES, population={"n_robots": 50_000})
    runs = [adrswarm.simulate(s, model="micro", seed=5, threads=n, chunk=4096) for n in (1, 2)]
    assert np.array_equal(runs[0]["concentration"].values, runs[1]["concentration"].values)


def test_drift_against_a_reflecting_wall_gives_the_exponential_layer():
    # drift v = -0.2 in x toward a wall at x = 0.5 (the right face of an obstacle covering
    # x < 0.5), D = 0.01: c ~ exp(-|v| (x - 0.5) / D), a layer of length D / |v| = 0.05 well
    # inside the free part [0.5, 1].
    D, v = 0.01, 0.2
    s = box_scenario(
        domain=CLOSED,
        obstacles=[{"shape": "rectangle", "lower": [-0.1, -0.1], "upper": [0.5, 1.1]}],
        motions={"m": {"velocity": [-v, 0.0], "D_act": D}},
        population={"n_robots": 40_000},
        time={"dt": 0.002, "t_end": 4.0, "output_times": [4.0]},
        output={"cells": [50, 1]},
    )
    sim = Simulation(s, MicroOptions(), seed=11)
    sim.advance(2000)  # 4 time units: 16 relaxation times (D / v^2 = 0.25)
    x = sim.state.pos[:, 0]
    assert x.min() >= 0.5
    # the stationary law: d = x - 0.5 is exponential with mean D / v, truncated at 0.5 (e^-10).
    ell = D / v
    d = x - 0.5
    n = len(d)
    # mean of an exponential: standard error ell / sqrt(n). The Euler-Maruyama step reflected
    # at a wall has a weak error of order sqrt(dt) (Gobet 2001): here it lifts the layer by
    # 0.35 sigma (measured, sigma = sqrt(2 D dt) = 0.0063 against ell = 0.05), so sigma / 2 is allowed.
    sigma = np.sqrt(2 * D * s.time.dt)
    assert abs(d.mean() - ell) < 5 * ell / np.sqrt(n) + 0.5 * sigma
    # and its shape: a KS-like bound on the histogram of d / ell
    edges = np.linspace(0, 4, 9)
    hist, _ = np.histogram(d / ell, bins=edges)
    expected = n * (np.exp(-edges[:-1]) - np.exp(-edges[1:]))
    # per bin: 5 Poisson standard errors, plus the same sqrt(dt) lift as a share of the bin
    assert np.all(np.abs(hist - expected) < 5 * np.sqrt(expected) + 0.5 * sigma / ell * expected)
