"""The macro model through ``adrswarm.simulate``: the paper's pollination setup, the well-mixed
limit, Result schema, options and errors."""

import functools
import json

import numpy as np
import pytest

import adrswarm
from adrswarm.scenario import Scenario, ScenarioError
from adrswarm.scenarios import pollination
from adrswarm.simulate import check

ROBOTS = ["B0", "B1", "B2", "B3"]
# (method, integrator, dt): the paper's Euler at the scenario's dt, and the RK schemes.
SCHEMES = [("paper", "euler", None), ("sph", "rk2", 0.005), ("sph", "rk4", 0.02)]


def _options(method, integrator, dt):
    return {"method": method} if method == "paper" else {"method": method, "integrator": integrator, "dt": dt}


@functools.cache
def _flight(scheme):
    sc = pollination("par1", output_every=0.5)
    return sc, adrswarm.simulate(sc, model="macro", **_options(*scheme))


@pytest.fixture(scope="module", params=SCHEMES, ids=[s[1] for s in SCHEMES])
def flight(request):
    return _flight(request.param)


def test_pollination_uses_the_paper_particle_sets(flight):
    sc, res = flight
    sets = json.loads(res.attrs["particle_sets"])
    assert sets["flight"]["particles"] == 53 * 35 and sets["stationary"]["particles"] == 101 * 37
    assert sets["flight"]["region"] == [[-11.0, 0.0], [15.0, 17.0]]
    assert sets["flight"]["rigid"] and not sets["stationary"]["moving"]
    # Hive: 4 x 6 B particles of volume ~1/4 ft^2 at x_B0 = 1 -> robot mass 6 (model.md 5.5);
    # the lattice-sum error of n in 2-D (< 2e-4) is the only difference.
    assert float(res["mass"].sel(species="B0").isel(time=0)) == pytest.approx(6.0, rel=2e-4)
    assert float(res["mass"].sel(species="U1").isel(time=0)) == pytest.approx(36.0, rel=2e-3)
    assert res.attrs["model"] == "macro" and res.attrs["n_particles"] == 53 * 35 + 101 * 37
    stab = json.loads(res.attrs["stability"])
    assert stab["dt_max"] > res.attrs["dt"]


def test_pollination_conserves_robots_and_flowers(flight):
    sc, res = flight
    m = res["mass"]
    # Reactions conserve B0+..+B3 pointwise; diffusion conserves mass where n is uniform, and the
    # robots stay > 4 h from the edges of set B, so only round-off (measured 1.2e-11) is left.
    # The swarm flies past x = 50 at the end: what is past the side is in left (model.md 9).
    robots = (m + res["left"]).sel(species=ROBOTS).sum("species").values
    np.testing.assert_allclose(robots, robots[0], rtol=1e-9)
    assert float(res["left"].sel(species=ROBOTS).sum("species").isel(time=-1)) > 5.9
    for k in (1, 2):
        total = (m.sel(species=f"U{k}") + m.sel(species=f"P{k}")).values
        np.testing.assert_allclose(total, total[0], rtol=1e-12)
    final = m.isel(time=-1)
    assert float(final.sel(species="P1")) > 0 and float(final.sel(species="P2")) > float(final.sel(species="P1"))
    assert float(final.sel(species="W")) > 0 and np.all(m.values >= -1e-12)


def test_output_grid_takes_f_particle_values_on_cell_centres(flight):
    sc, res = flight
    # Every cell centre (0.5 + i, 0.5 + j) is an F particle (dr = 0.5 from 0), so the flower
    # fields on the grid are the particle values: at t = 0, exactly the initial 0.375 and 0.
    u1 = res["concentration"].sel(species="U1").isel(time=0).values
    np.testing.assert_array_equal(u1, sc.initial_concentration()[sc.species_names.index("U1")])
    assert np.isclose(u1.max(), 0.375)


