import json

import numpy as np
import pytest

from adrswarm import compare, load_result, save_result, simulate
from adrswarm.result import scenario_of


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
