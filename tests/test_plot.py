"""Plots of saved Results: shared colour scales, labelled axes, the ``adrswarm plot`` command."""

import numpy as np
import pytest
from click.testing import CliRunner

from adrswarm.cli import main
from adrswarm.plot import panel_list, plot_fields, plot_mass_bands, plot_masses
from adrswarm.result import make_result, save_result
from adrswarm.scenarios import pollination
from adrswarm.simulate import simulate


@pytest.fixture(scope="module")
def pair():
    """Two Results on one grid whose fields differ by a known factor of 2."""
    sc = pollination("par1", n_robots=1000, t_end=1.0, output_every=0.5)
    a = simulate(sc, model="wellmixed")
    b = make_result(sc, "scaled", a["time"].values, 2 * a["concentration"].values, 2 * a["mass"].values)
    return a, b


def _images(fig):
    return [im for ax in fig.axes for im in ax.get_images()]


def test_rows_share_one_colour_scale(pair):
    a, b = pair
    fig = plot_fields([a, b], panel_list(["U1", "W"], [1.0]))
    ims = _images(fig)
    assert len(ims) == 4
    for row in (ims[:2], ims[2:]):
        assert row[0].get_clim() == row[1].get_clim()
    # the row's upper limit is the larger Result's maximum (b = 2 a)
    u1_max = float(b["concentration"].sel(species="U1").isel(time=-1).max())
    assert ims[0].get_clim()[1] == pytest.approx(u1_max, rel=1e-12)
    shared_all = plot_fields([a, b], panel_list(["U1", "W"], [1.0]), shared="all")
    assert len({im.get_clim() for im in _images(shared_all)}) == 1
    labels = {ax.get_xlabel() for ax in fig.axes if ax.get_images()}
    assert labels == {"x [ft]"}


def test_bad_panel_is_a_clear_error(pair):
    a, _ = pair
    with pytest.raises(ValueError, match="not an output time"):
        plot_fields(a, [("U1", 0.3)])
    with pytest.raises(ValueError, match="species 'Q'"):
        plot_fields(a, [("Q", 1.0)])


def test_masses_and_bands_draw_every_line(pair):
    a, b = pair
    fig = plot_masses([a, b], ["U1", "P1"])
    assert len(fig.axes[0].get_lines()) == 4
    band = plot_mass_bands([a, b], ["P1"], reference=a)
    lines = band.axes[0].get_lines()
    assert len(lines) == 2
    # the band's mean line is the mean of the two Results
    np.testing.assert_allclose(lines[0].get_ydata(), 1.5 * a["mass"].sel(species="P1").values, rtol=1e-12)