def test_schemes_agree():
    # The whole flight with rk4 at dt = 0.02 against rk2 at dt = 0.005: both far below Euler's
    # O(dt) error (0.2 %), so the final masses agree to 2e-4 (measured 4e-5); Euler to 1 %.
    (_, euler), (_, rk2), (_, rk4) = (_flight(s) for s in SCHEMES)
    for s in ("P1", "P2", "W", "B3"):
        ref = float(rk4["mass"].sel(species=s)[-1])
        assert float(rk2["mass"].sel(species=s)[-1]) == pytest.approx(ref, rel=2e-4)
        assert float(euler["mass"].sel(species=s)[-1]) == pytest.approx(ref, rel=1e-2)


def _uniform_scenario():
    """Mobile A, B (uniform drift, D = 0) and stationary S, P, uniform over the whole domain."""
    everywhere = {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [20.0, 20.0]}
    return Scenario(
        domain={"lower": [0.0, 0.0], "upper": [20.0, 20.0]},
        motions={"drift": {"velocity": [0.5, 0.25]}},
        species=[{"name": "A", "motion": "drift"}, {"name": "B", "motion": "drift"}, {"name": "S"}, {"name": "P"}],
        reactions=[
            {"equation": "A + S -> B + S", "k": 0.3},
            {"equation": "B -> A", "k": 0.1},
            {"equation": "B + S -> P", "k": 0.2},
        ],
        initial=[
            {"species": "A", "region": everywhere, "concentration": 1.0},
            {"species": "S", "region": everywhere, "concentration": 0.5},
        ],
        population={"mass": 1e-3},
        time={"dt": 0.01, "t_end": 2.0, "output_every": 1.0},
        output={"cells": [20, 20]},
    )


@pytest.mark.parametrize(
    "method, integrator, dt, tol",
    [
        # Euler's global error ~ dt/2 * T * max|x''| ~ 1e-3 (measured 3.2e-4); the RK schemes leave
        # the lattice-sum error of the cross-set interpolation (n is off by < 2e-4; measured 1.3e-5).
        ("paper", "euler", None, 1e-3),
        ("sph", "rk2", 0.01, 1e-4),
        ("sph", "rk4", 0.05, 1e-4),
    ],
)
def test_no_diffusion_uniform_fields_reproduce_well_mixed(method, integrator, dt, tol):
    sc = _uniform_scenario()
    macro = adrswarm.simulate(sc, model="macro", **_options(method, integrator, dt))
    wm = adrswarm.simulate(sc, model="wellmixed")
    # Cells whose centre is > 2 supports + the drift (1.1 ft) from the edges of the initial block.
    inner = dict(x=slice(6, 14), y=slice(6, 14))
    c = macro["concentration"].sel(**inner)
    ref = wm["concentration"].sel(**inner)
    np.testing.assert_allclose(c.values, ref.values, rtol=0, atol=tol)  # values are O(1)
    diff = adrswarm.compare(macro, wm)  # same output grid and times: the Result schema matches
    assert set(diff["species"].values) == {"A", "B", "S", "P"}


def test_reflecting_boundaries_are_refused():
    with pytest.raises(ScenarioError, match="'reflecting' on the lower side of axis 0 is not implemented"):
        adrswarm.simulate(pollination(boundary="reflecting"), model="macro", method="paper")


def test_periodic_pollination_conserves_and_wraps():
    # Periodic in x and y: the sets tile the field (100 x 36 each), the swarm flies out on the
    # right and back in on the left. n is the same at every particle of a periodic lattice, so
    # the harmonic-mean Laplacian conserves mass exactly (round-off only).
    sc = pollination("par1", boundary="periodic", t_end=8.0, output_every=2.0)  # default sets
    res = adrswarm.simulate(sc, model="macro", method="sph", integrator="rk4", dt=0.02)
    sets = json.loads(res.attrs["particle_sets"])
    assert sets["flight"]["particles"] == 100 * 36 and sets["flight"]["region"] == [[0.0, 0.0], [49.5, 17.5]]
    m = res["mass"]
    robots = m.sel(species=ROBOTS).sum("species").values
    np.testing.assert_allclose(robots, robots[0], rtol=1e-12)
    for k in (1, 2):
        total = (m.sel(species=f"U{k}") + m.sel(species=f"P{k}")).values
        np.testing.assert_allclose(total, total[0], rtol=1e-12)
    # At t = 8 s the swarm (hive x = 1..3, v t = 65.6 ft) has wrapped once: it sits near x = 17.
    b = res["concentration"].sel(species=ROBOTS).sum("species").isel(time=-1).sum("y")
    assert 15.0 < float(b["x"][int(np.argmax(b.values))]) < 20.0


