"""D_act as an expression or a table (docs/model.md 1.2): validation, the Ito convention of the
flux scheme held to exact results, and every other model's clear refusal.

Exact results used:
- the flux scheme's diffusion of a D that varies is ``lap_h(D x)`` (3-point); in a closed box its
  stationary state has ``D_i x_i`` equal in every cell (zero flux through every face), so
  ``x_i = M / (h sum_j 1 / D_j) / D_i``, which the run reaches to round-off;
- for a D of t alone, the 3-point Laplacian moves the second moment by exactly ``2 D(t) M`` per
  unit time (away from the ends), and RK4 integrates a D linear in t exactly: the variance
  grows by ``2 int_0^T D dt``.
"""

from __future__ import annotations

import numpy as np
import pytest

from adrswarm import ScenarioError, simulate
from box_scenarios import box_scenario


def _closed_box(D_act, tables, *, dim=1, t_end=40.0, cells=10, **extra):
    return box_scenario(
        dim,
        motions={"m": {"velocity": [0.0] * dim, "D_act": D_act}},
        tables=tables,
        domain={"lower": [0.0] * dim, "upper": [1.0] * dim, "boundary": "reflecting"},
        time={"dt": 0.01, "t_end": t_end, "output_times": [0.0, t_end]},
        output={"cells": [cells] * dim},
        **extra,
    )


D_LINEAR = {"Dx": {"axes": ["x"], "x": [0.0, 1.0], "values": [0.05, 0.25], "units": "m^2/s"}}
FLUX = {"method": "fv", "fv": {"advection": "flux", "refine": 2}}


def _D_at(x):
    return 0.05 + 0.2 * x


def test_stationary_density_of_a_closed_box_is_one_over_D():
    s = _closed_box("Dx", D_LINEAR)
    errors = []
    for refine in (1, 2):
        r = simulate(s, "macro", method="fv", fv={"advection": "flux", "refine": refine})
        c = r["concentration"].isel(time=-1).sel(species="A").values
        mass = float(r["mass"].isel(time=0).sel(species="A"))
        # the discrete stationary state on the fine grid, averaged per output cell: to round-off
        n = 10 * refine
        xf = (np.arange(n) + 0.5) / n
        fine = mass / (np.sum(1.0 / _D_at(xf)) / n) / _D_at(xf)
        np.testing.assert_allclose(c, fine.reshape(10, refine).mean(axis=1), rtol=1e-9)
        # the continuous one, c = M / (D(x) int 1/D), averaged per cell
        edges = np.linspace(0.0, 1.0, 11)
        integral = np.log(_D_at(1.0) / _D_at(0.0)) / 0.2
        exact = mass / integral * np.diff(np.log(_D_at(edges))) / 0.2 / 0.1
        errors.append(np.max(np.abs(c / exact - 1)))
    # second order in h (measured 5.5e-3 and 1.4e-3)
    assert 3.5 < errors[0] / errors[1] < 4.5


def test_a_d_that_varies_picks_the_flux_scheme_with_coupled_diffusion():
    s = _closed_box("Dx", D_LINEAR, t_end=0.1)
    r = simulate(s, "macro", method="fv")
    assert r.attrs["fv_scheme"] == "flux"


def test_a_table_of_equal_values_is_the_constant_d():
    """The Ito kernel with D constant is the constant path's diffusive flux: 2-D, open sides,
    a drift, a reaction."""
    tables = {"Dc": {"axes": ["x"], "x": [0.0, 1.0], "values": [0.02, 0.02]}}
    extra = dict(
        motions=None,
        reactions=[("A -> B", 0.5)],
        species=[{"name": "A", "motion": "m"}, {"name": "B"}],
    )
    runs = []
    for D_act in (0.02, "Dc"):
        s = box_scenario(
            2,
            reactions=extra["reactions"],
            species=extra["species"],
            motions={"m": {"velocity": [0.3, -0.1], "D_act": D_act}},
            tables=tables,
            domain={"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": "open"},
            time={"dt": 0.01, "t_end": 0.5, "output_every": 0.25},
        )
        runs.append(simulate(s, "macro", method="fv", fv={"advection": "flux", "diffusion": "coupled", "refine": 2}))
    a, b = (r["concentration"].values for r in runs)
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(runs[1]["left"].values, runs[0]["left"].values, rtol=1e-12, atol=1e-14)


