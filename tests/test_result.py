import json
import re

import numpy as np
import pytest
import xarray as xr

from adrswarm import __version__, compare, load_result, save_result, simulate
from adrswarm.result import length_power, make_result, scenario_of
from adrswarm.scenarios import pollination
from cf_conventions import cf_problems, udunits_problem


def test_result_schema_and_provenance(make_box):
    sc = make_box(reactions=[("A -> 0", 1.0)])
    r = simulate(sc, model="wellmixed")
    assert r["concentration"].dims == ("time", "species", "y", "x")
    assert r["mass"].dims == ("time", "species")
    assert r["x"].attrs["units"] == "m" and r["time"].attrs["units"] == "s"
    for key in ("model", "options", "seed", "adrswarm_version", "scenario_hash"):
        assert key in r.attrs
    assert json.loads(r.attrs["options"])["method"] == "LSODA"
    assert scenario_of(r) == sc


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_netcdf_round_trip(tmp_path, make_box, dim):
    r = simulate(make_box(dim=dim), model="wellmixed")
    path = save_result(r, tmp_path / "r.nc")
    back = load_result(path)
    np.testing.assert_array_equal(back["concentration"].values, r["concentration"].values)
    assert list(back["species"].values) == list(r["species"].values)
    assert back.attrs["scenario_hash"] == r.attrs["scenario_hash"]
    assert back["concentration"].dims[2:] == ("z", "y", "x")[3 - dim :]


