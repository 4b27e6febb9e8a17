"""Optimizers recover optima known in closed form (well-mixed chains A -> B -> C)."""

from __future__ import annotations

import math

import pytest

from adrswarm.design import Objective, Variable, best_point, optimize


def _mass(result, species, t):
    return float(result["mass"].sel(species=species).sel(time=t, method="nearest"))


def b_at(result, t=0.5):
    return _mass(result, "B", t)


def b_plus_e(result):
    # B(0.5) peaks at k1 = 1/0.5 = 2, E(0.25) at k2 = 1/0.25 = 4, each at 1/e.
    return _mass(result, "B", 0.5) + _mass(result, "E", 0.25)


K1 = Variable("k1", 0.1, 10.0, targets=("reactions[0].k", "reactions[1].k"))
K2 = Variable("k2", 0.1, 10.0, targets=("reactions[2].k", "reactions[3].k"), log=True)


@pytest.mark.parametrize("method", ["cma", "L-BFGS-B", "bounded", "Nelder-Mead"])
def test_one_variable_optimum_k_equals_one_over_t(method, chains, client):
    ds = optimize(
        chains(0.5),
        [K1],
        Objective("B", b_at, "max"),
        method=method,
        budget=200,
        model="wellmixed",
        cache=False,
        client=client,
    )
    best = best_point(ds)
    # The well-mixed solver runs at rtol 1e-8; the optimum is flat (B'' = -A0 T^2 e^-1 at k=1/T),
    # so the objective pins k to about sqrt(2 * 1e-8 / 0.09) ~ 5e-4: test k to 1e-3 and B to 1e-7.
    assert best["k1"] == pytest.approx(2.0, abs=1e-3)
    assert best["B"] == pytest.approx(math.exp(-1.0), abs=1e-7)
    assert ds.attrs["n_evaluations"] == ds.sizes["evaluation"] <= 200 + 20


@pytest.mark.parametrize("method", ["cma", "L-BFGS-B"])
def test_two_variable_optimum(method, chains, client):
    sc = chains(0.5, output_times=[0.0, 0.25, 0.5])
    ds = optimize(
        sc,
        [K1, K2],
        Objective("B+E", b_plus_e, "max"),
        method=method,
        budget=400,
        popsize=8,
        model="wellmixed",
        cache=False,
        client=client,
    )
    best = best_point(ds)
    assert best["k1"] == pytest.approx(2.0, abs=2e-3)
    assert best["k2"] == pytest.approx(4.0, abs=4e-3)
    assert best["B+E"] == pytest.approx(2 * math.exp(-1.0), abs=2e-7)


def test_minimised_objective_and_bad_input(chains, client):
    sc = chains(0.5)
    loss = Objective("1-B", lambda r: 1.0 - b_at(r), "min")
    ds = optimize(sc, [K1], loss, method="bounded", model="wellmixed", cache=False, client=client)
    assert best_point(ds)["k1"] == pytest.approx(2.0, abs=1e-3)
    with pytest.raises(ValueError, match="simple names address arguments of built-in"):
        optimize(sc, [Variable("k", 0.1, 1.0)], loss, model="wellmixed", cache=False, client=client)
    with pytest.raises(ValueError, match="outside"):
        optimize(sc, [K1], loss, x0={"k1": 20.0}, model="wellmixed", cache=False, client=client)
    with pytest.raises(ValueError, match="method must be one of"):
        optimize(sc, [K1], loss, method="simplex", model="wellmixed", cache=False, client=client)
    with pytest.raises(ValueError, match="lower < upper"):
        Variable("k", 2.0, 1.0)
