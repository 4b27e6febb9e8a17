"""The co-moving FV scheme on general motion, against exact solutions (docs/model.md 8).

Rotation, a linear convergent field (Ornstein-Uhlenbeck), a gusting uniform wind, divergent
fields and two motions exchanging robots: each against a law that holds exactly for the PDE.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import adrswarm
from adrswarm.macro.fv.comoving import ComovingSolver
from adrswarm.macro.fv.plan import plan
from adrswarm.macro.fv.run import run
from adrswarm.options import MacroOptions
from adrswarm.scenario import Scenario


def fv_options(**fv):
    return MacroOptions(method="fv", fv=fv)


def disc_scenario(velocity, D=0.05, t_end=1.0, boundary="open", centre=(5.0, 7.0), radius=1.0, cells=20, times=None):
    """[0, 10]^2, one species A: concentration 1 on a disc, moved by ``velocity``."""
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [10.0, 10.0], "boundary": boundary},
            "motions": {"m": {"velocity": list(velocity), "D_act": D}},
            "species": [{"name": "A", "motion": "m"}],
            "initial": [
                {
                    "species": "A",
                    "region": {"shape": "disc", "center": list(centre), "radius": radius},
                    "concentration": 1.0,
                }
            ],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": t_end, "output_times": times or [0.0, t_end]},
            "output": {"cells": [cells, cells]},
        }
    )


def moments(ds, species="A", smooth=False):
    """Mass, mean [2] and covariance [2, 2] of a species' output field at each output time.

    From cell averages at the cell centres; the variances get the within-cell term: + h^2 / 12
    for a field constant in each cell (the initial data), - h^2 / 12 for a smooth one (then the
    averages' own offsets from the centres dominate: sum (x_c - m) c'(x_c) h^3 / 6 = -M h^2 / 6).
    """
    c = ds["concentration"].sel(species=species).values  # [t, y, x]
    x, y = ds["x"].values, ds["y"].values
    hx, hy = x[1] - x[0], y[1] - y[0]
    sign = -1.0 if smooth else 1.0
    X, Y = np.meshgrid(x, y)
    out = []
    for field in c:
        m = field.sum()
        if m == 0.0:  # a species not made yet: no moments
            out.append((0.0, np.full(2, np.nan), np.full((2, 2), np.nan)))
            continue
        mx, my = (field * X).sum() / m, (field * Y).sum() / m
        cxx = (field * (X - mx) ** 2).sum() / m + sign * hx**2 / 12
        cyy = (field * (Y - my) ** 2).sum() / m + sign * hy**2 / 12
        cxy = (field * (X - mx) * (Y - my)).sum() / m
        out.append((m * hx * hy, np.array([mx, my]), np.array([[cxx, cxy], [cxy, cyy]])))
    return out


@pytest.mark.parametrize("boundary", ["open", "reflecting"])
def test_a_rotation_carries_a_disc_round_and_back(boundary):
    """One turn of a solid-body rotation about the domain's centre brings the disc back: the
    field equals the one diffused without motion (the lattice heat flow is exact); the error
    falls at about second order as the cells halve. Open: the frame follows the disc's centre
    round its circle and only the spin about it is remapped; reflecting: the frame stays and the
    whole rotation is remapped."""
    period = 4.0
    omega = 2 * math.pi / period
    spin = disc_scenario([f"{-omega} * (y - 5)", f"{omega} * (x - 5)"], t_end=period, boundary=boundary)
    still = disc_scenario([0.0, 0.0], t_end=period, boundary=boundary)
    errors = []
    for refine in (1, 2):  # (refine 4 continues the trend: 0.027 with walls, a ratio of 4.8)
        a = run(spin, options=fv_options(refine=refine))
        b = run(still, options=fv_options(refine=refine))
        fa = a["concentration"].sel(species="A").isel(time=-1).values
        fb = b["concentration"].sel(species="A").isel(time=-1).values
        errors.append(np.abs(fa - fb).sum() / np.abs(fb).sum())
        total = (a["mass"] + a["left"]).sel(species="A").values
        np.testing.assert_allclose(total, total[0], rtol=1e-12)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.5), (errors, orders)  # a second-order scheme, still pre-asymptotic at first


def test_a_linear_convergent_field_keeps_the_analytic_mean_and_covariance():
    """v = -g (q - c) with diffusion D (Ornstein-Uhlenbeck): from any distribution at t1 the
    mean relaxes as c + (m1 - c) e^{-g (t - t1)} and each variance as var1 e^{-2 g (t - t1)} +
    (D / g)(1 - e^{-2 g (t - t1)}), the covariance as cov1 e^{-2 g (t - t1)}. The field is
    divergent (div v = -2 g). The moments are taken from t1 = 1, when diffusion has smoothed
    the initial disc, so that one within-cell correction holds at every time."""
    g, D, t1, t_end = 0.5, 0.1, 1.0, 3.0
    times = [0.0, 1.0, 1.5, 2.0, 3.0]
    velocity = [f"-{g} * (x - 5)", f"-{g} * (y - 5)"]
    for boundary in ("open", "reflecting"):
        sc = disc_scenario(
            velocity, D=D, t_end=t_end, centre=(3.0, 6.5), radius=0.8, cells=40, times=times, boundary=boundary
        )
        errors = []
        for refine in (1, 2):
            ds = run(sc, options=fv_options(refine=refine))
            _, (m1, mean1, cov1), *later = moments(ds, smooth=True)
            err = 0.0
            for t, (m, mean, cov) in zip(times[2:], later):
                decay = math.exp(-g * (t - t1))
                exact_mean = 5.0 + (mean1 - 5.0) * decay
                exact_cov = cov1 * decay**2 + np.eye(2) * (D / g) * (1 - decay**2)
                assert m == pytest.approx(m1, rel=1e-9)  # cells below the threshold (1e-12) are not output
                err = max(err, np.abs(mean - exact_mean).max() / np.abs(mean1 - 5.0).max())
                err = max(err, np.abs(cov - exact_cov).max() / exact_cov.max())
            errors.append(err)
        # The mean is second order; the variance converges at order 1.3-1.6 because the slope
        # limiter clips the peak (first order there) while the field keeps being compressed
        # (refine 4 gives 1.1-1.2 %).
        orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert errors[-1] < 0.04 and np.all(orders > 1.0), (boundary, errors, orders)


def test_a_gusting_uniform_wind_moves_the_swarm_exactly():
    """A wind the same everywhere but changing in time only shifts the solution: the mean
    position is m0 + int_0^t v exactly (the frame is that integral), and on its co-moving grid
    the swarm is, value for value, the one diffused without wind."""
    t_end = 2.0
    times = [0.0, 0.7, 1.3, 2.0]
    wind = ["0.8 + 0.5 * sin(2 * t)", "0.4 * cos(3 * t)"]
    # D small enough that nothing reaches a side in either run (the still one would lose its tail)
    setup = dict(D=0.01, t_end=t_end, centre=(4.0, 5.0), times=times)
    moved_sc, still_sc = disc_scenario(wind, **setup), disc_scenario([0.0, 0.0], **setup)
    options = fv_options(refine=4, dt=0.05)
    moved, still = run(moved_sc, options=options), run(still_sc, options=options)
    assert moved.attrs["fv_scheme"] == "comoving"
    for k, t in enumerate(times):
        shift = np.array([0.8 * t + 0.25 * (1 - math.cos(2 * t)), (0.4 / 3) * math.sin(3 * t)])
        np.testing.assert_allclose(moments(moved)[k][1], moments(still)[k][1] + shift, atol=1e-9)
    grids = []
    for sc in (moved_sc, still_sc):
        solver = ComovingSolver(sc, options.fv, plan(sc, options))
        solver.step_to(t_end, lambda: None)
        g = solver.grids[0]
        frame_cells = np.zeros((1, 200, 200))  # indexed by off0 + i (+ 50): the same frame cell in both
        ny, nx = solver.rob.shape[2:]
        frame_cells[:, 50 + g.off0[1] : 50 + g.off0[1] + ny, 50 + g.off0[0] : 50 + g.off0[0] + nx] = solver.rob[0]
        grids.append(frame_cells)
    np.testing.assert_allclose(grids[0], grids[1], rtol=0, atol=1e-12)


def two_motion_scenario(boundary="open", t_end=2.0, n_robots=None):
    """A and B switch into each other (A -> B at 0.5 / s, B -> A at 0.3 / s) and move
    differently: A spreads out from x = 4 (divergent), B drifts up-left."""
    data = {
        "domain": {"lower": [0.0, 0.0], "upper": [10.0, 10.0], "boundary": boundary},
        "motions": {
            "out": {"velocity": ["0.3 * (x - 4)", "0.2"], "D_act": 0.05},
            "drift": {"velocity": ["-0.5", "0.3 + 0.05 * x"], "D_act": 0.02},
        },
        "species": [{"name": "A", "motion": "out"}, {"name": "B", "motion": "drift"}],
        "reactions": [{"equation": "A -> B", "k": 0.5}, {"equation": "B -> A", "k": 0.3}],
        "initial": [
            {
                "species": "A",
                "region": {"shape": "rectangle", "lower": [3.0, 3.0], "upper": [5.0, 5.0]},
                "concentration": 1.0,
            }
        ],
        "population": {"mass": 4.0} if n_robots is None else {"n_robots": n_robots},
        "time": {"dt": 0.005, "t_end": t_end, "output_times": [0.0, 1.0, t_end]},
        "output": {"cells": [20, 20]},
    }
    return Scenario.from_dict(data)


@pytest.mark.parametrize("boundary", ["open", "reflecting", "periodic"])
def test_two_motions_exchanging_robots_conserve_them(boundary):
    ds = run(two_motion_scenario(boundary, t_end=3.0), options=fv_options(refine=2))
    total = (ds["mass"] + ds["left"]).sel(species=["A", "B"]).sum("species").values
    lost = ds.attrs["fv_mass_lost_off_grid"]  # spread past a robot grid's far end (also past the side)
    assert abs(total[-1] + lost - 4.0) <= 1e-12 * 4.0 and lost < 1e-4
    np.testing.assert_allclose(total[:-1], 4.0, rtol=1e-6)
    assert float(ds["concentration"].min()) >= -1e-12
    # the exchange is linear and the same everywhere: the masses follow the two-state ODE
    # (exactly only while nothing has left)
    if boundary != "open":
        k1, k2, t = 0.5, 0.3, 3.0
        b = 4.0 * k1 / (k1 + k2) * (1 - math.exp(-(k1 + k2) * t))
        assert float(ds["mass"].sel(species="B").isel(time=-1)) == pytest.approx(b, rel=1e-6)


def test_a_divergent_field_with_walls_conserves_the_foraging_stocks():
    """Foraging: robots S + C and items I + C + D are conserved (S + I -> C, C -> S + D), with a
    divergent homing field, a rotation, reflecting walls and robots switching motion."""
    sc = adrswarm.load_scenario(__import__("pathlib").Path(__file__).parents[3] / "examples" / "foraging.toml").replace(
        time={"dt": 0.01, "t_end": 4.0, "output_every": 1.0}
    )
    ds = run(sc, options=fv_options(refine=1))
    m = ds["mass"]
    for group in (["S", "C"], ["I", "C", "D"]):
        total = m.sel(species=group).sum("species").values
        np.testing.assert_allclose(total, total[0], rtol=1e-12, err_msg=str(group))
    assert float(m.sel(species="D").isel(time=-1)) > 0


def test_micro_and_macro_agree_on_two_motions_within_sampling_error():
    """Each robot switches as an independent two-state chain, so the micro count of B is
    Binomial(n, p(t)) with p from the macro model's mass; and each species' mean position in the
    micro model has the standard error of a mean of its robots' positions."""
    n = 20_000
    sc = two_motion_scenario("reflecting", t_end=2.0, n_robots=n)
    macro = run(sc, options=fv_options(refine=4))
    micro = adrswarm.simulate(sc, model="micro", seed=11)
    p = float(macro["mass"].sel(species="B").isel(time=-1) / macro["mass"].sel(species=["A", "B"]).isel(time=-1).sum())
    count_b = float(micro["count"].sel(species="B").isel(time=-1))
    assert abs(count_b - n * p) < 4.0 * math.sqrt(n * p * (1 - p))
    for s in ("A", "B"):
        (_, mean_macro, cov_macro) = moments(macro, s)[-1]
        (_, mean_micro, _) = moments(micro, s)[-1]
        count = float(micro["count"].sel(species=s).isel(time=-1))
        se = np.sqrt(np.diag(cov_macro) / count)
        # 4 standard errors, plus the second-order discretisation of cells of 0.125
        assert np.all(np.abs(mean_micro - mean_macro) < 4 * se + 0.01), (s, mean_micro, mean_macro, se)
