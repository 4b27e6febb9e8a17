"""The numerics every model shares (adrswarm.numerics), each against something exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrswarm.network import Reaction, compile_network
from adrswarm.numerics import (
    OPEN,
    PERIODIC,
    REFLECTING,
    TABLEAUX,
    Boundary,
    ball_volume,
    boundary_codes,
    loss_rates,
    min_sensing_radius,
    steps_to_cover,
)


def _stability_polynomial(tab, z):
    """R(z) of an explicit RK tableau: y_1 / y_0 for dy/dt = lambda y, z = lambda dt."""
    k = []
    for i in range(tab.stages):
        k.append(z * (1.0 + sum(a * kj for a, kj in zip(tab.a[i], k))))
    return 1.0 + sum(b * ki for b, ki in zip(tab.b, k))


@pytest.mark.parametrize("name", TABLEAUX)
def test_beta_is_the_real_stability_interval(name):
    tab = TABLEAUX[name]
    assert abs(_stability_polynomial(tab, -tab.beta)) <= 1.0 + 1e-12
    assert abs(_stability_polynomial(tab, -tab.beta * 1.001)) > 1.0  # and no more than that


@pytest.mark.parametrize("name", TABLEAUX)
def test_tableaux_are_consistent(name):
    tab = TABLEAUX[name]
    assert math.isclose(sum(tab.b), 1.0)
    for c, row in zip(tab.c, tab.a):
        assert math.isclose(sum(row), c, abs_tol=1e-15)
    c, b = tab.arrays()
    assert c.dtype == b.dtype == np.float64 and len(c) == len(b) == tab.stages


def test_boundary_codes_are_one_set():
    assert (OPEN, REFLECTING, PERIODIC) == (0, 1, 2)
    assert Boundary.of("periodic") is Boundary.PERIODIC
    np.testing.assert_array_equal(boundary_codes(["reflecting", "periodic"], pad_to=3), [1, 2, 0])


def _network(*equations, k=1.0):
    reactions = [Reaction.parse(eq, k) for eq in equations]
    species = sorted({s for r in reactions for s in (*r.reactants, *r.products)})
    return compile_network(species, [True] * len(species), reactions)


def test_loss_rate_counts_the_stoichiometry():
    """A + A -> B consumes two A at the rate k x_A^2, so d(dx_A/dt)/dx_A = -4 k x_A: the loss
    rate is 4 k x_A (the old finite-volume estimate, k x_partner per reactant slot without the
    stoichiometry, gave 2 k x_A)."""
    net = _network("A + A -> B", k=3.0)
    x_max = np.array([0.5, 0.0])
    assert loss_rates(net, x_max)[net.species.index("A")] == pytest.approx(4 * 3.0 * 0.5)
    # the Jacobian's diagonal, by finite differences of the mass-action rates
    x = np.array([0.5, 0.0])
    eps = 1e-7
    jac = (net.rates(x + [eps, 0]) - net.rates(x - [eps, 0]))[0] / (2 * eps)
    assert -jac == pytest.approx(loss_rates(net, x_max)[0], rel=1e-6)


def test_a_catalyst_is_not_consumed():
    net = _network("B0 + U -> B1 + U")
    rates = loss_rates(net, np.array([2.0, 0.0, 3.0]))  # species sorted: B0, B1, U
    assert rates[net.species.index("B0")] == pytest.approx(3.0)
    assert rates[net.species.index("U")] == 0.0


def test_steps_to_cover():
    assert steps_to_cover(1.0, 0.1) == 10  # 1 / 0.1 is 9.999999999999998
    assert steps_to_cover(1.0, 0.3) == 4
    assert steps_to_cover(0.0, 0.1) == 0
    span, dt = 0.7, 0.002
    n = steps_to_cover(span, dt)
    assert span / n <= dt * (1 + 1e-6)


@pytest.mark.parametrize(("d", "exact"), [(1, 2.0), (2, math.pi), (3, 4.0 / 3.0 * math.pi)])
def test_ball_volume(d, exact):
    assert ball_volume(1.0, d) == pytest.approx(exact)
    assert ball_volume(2.0, d) == pytest.approx(exact * 2**d)


def test_min_sensing_radius_makes_the_decision_probability_one():
    k, m, dt, d = 10.0, 6e-4, 0.002, 2
    r = min_sensing_radius(k, m, dt, d)
    assert k * m * dt / ball_volume(r, d) == pytest.approx(1.0)