def test_periodic_errors():
    paper_sets = pollination().options.macro.particle_sets
    with pytest.raises(ScenarioError, match="must span \\[0, 49.5\\]"):
        adrswarm.simulate(
            pollination(boundary="periodic", t_end=0.1), model="macro", method="paper", particle_sets=paper_sets
        )
    odd = pollination(boundary="periodic", t_end=0.1, field_size=(50.25, 18.0))
    with pytest.raises(ScenarioError, match="whole number of lattice spacings"):
        adrswarm.simulate(odd, model="macro", method="paper")
    swirl = _uniform_scenario().replace(
        domain={"lower": [0.0, 0.0], "upper": [20.0, 20.0], "boundary": "periodic"},
        motions={"drift": {"velocity": ["0.1 * y", 0.0]}},
    )
    with pytest.raises(ScenarioError, match="does not depend on position"):
        adrswarm.simulate(swirl, model="macro", method="paper")


def test_stability_bound_is_enforced_and_named():
    sc = pollination("par1", t_end=1.0)
    bound = r"dt = 0.5 exceeds the stable step 0.18\d* of integrator 'rk4'.*reaction bound"
    with pytest.raises(ScenarioError, match=bound):
        adrswarm.simulate(sc, model="macro", method="sph", integrator="rk4", dt=0.5)
    fast = _uniform_scenario().replace(motions={"drift": {"velocity": [0.5, 0.25], "D_act": 50.0}})
    with pytest.raises(ScenarioError, match="diffusion bound"):
        adrswarm.simulate(fast, model="macro", method="sph", integrator="euler", dt=0.05)


def test_option_errors():
    sc = pollination("par1", t_end=0.1)
    with pytest.raises(ScenarioError, match="integrator must be 'euler' with method='paper'"):
        adrswarm.simulate(sc, model="macro", method="paper", integrator="rk4")
    with pytest.raises(ScenarioError, match="dt must be unset with method='paper'"):
        adrswarm.simulate(sc, model="macro", method="paper", dt=0.001)
    with pytest.raises(ScenarioError, match="particle_sets.wind: not a motion name"):
        adrswarm.simulate(sc, model="macro", method="paper", particle_sets={"wind": {"lower": [0, 0], "upper": [1, 1]}})
    with pytest.raises(ScenarioError, match="must have 2 components"):
        adrswarm.simulate(sc, model="macro", method="paper", particle_sets={"flight": {"lower": [0], "upper": [1]}})
    # particle sets asked for in the same call as the finite-volume method (the default), which
    # does not read them: refused before work instead of silently ignored
    sets = {"flight": {"lower": [-11.0, 0.0], "upper": [15.0, 17.0]}}
    for kwargs in ({}, {"method": "fv"}):
        with pytest.raises(ScenarioError, match=r'option particle_sets applies to the SPH methods .* add method="sph"'):
            adrswarm.simulate(sc, model="macro", particle_sets=sets, **kwargs)
        assert "particle_sets applies to the SPH methods" in check(sc, model="macro", particle_sets=sets, **kwargs)[0]
    assert check(sc, model="macro", method="sph", particle_sets=sets) == []


