"""The finite-volume macro backend against exact results (issue 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erf

from adrswarm import Scenario
from adrswarm.macro.fv.diffusion import heat_stencil
from adrswarm.macro.fv.grid import block_mean
from adrswarm.macro.fv.plan import plan
from adrswarm.macro.fv.run import run
from adrswarm.options import MacroOptions, WellMixedOptions
from adrswarm.scenarios import pollination
from adrswarm.wellmixed import run as run_wellmixed


def fv_options(**fv) -> MacroOptions:
    return MacroOptions(method="fv", fv=fv)


def line_scenario(v=1.5, D=0.02, t_end=2.0, cells=50, boundary="open", velocity=None, box=(2.0, 3.0)):
    """1-D [0, 10]: one species A, concentration 1 on ``box``, drift v, diffusion D."""
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0], "upper": [10.0], "boundary": boundary},
            "motions": {"m": {"velocity": [velocity if velocity is not None else v], "D_act": D}},
            "species": [{"name": "A", "motion": "m"}],
            "initial": [
                {
                    "species": "A",
                    "region": {"shape": "rectangle", "lower": [box[0]], "upper": [box[1]]},
                    "concentration": 1.0,
                }
            ],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": t_end, "output_times": [0.0, t_end / 3, t_end]},
            "output": {"cells": [cells]},
        }
    )


def exact_box_cell_averages(edges, a, b, v, D, t):
    """Cell averages over ``edges`` of the box [a, b) (value 1) advected by v, diffused by D.

    c = (erf((x - a - v t) / s) - erf((x - b - v t) / s)) / 2, s = sqrt(4 D t); the average uses
    the antiderivative of erf, G(z) = z erf(z) + exp(-z^2) / sqrt(pi).
    """
    s = math.sqrt(4.0 * D * t)

    def integral(shift):
        z = (edges - shift) / s
        g = z * erf(z) + np.exp(-(z**2)) / math.sqrt(math.pi)
        return s * np.diff(g)

    return 0.5 * (integral(a + v * t) - integral(b + v * t)) / np.diff(edges)


def test_heat_kernel_is_the_semi_discrete_heat_stencil():
    for r in (0.0, 0.01, 0.3, 2.5):
        kern = heat_stencil(r)
        n = np.arange(len(kern)) - (len(kern) - 1) // 2
        assert kern.sum() == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(kern, kern[::-1], atol=1e-18)
        # exp(r L) of the 3-point Laplacian has variance exactly 2 r (the discrete random walk)
        assert (kern * n**2).sum() == pytest.approx(2.0 * r, rel=1e-7, abs=1e-12)
        assert np.all(kern >= 0)


@pytest.mark.parametrize("courant", [1.0, 0.7])
def test_box_pulse_matches_the_analytic_solution_with_second_order(courant):
    sc = line_scenario()
    errors = []
    for refine in (1, 2, 4):
        ds = run(sc, options=fv_options(refine=refine, courant=courant))
        edges = np.linspace(0.0, 10.0, 51)
        t = float(ds["time"][-1])
        exact = exact_box_cell_averages(edges, 2.0, 3.0, 1.5, 0.02, t)
        got = ds["concentration"].sel(species="A").isel(time=-1).values
        errors.append(np.abs(got - exact).sum() * 0.2)
        # mass is exact: the pulse never reaches the ends
        np.testing.assert_allclose(ds["mass"].sel(species="A").values, 1.0, rtol=1e-12)
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 2e-3
    assert np.all(order > 1.8), (errors, order)


def test_flux_scheme_converges_to_the_same_analytic_solution():
    sc = line_scenario(t_end=1.0)
    edges = np.linspace(0.0, 10.0, 51)
    errors = []
    for refine in (2, 4, 8):
        ds = run(sc, options=fv_options(refine=refine, advection="flux"))
        assert ds.attrs["fv_scheme"] == "flux"
        exact = exact_box_cell_averages(edges, 2.0, 3.0, 1.5, 0.02, 1.0)
        errors.append(np.abs(ds["concentration"].sel(species="A").isel(time=-1).values - exact).sum() * 0.2)
        np.testing.assert_allclose(ds["mass"].sel(species="A").values, 1.0, rtol=1e-12)
    assert errors[-1] < 0.25 * errors[0], errors  # MUSCL with a limiter: between first and second order


def test_flux_scheme_keeps_the_divergence_term():
    # v = a x, D = 0: the box [1, 2) of value 1 becomes exp(-a t) on [e^{a t}, 2 e^{a t});
    # mass is conserved and the first moment grows as e^{a t} (the - x div v term at work).
    a, t_end = 0.4, 1.5
    sc = line_scenario(velocity=f"{a} * x", D=0.0, t_end=t_end, box=(1.0, 2.0))
    ds = run(sc, options=fv_options(refine=8, advection="flux"))
    x = ds["x"].values
    c = ds["concentration"].sel(species="A").isel(time=-1).values
    np.testing.assert_allclose(ds["mass"].sel(species="A").values, 1.0, rtol=1e-12)
    moment = (x * c).sum() * 0.2
    assert moment == pytest.approx(1.5 * math.exp(a * t_end), rel=2e-3)
    inside = (x > math.exp(a * t_end) + 0.3) & (x < 2 * math.exp(a * t_end) - 0.3)
    np.testing.assert_allclose(c[inside], math.exp(-a * t_end), rtol=0.02)


def test_reflecting_walls_conserve_mass_and_both_schemes_agree():
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [8.0, 2.0], "boundary": ["open", "reflecting"]},
            "motions": {"m": {"velocity": [2.0, 0.0], "D_act": 0.05}},
            "species": [{"name": "A", "motion": "m"}],
            "initial": [
                {
                    "species": "A",
                    "region": {"shape": "rectangle", "lower": [1.0, 0.0], "upper": [2.0, 0.5]},
                    "concentration": 1.0,
                }
            ],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": 1.5, "output_every": 0.5},
            "output": {"cells": [16, 4]},
        }
    )
    co = run(sc, options=fv_options(refine=8))
    fl = run(sc, options=fv_options(refine=8, advection="flux"))
    assert co.attrs["fv_scheme"] == "comoving"
    np.testing.assert_allclose(co["mass"].sel(species="A").values, 0.5, rtol=1e-12)
    # open ends absorb: what is inside plus what left is the initial mass
    for ds in (co, fl):
        final = float(ds["mass"].sel(species="A").isel(time=-1) + ds["left"].sel(species="A").isel(time=-1))
        assert final == pytest.approx(0.5, rel=1e-12)
    # Across the flow only diffusion acts: the x-integrated profile is the box [0, 0.5) between
    # mirrors at y = 0 and y = 2, i.e. the boxes [4j - 0.5, 4j + 0.5) of the method of images.
    edges = np.linspace(0.0, 2.0, 5)
    exact = sum(exact_box_cell_averages(edges, 4 * j - 0.5, 4 * j + 0.5, 0.0, 0.05, 1.5) for j in range(-2, 3))
    for ds in (co, fl):
        profile = ds["concentration"].sel(species="A").isel(time=-1).sum("x").values * 0.5
        # second-order discretisation error at h = 1/16 against sigma = 0.39: about 1e-3
        np.testing.assert_allclose(profile, exact, atol=1.5e-3)


def uniform_periodic_scenario(t_end=2.0):
    """Everything uniform on a periodic box: the PDE solution is the well-mixed ODE solution."""
    everywhere = {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [2.0, 1.0]}
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [2.0, 1.0], "boundary": "periodic"},
            "motions": {"m": {"velocity": [0.7, 0.3], "D_act": 0.0}},
            "species": [{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}, {"name": "U"}, {"name": "P"}],
            "reactions": [
                {"equation": "A + U -> B + P", "k": 2.0},
                {"equation": "B -> A", "k": 0.5},
                {"equation": "P -> U", "k": 0.3},
            ],
            "initial": [
                {"species": "A", "region": everywhere, "concentration": 1.0},
                {"species": "U", "region": everywhere, "concentration": 0.8},
            ],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": t_end, "output_every": 0.25},
            "output": {"cells": [8, 4]},
        }
    )


@pytest.mark.parametrize("advection", ["comoving", "flux"])
@pytest.mark.parametrize("integrator", ["rk2", "rk4"])
def test_well_mixed_limit(advection, integrator):
    sc = uniform_periodic_scenario()
    ds = run(sc, options=fv_options(refine=2, advection=advection, reaction_integrator=integrator, dt=0.01))
    ref = run_wellmixed(sc, options=WellMixedOptions(rtol=1e-10, atol=1e-13))
    # RK global error ~ (k x dt)^p: 1e-4 (Heun) and 1e-8 (RK4) at dt = 0.01, k x <= 1.6; the
    # co-moving scheme also splits P -> U (stationary only) from the rest: Strang, O(dt^2) ~ 1e-5
    if integrator == "rk2":
        rtol = 2e-4
    else:
        rtol = 2e-5 if advection == "comoving" else 1e-7
    np.testing.assert_allclose(ds["mass"].values, ref["mass"].values, rtol=rtol, atol=1e-12)


def test_pollination_conserves_robots_and_flowers():
    sc = pollination("par1", t_end=2.5)
    ds = run(sc, options=fv_options(refine=2))
    m = ds["mass"]
    robots = (m + ds["left"]).sel(species=["B0", "B1", "B2", "B3"]).sum("species").values
    np.testing.assert_allclose(robots, 6.0, rtol=1e-12)  # the hive is 1 ft from x = 0: a tail leaves
    for k in (1, 2):
        np.testing.assert_allclose((m.sel(species=f"U{k}") + m.sel(species=f"P{k}")).values, 36.0, rtol=1e-12)
    assert float(ds["concentration"].min()) >= -1e-14
    assert ds.attrs["fv_mass_lost_off_grid"] < 1e-12
    assert ds.attrs["macro_method"] == "fv" and ds.attrs["fv_scheme"] == "comoving"
    assert '"refine": 2' in ds.attrs["options"]


def test_bad_configurations_are_refused_before_work():
    sc = line_scenario(velocity="0.5 * x")
    assert plan(sc, fv_options()).scheme == "comoving"  # any field: the residual is remapped
    with pytest.raises(ValueError, match="courant must be <= 1 for the flux scheme"):
        plan(sc, fv_options(advection="flux", courant=2.0))
    fast = pollination("par1", t_end=1.0, k=1e4)
    with pytest.raises(ValueError, match="too long for the reaction rates"):
        plan(fast, fv_options())
    with pytest.raises(Exception, match="refine"):
        fv_options(refine=0)


@pytest.mark.parametrize("advection", ["comoving", "flux"])
def test_robots_released_by_a_stationary_source(advection):
    # H -> H + A: a stationary hive releases mobile A at rate k H; A's mass grows as k M_H t.
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0], "upper": [10.0]},
            "motions": {"m": {"velocity": [1.0], "D_act": 0.01}},
            "species": [{"name": "A", "motion": "m"}, {"name": "H"}],
            "reactions": [{"equation": "H -> H + A", "k": 0.5}],
            "initial": [
                {"species": "H", "region": {"shape": "rectangle", "lower": [1.0], "upper": [2.0]}, "concentration": 1.0}
            ],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": 2.0, "output_every": 0.5},
            "output": {"cells": [20]},
        }
    )
    # the co-moving robot grid covers the whole domain as seen from its frame over the run
    ds = run(sc, options=fv_options(refine=2, advection=advection))
    assert ds.attrs["fv_scheme"] == advection
    # what is inside plus what left through the open sides is what the source made
    made = float(ds["mass"].sel(species="A").isel(time=-1) + ds["left"].sel(species="A").isel(time=-1))
    assert made + ds.attrs["fv_mass_lost_off_grid"] == pytest.approx(0.5 * 2.0, rel=1e-12)


def test_three_dimensional_pulse_with_fractional_shifts():
    # v has x and y components that are not whole cells per step: the overlap corners of two
    # axes are exercised; the exact solution is the product of three 1-D box solutions.
    v, D, t_end = (0.9, 0.35, 0.0), 0.01, 1.0
    box = {"shape": "rectangle", "lower": [1.0, 1.0, 1.5], "upper": [2.0, 2.0, 2.5]}
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0, 0.0], "upper": [4.0, 4.0, 4.0]},
            "motions": {"m": {"velocity": list(v), "D_act": D}},
            "species": [{"name": "A", "motion": "m"}],
            "initial": [{"species": "A", "region": box, "concentration": 1.0}],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": t_end, "output_times": [0.0, 0.37, t_end]},
            "output": {"cells": [8, 8, 8]},
        }
    )
    edges = np.linspace(0.0, 4.0, 9)
    errors = []
    for refine in (4, 8):
        ds = run(sc, options=fv_options(refine=refine, courant=0.6))
        assert ds["concentration"].dims == ("time", "species", "z", "y", "x")
        inside, left = ds["mass"].sel(species="A").values, ds["left"].sel(species="A").values
        np.testing.assert_allclose(inside + left, 1.0, rtol=1e-12)
        assert left.max() < 1e-9  # the lattice heat kernel's far tail at the open sides
        ex = [exact_box_cell_averages(edges, box["lower"][a], box["upper"][a], v[a], D, t_end) for a in range(3)]
        exact = ex[2][:, None, None] * ex[1][None, :, None] * ex[0][None, None, :]
        got = ds["concentration"].sel(species="A").isel(time=-1).values
        errors.append(np.abs(got - exact).sum() * 0.125)  # L1 error, relative to the unit mass
    # second order: cells of 1/8 and 1/16 are coarse against sigma = 0.14, so allow order >= 1.6
    assert errors[1] < 0.01 and errors[0] / errors[1] > 3.0, errors


@pytest.mark.parametrize("v, D", [(1.5, 0.02), (0.3, 0.2)])
def test_split_diffusion_converges_to_the_analytic_solution(v, D):
    """The flux scheme with diffusion split off (exact lattice heat kernel, Strang half steps)
    against the exact box pulse, advection- and diffusion-dominated, as refine doubles."""
    sc = line_scenario(v=v, D=D, t_end=1.0, box=(4.0, 5.0))
    edges = np.linspace(0.0, 10.0, 51)
    exact = exact_box_cell_averages(edges, 4.0, 5.0, v, D, 1.0)
    errors = {}
    for mode in ("split", "coupled"):
        errors[mode] = []
        for refine in (2, 4, 8):
            ds = run(sc, options=fv_options(refine=refine, advection="flux", diffusion=mode))
            got = ds["concentration"].sel(species="A").isel(time=-1).values
            errors[mode].append(np.abs(got - exact).sum() * 0.2)
            np.testing.assert_allclose(ds["mass"].sel(species="A").values, 1.0, rtol=1e-9)
    split, coupled = np.array(errors["split"]), np.array(errors["coupled"])
    assert split[-1] < 0.25 * split[0], errors
    # Splitting adds an O(dt^2) error on top of the same spatial scheme: no worse than coupled + 50 %.
    assert np.all(split < 1.5 * coupled + 1e-6), errors


def test_auto_splits_diffusion_only_where_it_would_limit_the_step():
    diffusive = plan(line_scenario(v=0.3, D=0.5), fv_options(refine=4, advection="flux"))
    advective = plan(line_scenario(v=1.5, D=0.02), fv_options(refine=4, advection="flux"))
    assert diffusive.split_diffusion and not advective.split_diffusion
    coupled = plan(line_scenario(v=0.3, D=0.5), fv_options(refine=4, advection="flux", diffusion="coupled"))
    assert not coupled.split_diffusion and coupled.dt_max < diffusive.dt_max
    assert not plan(pollination(), fv_options()).split_diffusion  # the co-moving scheme never splits this way


def test_reaction_step_bound_counts_a_reactant_consumed_twice(make_box):
    """``A + A -> B`` at k = 100, x_A = 1, dt = 0.01: the loss rate is 4 k x_A = 400, so
    lambda dt = 4 > 2.785 (RK4) and the step is refused. Without the stoichiometry (2 k x_A)
    it would be 2 and pass."""
    from adrswarm.macro.fv.plan import check

    species = [{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}]
    sc = make_box(reactions=[("A + A -> B", 100.0)], species=species)
    problems = check(sc, sc.options.macro)
    assert any("too long for the reaction rates" in p and "lambda dt = 4" in p for p in problems), problems
    ok = make_box(reactions=[("A + A -> B", 60.0)], species=species)  # lambda dt = 2.4
    assert check(ok, ok.options.macro) == []


def test_block_means_of_the_whole_field_and_of_a_box_are_one_computation():
    # 2-D, refine 3: fine [2, 1, 12, 18] onto 4 x 6 output cells; the mean of each 3 x 3 block
    # (sums of v / 9 in cell order: numpy's mean to rounding), and a box recomputed alone gives
    # exactly the whole field's means there and leaves the other cells as they were
    fine = np.random.default_rng(3).random((2, 1, 12, 18))
    whole = block_mean(fine, 3, 2)
    np.testing.assert_allclose(whole, fine.reshape(2, 1, 4, 3, 6, 3).mean(axis=(3, 5)), rtol=1e-14)
    part = np.full_like(whole, -1.0)
    block_mean(fine, 3, 2, (np.array([1, 2, 0]), np.array([4, 3, 1])), part)  # x 1..3, y 2 (x, y, z)
    np.testing.assert_array_equal(part[:, :, 2:3, 1:4], whole[:, :, 2:3, 1:4])
    part[:, :, 2:3, 1:4] = -1.0
    assert (part == -1.0).all()


def test_the_reacting_cells_are_those_of_the_box_holding_a_stationary_reactant():
    """reacting_cells against numpy: in a box of the pollination flowers (some cells zeroed,
    one holding only W, a product that no reaction consumes), row by row, x ascending; every
    cell of the box when a reaction has mobile reactants only."""
    from adrswarm.macro.fv import compiled as _k
    from adrswarm.macro.fv.reactions import split_network

    sc = pollination()
    is_mob = np.array([s.motion is not None for s in sc.species])
    net = split_network(sc.network, is_mob).mobile
    rng = np.random.default_rng(3)
    fix = rng.random((int((~is_mob).sum()), 1, 12, 20)) * (rng.random((1, 1, 12, 20)) < 0.3)
    w = sc.species_names.index("W") - int(is_mob.sum())  # W's row among the stationary species
    fix[:, 0, 5, 7] = 0.0
    fix[w, 0, 5, 7] = 1.0  # a product only: no reaction can run there
    j_lo, j_hi = np.array([3, 2, 0]), np.array([17, 10, 1])
    row_ptr = np.zeros((j_hi[1] - j_lo[1]) + 1, dtype=np.int64)
    cols = _k.reacting_cells(fix, j_lo, j_hi, net, row_ptr)
    reactant = np.array([net.is_reactant[s] for s in np.flatnonzero(~is_mob)])
    holds = np.any(fix[reactant, 0] != 0.0, axis=0)
    for q, fy in enumerate(range(j_lo[1], j_hi[1])):
        expected = [fx for fx in range(j_lo[0], j_hi[0]) if holds[fy, fx]]
        assert cols[row_ptr[q] : row_ptr[q + 1]].tolist() == expected
    assert 7 not in cols[row_ptr[3] : row_ptr[4]].tolist()  # row y = 5: W alone does not count
    every = _k.reacting_cells(fix, j_lo, j_hi, net._replace(any_mobile_only=True), row_ptr)
    assert every.tolist() == list(range(j_lo[0], j_hi[0])) * (j_hi[1] - j_lo[1])