def test_a_d_of_time_spreads_by_twice_its_integral():
    tables = {"Dt": {"axes": ["t"], "t": [0.0, 1.0], "values": [0.0005, 0.0015], "units": "m^2/s"}}
    s = box_scenario(
        1,
        motions={"m": {"velocity": [0.0], "D_act": "Dt"}},
        tables=tables,
        domain={"lower": [0.0], "upper": [1.0], "boundary": "open"},
        initial=[
            {"species": "A", "region": {"shape": "rectangle", "lower": [0.45], "upper": [0.55]}, "concentration": 1.0}
        ],
        time={"dt": 0.01, "t_end": 1.0, "output_times": [0.0, 1.0]},
        output={"cells": [100]},
    )
    r = simulate(s, "macro", method="fv", fv={"advection": "flux", "refine": 1, "reaction_integrator": "rk4"})
    c = r["concentration"].sel(species="A").values
    x = r["x"].values

    def variance(ci):
        m = ci.sum()
        mean = (x * ci).sum() / m
        return ((x - mean) ** 2 * ci).sum() / m

    assert float(r["left"].isel(time=-1).sel(species="A")) < 1e-12  # nothing reached the ends
    np.testing.assert_allclose(variance(c[-1]) - variance(c[0]), 2 * 0.001, rtol=1e-9)


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("D_act", "tables", "message"),
    [
        ("Dx - 0.1", D_LINEAR, "motions.m.D_act = 'Dx - 0.1' must be >= 0 everywhere"),
        (
            "Dn",
            {"Dn": {"axes": ["x"], "x": [0.0, 1.0], "values": [-0.1, 0.2]}},
            "motions.m.D_act = tables.Dn must be >= 0, got -0.1",
        ),
        (
            "Dv",
            {"Dv": {"axes": ["x"], "x": [0.0, 1.0], "values": [0.1, 0.2], "units": "m/s"}},
            "motions.m.D_act reads tables.Dv, whose units 'm/s' are length/time; it needs length^2/time",
        ),
        ("1 / (x - 0.5)", {}, "motions.m.D_act = '1 / (x - 0.5)' must be finite everywhere"),
        ("nope", {}, "motions.m.D_act"),
    ],
)
def test_a_bad_d_is_refused_naming_the_field(D_act, tables, message):
    with pytest.raises(ScenarioError, match="1 problem") as err:
        _closed_box(D_act, tables)
    assert message in str(err.value)


def test_units_of_a_d_table_are_converted():
    cm = {"Dx": {"axes": ["x"], "x": [0.0, 1.0], "values": [500.0, 2500.0], "units": "cm^2/s"}}
    np.testing.assert_allclose(_closed_box("Dx", cm).diffusion(), [0.25])


# --------------------------------------------------------------------------- the other models
@pytest.mark.parametrize(
    ("model", "options", "message"),
    [
        ("micro", {}, "the shortcut adds the noise after the drift"),
        ("macro", {"method": "sph"}, "SPH takes one D per particle set"),
        ("macro", {"method": "fv", "fv": {"advection": "comoving"}}, "the co-moving scheme takes one D"),
        ("macro", {"method": "fv", "fv": {"advection": "flux", "diffusion": "split"}}, "split diffusion"),
        ("wellmixed", {}, "the well-mixed model assumes a uniform swarm"),
    ],
)
def test_models_that_take_one_d_refuse_a_d_that_varies_in_space(model, options, message):
    s = _closed_box("Dx", D_LINEAR, t_end=0.1)
    with pytest.raises(ScenarioError, match="motions.m.D_act = 'Dx' varies in x") as err:
        simulate(s, model, **options)
    assert message in str(err.value)


def test_the_well_mixed_model_takes_a_d_of_time():
    tables = {"Dt": {"axes": ["t"], "t": [0.0, 1.0], "values": [0.01, 0.02]}}
    s = _closed_box(
        "Dt", tables, t_end=0.1, reactions=[("A -> B", 1.0)], species=[{"name": "A", "motion": "m"}, {"name": "B"}]
    )
    r = simulate(s, "wellmixed")
    np.testing.assert_allclose(float(r["mass"].isel(time=-1).sel(species="A")), np.exp(-0.1), rtol=1e-6)


def test_the_policy_refuses_a_d_that_varies():
    from adrswarm.policy import PolicyError, from_scenario

    with pytest.raises(PolicyError, match="D_act = 'Dx' varies in x; a task's command carries one D"):
        from_scenario(_closed_box("Dx", D_LINEAR, t_end=0.1))