def test_plot_command_writes_pngs(pair, tmp_path):
    a, b = pair
    pa, pb = save_result(a, tmp_path / "a.nc"), save_result(b, tmp_path / "b.nc")
    res = CliRunner().invoke(main, ["plot", str(pa), str(pb), "-s", "U1", "-s", "P1", "-t", "0.5", "-t", "1"])
    assert res.exit_code == 0, res.output
    for name in ("a_fields.png", "a_masses.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
    bad = CliRunner().invoke(main, ["plot", str(pa), "-t", "0.7"])
    assert bad.exit_code != 0 and "not an output time" in bad.output


# --------------------------------------------------------------------------- A - B, 1-D, 3-D
def test_difference_column_is_a_minus_b_on_a_symmetric_diverging_scale(pair):
    a, b = pair
    fig = plot_fields([a, b], panel_list(["U1", "B0"], [0.5, 1.0]), difference=True)
    ims = _images(fig)
    assert len(ims) == 12  # 4 rows x (A, B, A - B)
    for row, (s, t) in enumerate(panel_list(["U1", "B0"], [0.5, 1.0])):
        da, db, diff = ims[3 * row : 3 * row + 3]
        want = (a["concentration"] - b["concentration"]).sel(species=s, time=t).values
        np.testing.assert_array_equal(diff.get_array(), want)
        lo, hi = diff.get_clim()
        assert lo == -hi == pytest.approx(-float(np.abs(want).max()))
        assert diff.get_cmap().name == "RdBu_r" and da.get_clim() == db.get_clim()
    with pytest.raises(ValueError, match="exactly two Results"):
        plot_fields([a], [("U1", 1.0)], difference=True)


def _box_result(make_box, dim, cells):
    sc = make_box(dim, output={"cells": cells}, time={"dt": 0.01, "t_end": 0.2, "output_every": 0.1})
    return sc, simulate(sc, model="micro", seed=4)


def test_one_d_results_are_lines_per_species_over_x(make_box):
    sc, r = _box_result(make_box, 1, [8])
    half = make_result(sc, "half", r["time"].values, 0.5 * r["concentration"].values, 0.5 * r["mass"].values)
    fig = plot_fields([r, half], panel_list(["A"], [0.1, 0.2]), difference=True)
    axes = [ax for ax in fig.axes if ax.get_lines()]
    assert len(axes) == 6  # 2 times x (A, B, A - B)
    for row, t in enumerate([0.1, 0.2]):
        field = r["concentration"].sel(species="A", time=t).values
        np.testing.assert_array_equal(axes[3 * row].get_lines()[0].get_ydata(), field)
        np.testing.assert_array_equal(axes[3 * row].get_lines()[0].get_xdata(), r["x"].values)
        np.testing.assert_allclose(axes[3 * row + 2].get_lines()[0].get_ydata(), 0.5 * field, rtol=1e-15)


def test_three_d_results_are_drawn_as_a_z_slice(make_box):
    _, r = _box_result(make_box, 3, [4, 5, 6])
    middle = _images(plot_fields(r, [("A", 0.2)]))[0]
    np.testing.assert_array_equal(middle.get_array(), r["concentration"].sel(species="A", time=0.2).values[3])
    low = _images(plot_fields(r, [("A", 0.2)], z=0.1))[0]
    np.testing.assert_array_equal(low.get_array(), r["concentration"].sel(species="A", time=0.2).values[0])
    with pytest.raises(ValueError, match="outside the Result's grid"):
        plot_fields(r, [("A", 0.2)], z=2.0)


# --------------------------------------------------------------------------- design studies
def _chains():
    from adrswarm import Scenario

    region = {"shape": "rectangle", "lower": [0.0], "upper": [1.0]}
    return Scenario.from_dict(
        {
            "name": "chain",
            "domain": {"lower": [0.0], "upper": [1.0]},
            "species": [{"name": n} for n in "ABC"],
            "reactions": [{"equation": "A -> B", "k": 1.0}, {"equation": "B -> C", "k": 1.0}],
            "initial": [{"species": "A", "region": region, "concentration": 1.0}],
            "population": {"mass": 1.0},
            "time": {"dt": 0.01, "t_end": 0.5},
            "output": {"cells": [1]},
        }
    )


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """A sweep of one variable with an infeasible point, a sweep of two, and an optimization."""
    from adrswarm.design import Objective, Variable, objectives, optimize, sweep
    from adrswarm.design.executor import open_client
    from adrswarm.policy import RobotConstraints

    cache = tmp_path_factory.mktemp("cache")
    b = Objective("B", lambda r: float(r["mass"].sel(species="B").values[-1]), "max")
    with open_client(workers=2, processes=False) as client:
        one = sweep(
            "pollination",
            {"v": [7.0, 8.2, 9.0]},
            [objectives.ratio(6.2)],
            model="wellmixed",
            constraints=RobotConstraints(max_flight_speed=16.4),
            cache=cache,
            client=client,
            options={"rtol": 1e-6},
        )
        two = sweep(
            _chains(),
            {"reactions[0].k": [0.5, 1.0, 2.0, 4.0], "reactions[1].k": [0.5, 1.0, 2.0]},
            [b],
            model="wellmixed",
            cache=cache,
            client=client,
        )
        opt = optimize(
            _chains(),
            [Variable("k", 0.1, 10.0, targets=("reactions[0].k", "reactions[1].k"))],
            b,
            method="bounded",
            budget=12,
            model="wellmixed",
            cache=cache,
            client=client,
        )
    return one, two, opt


def test_sweep_of_one_variable_draws_feasible_points_and_infeasible_apart(studies):
    from adrswarm.plot import plot_sweep

    one, _, _ = studies
    assert one["feasible"].values.tolist() == [True, True, False]
    ax = plot_sweep(one).axes[0]
    feasible, infeasible, best = ax.get_lines()
    np.testing.assert_array_equal(feasible.get_xdata(), [7.0, 8.2])
    np.testing.assert_array_equal(feasible.get_ydata(), one["ratio_at_6.2"].values[:2])
    np.testing.assert_array_equal(infeasible.get_xdata(), [9.0])
    from adrswarm.design import best as best_point

    assert best.get_xdata()[0] == best_point(one)["v"]


def test_sweep_of_two_variables_is_a_heat_map_of_the_objective(studies):
    from adrswarm.plot import plot_sweep

    _, two, _ = studies
    ax = plot_sweep(two).axes[0]
    mesh = ax.collections[0]
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(4, 3), two["B"].values, rtol=1e-15)
    assert ax.get_xlabel() == "reactions[1].k" and ax.get_ylabel() == "reactions[0].k"


def test_convergence_shows_every_evaluation_and_the_best_so_far(studies):
    from adrswarm.plot import plot_convergence

    _, _, opt = studies
    top, var = plot_convergence(opt).axes
    points, running = top.get_lines()[:2]
    values = opt["B"].values
    np.testing.assert_array_equal(points.get_ydata(), values[opt["feasible"].values])
    np.testing.assert_array_equal(running.get_ydata(), np.fmax.accumulate(values))
    np.testing.assert_array_equal(var.get_lines()[0].get_ydata(), opt["k"].values)
    assert running.get_ydata()[-1] == pytest.approx(1 / np.e * 1.0, rel=1e-3)  # max of k T exp(-k T), T = 0.5


def test_plot_command_on_a_sweep_an_optimization_and_two_results(studies, pair, tmp_path):
    one, _, opt = studies
    ps, po = save_result(one, tmp_path / "s.nc"), save_result(opt, tmp_path / "o.nc")
    for path, png in ((ps, "s_sweep.png"), (po, "o_convergence.png")):
        res = CliRunner().invoke(main, ["plot", str(path)])
        assert res.exit_code == 0, res.output
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    a, b = pair
    pa, pb = save_result(a, tmp_path / "a.nc"), save_result(b, tmp_path / "b.nc")
    res = CliRunner().invoke(main, ["plot", str(pa), str(pb), "-s", "U1", "--no-masses"])
    assert res.exit_code == 0, res.output
    bad = CliRunner().invoke(main, ["plot", str(ps), str(pa)])
    assert bad.exit_code == 2 and "plotted on its own" in bad.output
