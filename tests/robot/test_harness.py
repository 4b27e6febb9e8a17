"""The runtime alone reproduces the swarm: robots that each run only the exported C, in the
harness's world (its own motion integration, walls and plain distance sensing), end with the
micro model's masses within 3 standard errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_equality import R_E, strong_recruitment
from twin import policy_scenario

import adrswarm
from adrswarm.robot.harness import compile_harness, fly
from adrswarm.scenario import load_scenario
from adrswarm.scenarios import builtin_path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CASES = {
    "pollination": (builtin_path("pollination"), 1000),
    "pollination-failures": (EXAMPLES / "pollination-failures.toml", 1000),
    "foraging": (EXAMPLES / "foraging.toml", 1000),
    "recruitment": (EXAMPLES / "recruitment.toml", 1000),
    "recruitment-strong": (strong_recruitment, 1000),  # claims every step: the message round at work
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_harness_swarm_has_the_micro_masses(name, tmp_path):
    path, n_robots = CASES[name]
    path = path(tmp_path) if callable(path) else path
    policy, flown = policy_scenario(load_scenario(path), n_robots=n_robots, r_e=R_E.get(name.split("-")[0]))
    flight = fly(compile_harness(policy, tmp_path), flown, seed=21)
    micro = adrswarm.simulate(flown, model="micro", seed=22)
    m = flown.mass
    mass = micro["count"].isel(time=-1).values * m
    left = micro["count_left"].isel(time=-1).values * m
    se_count, se_left = flight.standard_errors()
    # The micro run is an independent sample of the same law: the difference of the two has
    # standard error sqrt(2) SE, SE = sqrt(n) s from the harness robots' contributions.
    for got, want, se, what in (
        (flight.counts * m, mass, se_count * m, "mass"),
        (flight.left * m, left, se_left * m, "left"),
    ):
        for s, name_s in enumerate(flight.species):
            tol = 3 * math.sqrt(2) * se[s]
            assert abs(got[s] - want[s]) <= tol, (
                f"{what} of {name_s}: harness {got[s]:.6g}, micro {want[s]:.6g}, 3 SE = {tol:.3g}"
            )
    # something happened: robots reacted, so the comparison is not between two unchanged states
    assert flight.contributions.any() and np.any(flight.counts != flight.contributions.sum(axis=0))
