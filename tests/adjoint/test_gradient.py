"""Gradients of the differentiable macro model against central finite differences.

Along random directions d, (f(p + e d) - f(p - e d)) / (2 e) has error O(e^2 f''') + O(eps_mach
|f| / e); with e = 1e-3 (controls of order 1-10) both are below 1e-8 relative where the model is
smooth, so the gradient must match to 1e-6 relative (the issue's bound). That is the upwind
limiter, which has no switch. With van Leer the step crosses limiter switches (a cell's
backward and forward differences changing sign, docs/optimal-control.md 2): the central
difference then averages two one-sided slopes, and the differences measured here are 1e-8 to
3e-5 relative, so that case is held to 1e-4 (it still catches a wrong gradient, which is off by
order 1).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jax")

from adrswarm.adjoint import Constant, ControlField, Controls  # noqa: E402
from adrswarm.adjoint.gradient import Gradient, GradientObjective  # noqa: E402
from adrswarm.scenarios import pollination  # noqa: E402

EPS = 1e-3
TOL = {"upwind": 1e-6, "vanleer": 1e-4}


def _controls(t_end, rng):
    vx = ControlField(
        ("velocity", "flight", 0),
        ("x", "y", "t"),
        (np.linspace(0, 50, 9), np.linspace(0, 18, 4), np.linspace(0, t_end, 5)),
        6.0 + rng.uniform(-1, 1, (8, 3, 4)),
        lower=1.0,
        upper=8.2,
        name="vx",
    )
    k = ControlField(
        ("rate", tuple(range(16))),
        ("x",),
        (np.array([0, 13, 25, 37, 50.0]),),
        10 + rng.uniform(-2, 2, 4),
        lower=0.0,
        upper=100.0,
        name="k",
    )
    D = Constant(("D_act", "flight"), 0.0168, 0.0, 0.05, name="D")
    return Controls((vx, k, D))


def _check(g, p, rng, scale, tol, n_dirs=3):
    values, J = g.values_and_jacobian(p)
    for _ in range(n_dirs):
        d = rng.standard_normal(p.size) * scale
        fd = (np.asarray(g.value(p + EPS * d)) - np.asarray(g.value(p - EPS * d))) / (2 * EPS)
        exact = J @ d
        assert np.all(np.abs(fd - exact) <= tol * np.abs(exact)), (fd, exact)
    return values, J


@pytest.mark.parametrize("limiter", ["upwind", "vanleer"])
def test_gradient_matches_central_differences(limiter):
    rng = np.random.default_rng(7)
    scenario = pollination(t_end=2.5)
    controls = _controls(2.5, rng)

    def b3_in_right_half(tr):  # a user objective of the fields: robots carrying both pollens, x > 25
        c = tr.concentration("B3")
        return c[..., c.shape[-1] // 2 :].sum() * tr.cell_volume

    user = GradientObjective("B3_right", b3_in_right_half, "max", fields=True)
    g = Gradient(scenario, controls, ["ratio", "eta_waste", "mass[P2]@2", user], fv={"refine": 1, "limiter": limiter})
    p = controls.vector()
    scale = np.concatenate([np.ones(96), np.full(4, 2.0), [0.005]])
    values, J = _check(g, p, rng, scale, TOL[limiter])
    assert np.all(np.isfinite(J)) and np.all(np.abs(J).sum(axis=1) > 0)
    # the objectives are those of design.objectives on the same run
    masses = g.model.masses(p)
    names = list(scenario.species_names)
    m = {s: masses[-1, names.index(s)] for s in names}
    m0 = m["U1"] + m["U2"] + m["P1"] + m["P2"]
    assert values[0] == pytest.approx((m["P1"] + m["P2"]) / m["W"], rel=1e-12)
    assert values[1] == pytest.approx(m["W"] / m0, rel=1e-12)
    v, grad = g.value_and_grad(p)
    assert v == values[0] and np.allclose(grad, J[0], rtol=1e-12, atol=0)


def test_unknown_objective_is_refused_before_work():
    scenario = pollination(t_end=0.5)
    with pytest.raises(ValueError, match="not in the scenario"):
        Gradient(scenario, Controls(()), "mass[Q]", fv={"refine": 1})
    with pytest.raises(ValueError, match="not an output time"):
        Gradient(scenario, Controls(()), "eta_poll@0.33", fv={"refine": 1})
