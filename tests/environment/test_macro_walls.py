"""The finite-volume model among obstacles, against exact results: conservation, uniform
equilibrium over the free area, the exponential layer at a wall, an absorbing disc's exit time."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

import adrswarm
from adrswarm.macro.fv.flux import FluxSolver
from adrswarm.macro.fv.plan import plan
from adrswarm.options import ModelOptions
from box_scenarios import box_scenario

CLOSED = {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": "reflecting"}
HOLES = [
    {"shape": "rectangle", "lower": [0.2, 0.2], "upper": [0.4, 0.5]},
    {"shape": "disc", "center": [0.7, 0.7], "radius": 0.12},
    {"shape": "polygon", "vertices": [[0.6, 0.1], [0.9, 0.15], [0.75, 0.35], [0.7, 0.2]]},
]


def _solver(s, **fv):
    options = ModelOptions(macro={"method": "fv", "fv": fv}).macro
    return FluxSolver(s, options.fv, plan(s, options))


def test_mass_conserved_to_rounding_in_a_closed_domain_with_holes():
    s = box_scenario(
        domain=CLOSED,
        obstacles=HOLES,
        time={"dt": 0.01, "t_end": 2.0, "output_every": 0.5},
        motions={"m": {"velocity": ["0.3 * sin(6 * y)", "0.2 * cos(5 * x)"], "D_act": 0.005}},
    )
    r = adrswarm.simulate(s, model="macro", method="fv", fv={"refine": 4})
    mass = r["mass"].values[:, 0]
    # float64 sums over 1.6e4 cells and 1e3 steps: rounding ~ 1e-16 per operation
    assert np.all(np.abs(mass - mass[0]) < 1e-12 * mass[0])
    assert r.attrs["fv_scheme"] == "flux"
    # nothing ever enters a blocked fine cell
    solver = _solver(s, refine=4)
    solver.step_to(2.0, lambda: None)
    assert np.all(solver.x[0][solver.blocked > 0] == 0.0)
    assert solver.x[0].sum() * solver.volume == pytest.approx(mass[0], rel=1e-12)


def _blob(boundary, reactions=(), species=None, initial=()):
    """A swarm (A) launched from a small square, drifting past the holes for 1.5 time units."""
    return box_scenario(
        domain={**CLOSED, "boundary": boundary},
        obstacles=HOLES,
        reactions=reactions,
        species=species,
        initial=[
            {
                "species": "A",
                "concentration": 1.0,
                "region": {"shape": "rectangle", "lower": [0.02, 0.55], "upper": [0.12, 0.65]},
            },
            *initial,
        ],
        time={"dt": 0.01, "t_end": 1.5, "output_every": 0.5},
        motions={"m": {"velocity": [0.4, "0.1 * sin(6 * x)"], "D_act": 0.002}},
    )


def test_active_box_keeps_mass_to_rounding_in_a_closed_domain():
    solver = _solver(_blob("reflecting"), refine=4)
    mass0 = solver.x[0].sum()
    sizes = []
    for t in (0.05, 0.5, 1.0, 1.5):
        solver.step_to(t, lambda: None)
        lo, hi = solver.box
        sizes.append(np.prod(hi - lo) / np.prod(solver.grid_n))
        assert abs(solver.x[0].sum() - mass0) < 1e-12 * mass0
    # the box starts around the swarm (a tenth of the side, widened by the reach of the steps:
    # 0.32 of the cells at t = 0.05) and grows with the spread of its tails above 1e-9 of the
    # peak (the whole square by t = 1): mass is conserved while it is partial and after
    assert sizes[0] < 0.5 and sizes[-1] == 1.0


def test_active_box_agrees_with_every_cell_within_the_threshold():
    # an open domain, a flower species F and a reaction: the box against every cell
    # (threshold 0); what the box leaves out is below 1e-9 of the peak in each cell
    s = _blob(
        "open",
        reactions=[("A + F -> A + P", 5.0)],
        species=[{"name": "A", "motion": "m"}, {"name": "F"}, {"name": "P"}],
        initial=[
            {
                "species": "F",
                "concentration": 1.0,
                "region": {"shape": "rectangle", "lower": [0.5, 0.0], "upper": [0.6, 1.0]},
            }
        ],
    )
    th, top, area, t_end, k, perimeter = 1e-9, 1.0, 1.0, 1.5, 5.0, 4.0
    v = 0.4 + 0.1 + 0.002 / 0.025  # the speeds along x and y plus D / h: a face's flux per concentration
    runs = [adrswarm.simulate(s, model="macro", method="fv", fv={"refine": 4, "threshold": x}) for x in (th, 0.0)]
    # Bound on what the box leaves out, in mass: the A kept in cells below the threshold (th top
    # area), the reaction it skips there (k th top F t_end area, F <= 1) and the flux through
    # the box's ends (v th top perimeter t_end)
    bound = th * top * area * (1 + k * t_end) + v * th * top * perimeter * t_end
    for var in ("mass", "left"):
        a, b = runs[0][var].values, runs[1][var].values
        assert np.all(np.abs(a - b) <= bound)
    assert runs[1]["mass"].sel(species="P").values[-1] > 0.01  # the reaction ran


def test_pure_diffusion_tends_to_uniform_over_the_free_area():
    s = box_scenario(
        domain=CLOSED,
        obstacles=HOLES,
        time={"dt": 0.01, "t_end": 120.0, "output_times": [120.0]},
        initial=[
            {
                "species": "A",
                "concentration": 1.0,
                "region": {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [0.2, 1.0]},
            }
        ],
        motions={"m": {"velocity": [0.0, 0.0], "D_act": 0.02}},
    )
    solver = _solver(s, refine=2)
    total = solver.x.sum()
    free = solver.blocked == 0
    uniform = total / np.count_nonzero(free)
    deviation = []
    for t in (40.0, 80.0, 120.0):
        solver.step_to(t, lambda: None)
        deviation.append(np.max(np.abs(solver.x[0][free] - uniform)) / uniform)
    # the slowest mode decays exponentially: equal factors over equal times (7e-3 at t = 40
    # here, the holes slow it), so the deviation falls geometrically to the uniform density
    factor = deviation[1] / deviation[0]
    assert factor < 0.1 and deviation[2] / deviation[1] == pytest.approx(factor, rel=0.05)
    assert deviation[2] < 1e-5
    assert np.all(solver.x[0][~free] == 0.0)


@pytest.mark.parametrize("refine", [4, 8])
def test_drift_against_a_reflecting_wall_gives_the_exponential_layer(refine):
    # as the micro test: v = -0.2 toward the wall at x = 0.5, D = 0.01, layer length 0.05
    D, v = 0.01, 0.2
    s = box_scenario(
        domain=CLOSED,
        obstacles=[{"shape": "rectangle", "lower": [-0.1, -0.1], "upper": [0.5, 1.1]}],
        motions={"m": {"velocity": [-v, 0.0], "D_act": D}},
        time={"dt": 0.01, "t_end": 20.0, "output_times": [20.0]},
        output={"cells": [20, 1]},
    )
    solver = _solver(s, refine=refine, limiter="upwind")
    solver.step_to(20.0, lambda: None)
    c = solver.x[0, 0, 0]
    h = 1.0 / (20 * refine)
    x = (np.arange(len(c)) + 0.5) * h
    free = x > 0.5
    # The first-order upwind scheme's steady state is exactly geometric: c_{i+1} / c_i =
    # 1 / (1 + v h / D) (zero net flux v c_{i+1} = D (c_{i+1} - c_i) / h across every face), the
    # lattice form of exp(-v d / D); after 8 transits of the free half (0.5 / v = 2.5) it holds to 1e-6.
    ratio = c[free][1:12] / c[free][:11]
    assert np.allclose(ratio, 1.0 / (1.0 + v * h / D), rtol=1e-6)
    # and the layer's mean depth tends to D / v at first order in h
    d = x[free] - 0.5
    mean = np.sum(d * c[free]) / np.sum(c[free])
    assert abs(mean - D / v) < 1.1 * (v * h / D) * D / v / 2 + 1e-9


def _annulus_mean_exit_time(a, b, D):
    """Mean exit time through an absorbing circle r = a inside a reflecting one r = b, averaged
    over a uniform start: T(r) = ((a^2 - r^2) + 2 b^2 ln(r / a)) / (4 D) solves D lap T = -1."""

    def t_of(r):
        return ((a * a - r * r) + 2 * b * b * np.log(r / a)) / (4 * D)

    integral, _ = quad(lambda r: t_of(r) * 2 * np.pi * r, a, b)
    return integral / (np.pi * (b * b - a * a))


def _circle(c, r, n=256):
    t = 2 * np.pi * np.arange(n) / n
    return [[c[0] + r * np.cos(u), c[1] + r * np.sin(u)] for u in t]


@pytest.mark.slow
def test_absorbing_disc_mean_exit_time_against_the_analytic_one():
    a, b, D = 0.1, 0.4, 0.02
    exact = _annulus_mean_exit_time(a, b, D)  # 3.4 time units
    errors = []
    for refine in (2, 4):
        s = box_scenario(
            domain={"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": "reflecting"},
            outline={"vertices": _circle((0.5, 0.5), b)},
            obstacles=[{"shape": "disc", "center": [0.5, 0.5], "radius": a, "kind": "absorbing"}],
            motions={"m": {"velocity": [0.0, 0.0], "D_act": D}},
            time={"dt": 0.05, "t_end": 10.0, "output_every": 0.25},
            output={"cells": [40, 40]},
        )
        r = adrswarm.simulate(s, model="macro", method="fv", fv={"refine": refine})
        mass = r["mass"].values[:, 0]
        t = r["time"].values
        left = r["left"].values[:, 0]
        assert np.allclose(mass + left, mass[0], rtol=1e-12)  # what is lost is in left, exactly
        survival = mass / mass[0]
        # the tail beyond t_end decays like exp(-t / tau), tau from the last outputs: by
        # t_end = 10 (3 tau, 4 % left) only the slowest mode is left, so the mean equals that of a
        # run to t_end = 40 to 3e-5 relative (refine 2, measured), far below the errors compared
        tau = (t[-1] - t[-20]) / np.log(survival[-20] / survival[-1])
        mean = np.trapezoid(survival, t) + survival[-1] * tau
        errors.append(abs(mean - exact) / exact)
    # first order in h: the staircase of both circles; the finer grid halves the error about
    assert errors[1] < 0.7 * errors[0] and errors[1] < 0.03, errors
