"""Expression velocities in the micro model: the drift of eq. (1) (docs/model.md 2.1) evaluated
block by block must be exactly the Euler step of the field, whatever the blocks and threads."""

from __future__ import annotations

import numpy as np
import pytest

from adrswarm import Scenario
from adrswarm._jit import get_threads, set_threads
from adrswarm.micro import compiled as K
from adrswarm.micro.run import Simulation
from adrswarm.options import MicroOptions


def field_scenario(velocities: dict[str, list], robots: int, dt: float = 0.01, t_end: float = 0.5) -> Scenario:
    """A 2-D box [0, 10]^2 (reflecting) with one noiseless species per motion, spread uniformly."""
    box = {"shape": "rectangle", "lower": [2.0, 2.0], "upper": [8.0, 8.0]}
    names = [f"A{i}" for i in range(len(velocities))]
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [10.0, 10.0], "boundary": "reflecting"},
            "motions": {m: {"velocity": v, "D_act": 0.0} for m, v in velocities.items()},
            "species": [{"name": n, "motion": m} for n, m in zip(names, velocities)],
            "initial": [{"species": n, "region": box, "count": robots} for n in names],
            "population": {"mass": 1.0 / robots},
            "time": {"dt": dt, "t_end": t_end, "output_every": t_end},
            "output": {"cells": [5, 5]},
        }
    )


def euler(sc: Scenario, pos: np.ndarray, spc: np.ndarray, n_steps: int) -> np.ndarray:
    """The expected positions: x += v(x, t) dt per step, in numpy (no noise, no boundary met)."""
    pos = pos.copy()
    dt = sc.time.dt
    fields = [m.field for m in sc.motions.values()]
    for step in range(n_steps):
        for s, field in enumerate(fields):
            rows = spc == s
            v = field(pos[rows], step * dt)
            pos[rows] = pos[rows] + v * dt
    return pos


# Linear fields: numpy and the kernel do the same IEEE operations, so positions must be equal.
LINEAR = {
    "rotation": ["-0.4 * (y - 5)", "0.4 * (x - 5)"],
    "homing": ["-0.5 * (x - 5)", "-0.5 * (y - 5)"],
    "mixed": ["1.5", "0.1 * x * t - y / 20"],
}


@pytest.mark.parametrize("name", list(LINEAR))
def test_one_field_drift_is_the_exact_euler_step(name):
    sc = field_scenario({"m": LINEAR[name]}, robots=700)  # 700: blocks of 256, 256 and 188
    sim = Simulation(sc, MicroOptions(), seed=2)
    start = sim.state.pos.copy()
    sim.advance(30)
    np.testing.assert_array_equal(sim.state.pos, euler(sc, start, sim.state.spc, 30))


def test_several_fields_each_species_follows_its_own():
    sc = field_scenario({"search": LINEAR["rotation"], "home": LINEAR["homing"], "still": ["0", "0"]}, robots=300)
    sim = Simulation(sc, MicroOptions(), seed=4)
    order = np.random.default_rng(0).permutation(len(sim.state.pos))  # species mixed within blocks
    sim.state.pos[:] = sim.state.pos[order]
    sim.state.spc[:] = sim.state.spc[order]
    start = sim.state.pos.copy()
    sim.advance(20)
    np.testing.assert_array_equal(sim.state.pos, euler(sc, start, sim.state.spc, 20))


def test_functions_of_position_match_numpy_to_rounding():
    # sin and exp come from the C library in the kernel and from numpy here: equal to rounding.
    sc = field_scenario({"m": ["0.8 * sin(0.5 * x) + 0.2", "exp(-((x - 5)**2)) - cos(y)"]}, robots=500)
    sim = Simulation(sc, MicroOptions(), seed=3)
    start = sim.state.pos.copy()
    sim.advance(25)
    np.testing.assert_allclose(sim.state.pos, euler(sc, start, sim.state.spc, 25), rtol=0, atol=1e-12)


def test_block_size_is_below_the_default_chunk():
    assert K.BLOCK <= MicroOptions().chunk


@pytest.mark.parametrize("chunk", [300, 4096])
def test_field_runs_identical_on_1_and_2_threads(chunk):
    # 25 000 robots run the parallel path; chunk 300 is not a multiple of the block size.
    sc = field_scenario({"m": ["0.8 * sin(0.5 * x)", "0.4 * (x - 5)"]}, robots=25_000, t_end=0.1)
    sc = sc.replace(motions={"m": {"velocity": ["0.8 * sin(0.5 * x)", "0.4 * (x - 5)"], "D_act": 0.05}})
    before = get_threads()
    try:
        results = []
        for threads in (1, 2):
            set_threads(threads)
            sim = Simulation(sc, MicroOptions(threads=threads, chunk=chunk), seed=9)
            sim.advance(10)
            results.append(sim.state.pos.copy())
    finally:
        set_threads(before)
    np.testing.assert_array_equal(results[0], results[1])