def test_save_refuses_to_overwrite_and_leaves_no_temporary(tmp_path, make_box):
    r = simulate(make_box(), model="wellmixed")
    path = save_result(r, tmp_path / "r.nc")
    with pytest.raises(FileExistsError, match="overwrite"):
        save_result(r, path)
    save_result(r, path, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.nc"]


def test_compare_is_zero_against_itself_and_sees_a_difference(make_box):
    a = simulate(make_box(reactions=[("A -> 0", 1.0)]), model="wellmixed")
    b = simulate(make_box(reactions=[("A -> 0", 2.0)]), model="wellmixed")
    self_cmp = compare(a, a)
    assert float(self_cmp["eps"].max()) == 0.0
    cmp = compare(a, b)
    t = cmp["time"].values
    # uniform fields, so eps is |exp(-t) - exp(-2t)| exactly
    np.testing.assert_allclose(
        cmp["eps"].sel(species="A").values, np.abs(np.exp(-t) - np.exp(-2 * t)), rtol=1e-5, atol=1e-12
    )


# --------------------------------------------------------------------------- CF conventions
SHORT = {"dt": 0.01, "t_end": 0.2, "output_every": 0.1}


def _cf_round_trip(ds, tmp_path, compress=False):
    assert cf_problems(ds) == []
    back = load_result(save_result(ds, tmp_path / f"{ds.attrs['model']}.nc", overwrite=True, compress=compress))
    assert cf_problems(back) == []
    assert set(back.data_vars) == set(ds.data_vars) and set(back.coords) == set(ds.coords)
    for name in ds.variables:
        assert back[name].attrs == ds[name].attrs, name
    for a in ("x", "y", "z"):
        if a in ds.coords:
            np.testing.assert_array_equal(back[f"{a}_bnds"].values, ds[f"{a}_bnds"].values)
    return back


@pytest.fixture(scope="module")
def short_pollination():
    return pollination("par1", n_robots=1000, t_end=1.0, output_every=0.5)


@pytest.mark.parametrize("model", ["macro", "micro", "wellmixed"])
def test_pollination_results_follow_cf(tmp_path, short_pollination, model):
    r = simulate(short_pollination, model=model, seed=3 if model == "micro" else None)
    back = _cf_round_trip(r, tmp_path)
    assert r.attrs["Conventions"] == "CF-1.10"
    assert r.attrs["source"] == f"adrswarm {__version__}, model {model}"
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ adrswarm ", r.attrs["history"]) and model in r.attrs["history"]
    assert r["concentration"].attrs["units"] == "ft-2" and r["mass"].attrs["units"] == "1"
    assert r["x"].attrs["units"] == "ft" and r["time"].attrs["units"] == "s"
    assert (r["x"].attrs["axis"], r["y"].attrs["axis"], r["time"].attrs["axis"]) == ("X", "Y", "T")
    assert r["x"].attrs["bounds"] == "x_bnds" and r["x_bnds"].dims == ("x", "nv")
    grid = short_pollination.grid
    for a, name in enumerate(("x", "y")):
        edges = grid.lower[a] + grid.spacing[a] * np.arange(grid.cells[a] + 1)
        np.testing.assert_allclose(r[f"{name}_bnds"].values[:, 0], edges[:-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(r[f"{name}_bnds"].values[:, 1], edges[1:], rtol=0, atol=1e-12)
    # bounds are coordinates, so data_vars is the model output only
    # every model records left(time, species), the mass that left through open sides
    expected = {"concentration", "mass", "left"} | ({"count", "count_left"} if model == "micro" else set())
    assert set(r.data_vars) == set(back.data_vars) == expected
    if model == "micro":
        assert r["count"].dtype.kind == "i" and r["count"].attrs["units"] == "1"
        assert r["left"].attrs["long_name"]


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("model", ["macro", "sph", "micro", "wellmixed"])
def test_box_results_follow_cf_in_every_dimension(tmp_path, make_box, dim, model):
    sc = make_box(dim=dim, time=SHORT)
    options = {"method": "sph"} if model == "sph" else {}
    r = simulate(sc, model="macro" if model == "sph" else model, seed=1 if model == "micro" else None, **options)
    _cf_round_trip(r, tmp_path, compress=dim == 2)  # the design cache saves compressed
    assert r["concentration"].attrs["units"] == f"m-{dim}"
    assert [r[a].attrs["axis"] for a in ("x", "y", "z")[:dim]] == ["X", "Y", "Z"][:dim]
    if dim == 3:
        assert r["z"].attrs["positive"] == "up" and r["z_bnds"].shape == (10, 2)


def test_extra_variables_get_a_long_name_but_no_invented_units(make_box):
    sc = make_box(time=SHORT)
    times = np.array([0.0, 0.1])
    shape = (2, 1) + sc.grid.shape
    named = xr.DataArray(np.ones((2, 1)), dims=("time", "species"), attrs={"units": "1"})
    r = make_result(
        sc, "test", times, np.zeros(shape), np.zeros((2, 1)), extra_vars={"lost_mass": named, "other": named}
    )
    assert r["lost_mass"].attrs == {"units": "1", "long_name": "lost mass"}
    assert named.attrs == {"units": "1"}  # the caller's DataArray is left alone
    bare = xr.DataArray(np.ones((2, 1)), dims=("time", "species"))
    r = make_result(sc, "test", times, np.zeros(shape), np.zeros((2, 1)), extra_vars={"bare": bare})
    assert "units" not in r["bare"].attrs
    assert cf_problems(r) == ["bare: no units"]


def test_length_power_is_udunits():
    assert [length_power("ft", -d) for d in (1, 2, 3)] == ["ft-1", "ft-2", "ft-3"]
    assert length_power("0.3048 m", -2) == "(0.3048 m)-2"
    for units in ("ft-2", "m-1", "(0.3048 m)-2", "1", "s"):
        assert udunits_problem(units) is None, units
    assert udunits_problem("mass/ft^2") is not None and udunits_problem("unknown") is not None


def test_cf_checker_sees_problems(make_box):
    r = simulate(make_box(), model="wellmixed")
    assert cf_problems(r) == []
    bad = r.copy()
    bad.attrs = {k: v for k, v in r.attrs.items() if k != "Conventions"}
    bad["mass"] = bad["mass"].assign_attrs(units="mass")
    bad["x"] = bad["x"].assign_attrs(bounds="nowhere")
    bad["y_bnds"] = bad["y_bnds"] + 1.0
    found = cf_problems(bad)
    assert any("Conventions" in p for p in found)
    assert any(p.startswith("mass: units 'mass'") for p in found)
    assert "x: bounds variable 'nowhere' does not exist" in found
    assert "y_bnds: rows do not bracket the y centres" in found


def test_unreadable_files_are_result_file_errors(tmp_path, make_box):
    from adrswarm.result import ResultFileError

    good = save_result(simulate(make_box(), model="wellmixed"), tmp_path / "good.nc")
    (tmp_path / "empty.nc").write_bytes(b"")
    (tmp_path / "text.nc").write_text("x = 1\n")
    (tmp_path / "cut.nc").write_bytes(good.read_bytes()[:1000])
    for name, message in (("empty.nc", "is empty"), ("text.nc", "not a readable Result"), ("cut.nc", "not a readable")):
        with pytest.raises(ResultFileError, match=message):
            load_result(tmp_path / name)
    with pytest.raises(FileNotFoundError):
        load_result(tmp_path / "missing.nc")


def test_partial_results_are_marked_and_warned_about(tmp_path, make_box, caplog):
    from adrswarm.result import is_complete

    r = simulate(make_box(), model="wellmixed")
    assert r.attrs["complete"] == 1 and is_complete(r)
    r.attrs["complete"] = 0
    path = save_result(r, tmp_path / "partial.nc")
    with caplog.at_level("WARNING", logger="adrswarm"):
        back = load_result(path)
    assert not is_complete(back)
    assert any("partial Result" in rec.getMessage() and rec.levelname == "WARNING" for rec in caplog.records)
    assert compare(back, r).attrs["a_complete"] == 0
