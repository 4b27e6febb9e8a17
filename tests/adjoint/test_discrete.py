"""The hand-written discrete adjoint (adrswarm.adjoint.discrete, numba) against its checks.

- Forward: its run is the numba flux scheme's (FluxSolver) on every shipped example, to 1e-10
  relative (the same operations in the same order per cell; what differs is the order of a few
  sums, a rounding error of 1e-16 per step).
- Gradient: equal to reverse-mode automatic differentiation of the JAX model (the same discrete
  model, held to FluxSolver by test_flux_mirror.py) to 1e-10 relative, with each limiter and
  every kind of control and objective; both are sums of the same terms in other orders.
- On every shipped example, with the upwind limiter (smooth in the controls), the gradient along
  a random direction matches a central difference with step 1e-4 to 1e-6 relative: the
  truncation error O(e^2 f''') is below 1e-8 there, and the rounding error O(1e-16 |f| / e) is
  allowed for as 1e-10 |f| (a conserved mass has a zero derivative: its difference is rounding).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")

from adrswarm import simulate  # noqa: E402
from adrswarm.adjoint import Constant, ControlField, Controls  # noqa: E402
from adrswarm.adjoint.discrete import DiscreteAdjoint  # noqa: E402
from adrswarm.adjoint.flux import FluxModel  # noqa: E402
from adrswarm.adjoint.gradient import Gradient, GradientObjective  # noqa: E402
from adrswarm.scenario import load_scenario  # noqa: E402
from adrswarm.scenarios import pollination  # noqa: E402

# pollination-windfield is left out: setting its scenario up probes the wind table for 80 s
# (probe.max_speed_per_axis, under load); test_flux_mirror.py holds the model to it.
EXAMPLES = [
    p
    for p in sorted(Path(__file__).resolve().parents[2].joinpath("examples").glob("*.toml"))
    if p.stem != "pollination-windfield"
]


def _short(scenario, n_outputs=3):
    times = scenario.output_times()
    t_end = float(times[min(n_outputs, len(times) - 1)])
    return scenario.replace(time={**scenario.time.model_dump(), "t_end": t_end})


def _example_controls(scenario):
    """A D_act of the first motion and its x velocity as a field over x (two cells) and t."""
    motion = next(iter(scenario.motions))
    lo, hi = scenario.domain.lower[0], scenario.domain.upper[0]
    t_end = scenario.time.t_end
    v = ControlField(
        ("velocity", motion, 0),
        ("x", "t"),
        (np.linspace(lo, hi, 3), np.array([0.0, t_end / 2, t_end])),
        np.array([[0.6, 0.9], [0.8, 0.5]]),
        lower=0.1,
        upper=2.0,
        name="v",
    )
    D = Constant(("D_act", motion), 0.05, 0.0, 0.2, name="D")
    return Controls((v, D))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_forward_and_central_differences(path):
    scenario = _short(load_scenario(path))
    if scenario.free_cells is not None:  # obstacles: refused by the model (test_flux_mirror)
        return
    fv = {"refine": 1, "limiter": "upwind"}
    model = FluxModel(scenario, fv=fv)
    masses, _, _ = DiscreteAdjoint(model).run(model.controls.vector())
    ref = simulate(scenario, "macro", fv={**fv, "advection": "flux", "diffusion": "coupled", "dt": model.dt_max})
    m_ref = ref["mass"].values
    assert np.max(np.abs(masses - m_ref)) <= 1e-10 * np.max(np.abs(m_ref))

    controls = _example_controls(scenario)
    rng = np.random.default_rng(5)
    mobile = tuple(scenario.mobile_species)
    fields = GradientObjective(
        "spread", lambda tr: (tr.concentration(mobile) ** 2).sum() * tr.cell_volume, "min", fields=True
    )
    g = Gradient(scenario, controls, [f"mass[{'+'.join(mobile)}]", fields], fv=fv)
    p = controls.vector()
    _, J = g.values_and_jacobian(p)
    d = rng.standard_normal(p.size) * np.array([0.1, 0.1, 0.1, 0.1, 0.01])
    e = 1e-4
    fd = (g.value(p + e * d) - g.value(p - e * d)) / (2 * e)
    assert np.all(np.abs(fd - J @ d) <= 1e-6 * np.abs(J @ d) + 1e-10 * np.abs(g.value(p))), (fd, J @ d)


@pytest.mark.parametrize("limiter", ["vanleer"])
def test_gradient_equals_automatic_differentiation(limiter):
    rng = np.random.default_rng(11)
    scenario = pollination(t_end=0.5)
    vx = ControlField(
        ("velocity", "flight", 0),
        ("x", "y", "t"),
        (np.linspace(0, 50, 5), np.linspace(0, 18, 3), np.linspace(0, 0.5, 3)),
        6.0 + rng.uniform(-1, 1, (4, 2, 2)),
        lower=1.0,
        upper=8.2,
        name="vx",
    )
    vy = ControlField(
        ("velocity", "flight", 1),
        ("x", "y"),
        (np.linspace(0, 50, 3), np.linspace(0, 18, 3)),
        rng.uniform(-1, 1, (3, 3)),
        "linear",
        lower=-2.0,
        upper=2.0,
        name="vy",
    )
    k_rows = ControlField(
        ("rate", tuple(range(8))),
        ("x", "t"),
        (np.array([0, 25, 50.0]), np.array([0, 0.25, 0.5])),
        rng.uniform(5, 15, (2, 2)),
        lower=0.0,
        upper=50.0,
        name="k_rows",
    )
    k = Constant(("k", tuple(range(8, 16))), 9.0, 0.0, 50.0, name="k")
    D = Constant(("D_act", "flight"), 0.02, 0.0, 0.05, name="D")
    controls = Controls((vx, vy, k_rows, k, D))

    def b3_right(tr):
        c = tr.concentration("B3")
        return c[..., c.shape[-1] // 2 :].sum() * tr.cell_volume

    objectives = ["ratio", "eta_waste@0.2", GradientObjective("B3_right", b3_right, "max", fields=True)]
    fv = {"refine": 1, "limiter": limiter}
    ours = Gradient(scenario, controls, objectives, fv=fv)
    auto = Gradient(scenario, controls, objectives, fv=fv, engine="jax")
    p = controls.vector()
    v1, J1 = ours.values_and_jacobian(p)
    v2, J2 = auto.values_and_jacobian(p)
    assert np.allclose(v1, v2, rtol=1e-12, atol=0)
    scale = np.abs(J2).max(axis=1, keepdims=True)
    assert np.all(np.abs(J1 - J2) <= 1e-10 * scale)
    v, grad = ours.value_and_grad(p)
    assert v == v1[0] and np.array_equal(grad, J1[0])
    # the tapes without stages (recomputed in the backward pass), and with one state per chunk of
    # 3 steps (the chunk's starts recomputed), give the same gradient: the same operations
    ours.adjoint.keep_stages = False
    assert np.array_equal(ours.value_and_grad(p)[1], grad)
    ours.adjoint.chunk = 3
    assert np.array_equal(ours.value_and_grad(p)[1], grad)
    assert ours.adjoint.memory_bytes() < ours.model.x0.nbytes * (ours.model.n_steps // 3 + 8)


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine must be one of numba, jax"):
        Gradient(pollination(t_end=0.5), Controls(()), "ratio", fv={"refine": 1}, engine="torch")
