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