def test_the_ito_walk_gathers_as_the_flux_scheme_says():
    """An Ito walk, ``q' = q + sqrt(2 D(q) dt) Z`` reflected at the walls (what a robot that draws
    its step with its local D does), against the flux scheme's stationary state in the same
    closed box: the walkers' final cells follow the FV cell masses (chi-square, 9 degrees of
    freedom, at the 1e-3 level: 27.88). Fickian diffusion (a uniform density) is far outside."""
    r = simulate(_closed_box("Dx", D_LINEAR), "macro", method="fv", fv={"advection": "flux", "refine": 2})
    c = r["concentration"].isel(time=-1).sel(species="A").values
    p = c / c.sum()
    rng = np.random.default_rng(7)
    n, dt = 20_000, 5e-4
    q = rng.random(n)
    for _ in range(int(8.0 / dt)):
        q = q + np.sqrt(2.0 * _D_at(q) * dt) * rng.standard_normal(n)
        q = np.where(q < 0.0, -q, q)
        q = np.where(q > 1.0, 2.0 - q, q)
    counts = np.histogram(q, bins=10, range=(0.0, 1.0))[0]
    chi2 = float(np.sum((counts - n * p) ** 2 / (n * p)))
    assert chi2 < 27.88, (chi2, counts, n * p)  # measured 6.9 (seeds 1, 2, 3: 4.3, 15.8, 15.8)
    uniform = float(np.sum((counts - n / 10) ** 2 / (n / 10)))
    assert uniform > 1000  # the walk is not Fickian: measured 4588


def _timed_walk(**extra):
    tables = {"Dt": {"axes": ["t"], "t": [0.0, 1.0], "values": [0.001, 0.003], "units": "m^2/s"}}
    return box_scenario(
        2,
        motions={"m": {"velocity": [0.0, 0.0], "D_act": "Dt"}},
        tables=tables,
        domain={"lower": [0.0, 0.0], "upper": [2.0, 2.0], "boundary": "reflecting"},
        initial=[
            {
                "species": "A",
                "region": {"shape": "rectangle", "lower": [0.9, 0.9], "upper": [1.1, 1.1]},
                "concentration": 1.0,
            }
        ],
        population={"n_robots": 20_000},
        time={"dt": 0.01, "t_end": 1.0, "output_every": 1.0},
        **extra,
    )


def test_micro_robots_step_with_the_d_of_the_step_start():
    """Each step's displacement has variance 2 D(t_n) dt per axis (Ito: D at the step's start),
    so after n steps the variance is 2 dt sum_n D(t_n) = 0.00398 here; 2e4 robots and two axes
    estimate it to sqrt(2 / 4e4) = 0.7 % (one standard error): held to four."""
    from adrswarm.micro.run import Simulation

    s = _timed_walk()
    sim = Simulation(s, s.options.micro, seed=3)
    start = sim.state.pos.copy()
    sim.advance(100)
    moved = sim.state.pos - start
    expected = 2 * 0.01 * sum(0.001 + 0.002 * n * 0.01 for n in range(100))
    np.testing.assert_allclose(expected, 0.00398)
    assert abs(np.mean(moved**2) / expected - 1) < 4 * np.sqrt(2 / moved.size)


def test_micro_refuses_a_d_of_time_where_sigma_is_planned_once():
    s = _timed_walk(
        species=[{"name": "A", "motion": "m"}, {"name": "F"}],
        reactions=[("A + F -> A + F", 1.0)],
    )
    with pytest.raises(ScenarioError, match="A's D varies, and the shortcut's encounter kernel"):
        simulate(s, "micro")


def test_micro_robots_gather_where_d_is_small_as_the_flux_scheme_says():
    """The micro model's Ito step in the closed box of the FV test: 2e4 robots' cells at t = 8
    against the FV stationary cell masses (chi-square, 9 degrees of freedom, 1e-3 level)."""
    s = _closed_box("Dx", D_LINEAR, t_end=8.0, population={"n_robots": 20_000}).replace(
        time={"dt": 5e-4, "t_end": 8.0, "output_times": [0.0, 8.0]}
    )
    fv = simulate(s, "macro", method="fv", fv={"advection": "flux", "refine": 2})
    c = fv["concentration"].isel(time=-1).sel(species="A").values
    p = c / c.sum()
    micro = simulate(s, "micro", seed=11, encounter="policy")
    cm = micro["concentration"].isel(time=-1).sel(species="A").values  # robots x m / V_c per cell
    n = 20_000
    counts = cm / cm.sum() * n
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)  # whole robots, none lost
    chi2 = float(np.sum((counts - n * p) ** 2 / (n * p)))
    assert chi2 < 27.88, (chi2, counts, n * p)  # measured 12.1 (seed 12: 5.8; a uniform density: 4455)
