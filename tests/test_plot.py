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
