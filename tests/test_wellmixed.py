import numpy as np
import pytest

from adrswarm import simulate


def test_decay_follows_exponential(make_box):
    sc = make_box(reactions=[("A -> B", 1.5)], species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}])
    r = simulate(sc, model="wellmixed")
    t = r["time"].values
    np.testing.assert_allclose(r["mass"].sel(species="A").values, np.exp(-1.5 * t), rtol=1e-6)
    np.testing.assert_allclose(r["mass"].sum("species").values, 1.0, rtol=1e-9)
    assert r["concentration"].dims == ("time", "species", "y", "x")


@pytest.mark.parametrize("method", ["LSODA", "DOP853", "Radau"])
def test_second_order_with_equal_amounts(make_box, method):
    # A + B -> C with x_A = x_B = a0: x_A(t) = a0 / (1 + k a0 t)
    box = {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [1.0, 1.0]}
    sc = make_box(
        reactions=[("A + B -> C", 4.0)],
        species=[{"name": "A", "motion": "m"}, {"name": "B"}, {"name": "C"}],
        initial=[
            {"species": "A", "region": box, "concentration": 0.5},
            {"species": "B", "region": box, "concentration": 0.5},
        ],
    )
    r = simulate(sc, model="wellmixed", method=method)
    t = r["time"].values
    exact = 0.5 / (1 + 4.0 * 0.5 * t)
    np.testing.assert_allclose(r["concentration"].sel(species="A").values[:, 3, 7], exact, rtol=1e-5)
    np.testing.assert_allclose(r["mass"].sel(species="C").values, 0.5 - exact, rtol=1e-5, atol=1e-10)


def test_unknown_option_is_rejected_before_work(make_box):
    from adrswarm import ScenarioError

    with pytest.raises(ScenarioError, match="wellmixed.tolerance is not a known key"):
        simulate(make_box(), model="wellmixed", tolerance=1)
    with pytest.raises(ValueError, match="model must be one of"):
        simulate(make_box(), model="mezzo")


def test_a_network_too_stiff_for_lsoda_is_integrated_by_radau(tmp_path, caplog):
    """Pollination with one rate constant 1e12 times larger: LSODA gives up ("Unexpected istate"),
    the fallback (Radau) integrates it, and its answer is BDF's, an independent stiff solver."""
    import tomllib

    from adrswarm import Scenario, scenarios, simulate

    path = tmp_path / "p.toml"
    scenarios.pollination(params="par1").to_toml(path)
    doc = tomllib.loads(path.read_text())
    doc["reactions"][5]["k"] *= 1e12
    stiff = Scenario.from_dict(doc)
    with caplog.at_level("WARNING", logger="adrswarm.wellmixed"):
        fallback = simulate(stiff, model="wellmixed")
    assert "integrated by Radau" in caplog.text
    bdf = simulate(stiff, model="wellmixed", method="BDF")
    np.testing.assert_allclose(fallback["mass"].values, bdf["mass"].values, rtol=1e-5, atol=1e-8)
