"""The foraging example (examples/foraging.toml): a swarm unlike the built-in one (two spatially
varying motions, one divergent; reflecting walls; a reaction that consumes its stationary
reactant; a unimolecular switch that creates an inert product) runs in both models, keeps its
conservation laws and the macro model predicts the micro model's masses."""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np
import pytest

import adrswarm
from adrswarm.micro.plan import captured_fraction

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "foraging.toml"
T_END = 5.0
SEEDS = 4


@pytest.fixture(scope="module")
def runs():
    sc = adrswarm.load_scenario(EXAMPLE).replace(time={"dt": 0.01, "t_end": T_END, "output_every": 1.0})
    micro = [adrswarm.simulate(sc, model="micro", seed=s, progress=False) for s in range(SEEDS)]
    macro = adrswarm.simulate(sc, model="macro", fv={"refine": 2})
    return sc, micro, macro


def test_the_example_file_is_valid_and_round_trips(tmp_path):
    sc = adrswarm.load_scenario(EXAMPLE)
    sc.to_toml(tmp_path / "again.toml")
    assert adrswarm.load_scenario(tmp_path / "again.toml").hash == sc.hash
    assert [m.field.is_uniform for m in sc.motions.values()] == [False, False]


def test_robots_and_items_are_conserved_in_both_models(runs):
    sc, micro, macro = runs
    for r in micro:
        n = r["count"].values  # [time, species]: S, C, I, D
        assert np.all(n[:, 0] + n[:, 1] == sc.population.n_robots)
        assert np.all(n[:, 1] + n[:, 2] + n[:, 3] == n[0, 2])  # every item: lying, carried or dropped
    m = macro["mass"].values
    np.testing.assert_allclose(m[:, 0] + m[:, 1], m[0, 0], rtol=1e-9)
    np.testing.assert_allclose(m[:, 1] + m[:, 2] + m[:, 3], m[0, 2], rtol=1e-9)


@pytest.mark.parametrize("species", ["C", "I", "D"])
def test_the_macro_model_predicts_the_micro_masses(runs, species):
    """Counts of events (pick-ups, drops) and of carriers are close to Poisson, so the mean of
    SEEDS runs has standard error m sqrt(n / SEEDS) for n events; allowed: 5 of them, plus the
    shortcut's known under-reaction (it keeps the captured fraction f of the encounter
    Gaussian, 98.9 % at 3 sigma in 2-D) applied to every pick-up so far."""
    sc, micro, macro = runs
    m = micro[0].attrs["element_mass"]
    i = list(macro.species.values).index(species)
    mean = np.mean([r["mass"].values[-1, i] for r in micro])
    picked = float(micro[0]["count"].sel(species="I").values[0]) - np.mean(
        [r["count"].sel(species="I").values[-1] for r in micro]
    )
    events = picked if species == "I" else np.mean([r["count"].sel(species=species).values[-1] for r in micro])
    bias = (1.0 - captured_fraction(3.0, 2)) * picked * m
    tolerance = 5.0 * m * math.sqrt(events / SEEDS) + bias
    assert abs(mean - float(macro["mass"].values[-1, i])) < tolerance


def test_the_flux_scheme_is_stable_with_either_integrator():
    """With diffusion coupled into the explicit step, the step bounds diffusion and advection
    together: Heun, whose real stability interval is 2 (not RK4's 2.78), diverged at the default
    courant when they were bounded apart."""
    sc = adrswarm.load_scenario(EXAMPLE).replace(time={"dt": 0.01, "t_end": 4.0, "output_every": 1.0})
    heun, rk4 = (
        adrswarm.simulate(
            sc, model="macro", fv={"refine": 2, "advection": "flux", "reaction_integrator": i, "diffusion": "coupled"}
        )
        for i in ("rk2", "rk4")
    )
    assert heun.attrs["fv_dt_max"] < rk4.attrs["fv_dt_max"]
    for r in (heun, rk4):
        assert np.all(np.isfinite(r["concentration"].values)) and float(r["concentration"].min()) > -1e-9
    # The same spatial scheme: the two differ only by their time-stepping errors.
    np.testing.assert_allclose(heun["mass"].values, rk4["mass"].values, rtol=1e-3, atol=1e-6)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_the_macro_model_gives_the_same_result_on_one_and_two_threads():
    """Its parallel kernels split work by lines and rows and add partial sums in a fixed order."""
    from adrswarm._jit import get_threads, set_threads

    sc = adrswarm.load_scenario(EXAMPLE).replace(time={"dt": 0.01, "t_end": 1.0, "output_every": 0.5})
    before = get_threads()
    results = []
    try:
        for threads in (1, 2):
            set_threads(threads)
            results.append(adrswarm.simulate(sc, model="macro", fv={"refine": 2}))
    finally:
        set_threads(before)
    np.testing.assert_array_equal(results[0]["concentration"].values, results[1]["concentration"].values)
    np.testing.assert_array_equal(results[0]["mass"].values, results[1]["mass"].values)