def test_default_regions_cover_initial_conditions_with_margin():
    from adrswarm.macro.sph.run import particle_regions
    from adrswarm.options import MacroOptions

    sc = pollination("par1")
    regions = particle_regions(sc, MacroOptions())
    lo, hi = regions["flight"]
    # Hive [1, 3] x [7, 10] grown by 2 kappa h + 4 sqrt(2 D t_end) = 4 + 1.8 ft, snapped to dr.
    np.testing.assert_allclose(lo, [-5.0, 1.0])
    np.testing.assert_allclose(hi, [9.0, 16.0])
    np.testing.assert_allclose(regions["stationary"][0], [0, 0])
    np.testing.assert_allclose(regions["stationary"][1], [50, 18])


def test_default_sets_give_the_same_flight_as_the_paper_sets():
    # The smaller default set B ends 6 ft from the hive (1.8 ft of margin past two supports),
    # which cuts only far SPH diffusion tails: the masses differ by < 1e-10 relative (measured
    # 1.1e-10; tiny masses such as P1 ~ 1e-20 by < 1e-19 absolute).
    sc = pollination("par1", t_end=2.0, output_every=1.0)
    paper = adrswarm.simulate(sc, model="macro", method="paper")
    default = adrswarm.simulate(sc.with_options("macro", particle_sets={}), model="macro", method="paper")
    np.testing.assert_allclose(default["mass"].values, paper["mass"].values, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("dim", [1, 3])
def test_one_and_three_dimensional_scenarios(dim):
    # A drifting, diffusing swarm A over a stationary target S: A + S -> B + S, B -> A.
    # A + B is conserved pointwise by the reactions and by diffusion away from the set's edges
    # (the default set keeps two supports of margin: drift measured 1e-9 in 1-D).
    L = 12.0 if dim == 1 else 6.0
    box = {"shape": "rectangle", "lower": [1.0] * dim, "upper": [3.0] * dim}
    target = {"shape": "rectangle", "lower": [3.0] * dim, "upper": [5.0] * dim}
    sc = Scenario(
        domain={"lower": [0.0] * dim, "upper": [L] * dim},
        motions={"m": {"velocity": [1.0] + [0.0] * (dim - 1), "D_act": 0.05}},
        species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}, {"name": "S"}],
        reactions=[{"equation": "A + S -> B + S", "k": 2.0}, {"equation": "B -> A", "k": 0.3}],
        initial=[
            {"species": "A", "region": box, "concentration": 1.0},
            {"species": "S", "region": target, "concentration": 0.5},
        ],
        population={"mass": 1e-3},
        time={"dt": 0.01, "t_end": 2.0, "output_every": 1.0},
        output={"cells": [int(L)] * dim},
    )
    # In 3-D a coarser lattice (h0 = 1.5: dr = 2/3 ft) keeps the test cheap.
    h0 = 2.0 if dim == 1 else 1.5
    res = adrswarm.simulate(sc, model="macro", method="sph", integrator="rk2", dt=0.02, h0=h0)
    assert res["concentration"].shape == (3, 3) + (int(L),) * dim
    m = res["mass"]
    # the default set reaches past x = 0, where the swarm's diffused tail counts in left
    robots = (m + res["left"]).sel(species=["A", "B"]).sum("species").values
    np.testing.assert_allclose(robots, robots[0], rtol=1e-8)
    assert float(m.sel(species="B")[-1]) > 0
    np.testing.assert_allclose(m.sel(species="S").values, float(m.sel(species="S")[0]), rtol=1e-14)


def test_paper_initial_particles():
    from adrswarm.macro.sph.run import build_system

    sc = pollination("par1")
    system = build_system(sc, sc.options.macro)
    sta, fly = system.sets
    assert (sta.name, fly.name) == ("stationary", "flight")
    b0 = fly.values[:, list(fly.species).index(sc.species_names.index("B0"))]
    assert np.count_nonzero(b0 == 1.0) == 24 and np.count_nonzero(b0) == 24  # 4 x 6 in the hive
    u1 = sta.values[:, list(sta.species).index(sc.species_names.index("U1"))]
    assert np.count_nonzero(u1) == 6 * 64 and np.allclose(u1[u1 > 0], 0.375)  # 8 x 8 per canopy
