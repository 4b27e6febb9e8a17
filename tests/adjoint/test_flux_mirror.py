"""The differentiated model (adrswarm.adjoint.flux, JAX) is the flux scheme of the finite-volume
method (numba) step for step: masses and concentrations agree to 1e-8 relative on every shipped
example and on the built-in pollination scenario, and on a designed scenario (tables written by
apply_controls) against the same controls given to the JAX model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")

from adrswarm import simulate  # noqa: E402
from adrswarm.adjoint import Constant, ControlField, Controls  # noqa: E402
from adrswarm.adjoint.controls import apply_controls  # noqa: E402
from adrswarm.adjoint.flux import FluxModel  # noqa: E402
from adrswarm.scenario import ScenarioError, load_scenario  # noqa: E402
from adrswarm.scenarios import pollination  # noqa: E402

EXAMPLES = sorted(Path(__file__).resolve().parents[2].joinpath("examples").glob("*.toml"))
RTOL = 1e-8


def _short(scenario, n_outputs=4):
    """The scenario over its first ``n_outputs`` output intervals (the schemes are the same
    step by step, so a short run tests every operator; the tests stay quick)."""
    times = scenario.output_times()
    t_end = float(times[min(n_outputs, len(times) - 1)])
    return scenario.replace(time={**scenario.time.model_dump(), "t_end": t_end})


def _agree(model, scenario, p=None):
    masses, fields = model.outputs(p)  # one JAX compilation for both
    ref = simulate(
        scenario,
        "macro",
        fv={
            "refine": model.fv.refine,
            "advection": "flux",
            "diffusion": "coupled",
            "dt": model.dt_max,
            "limiter": model.fv.limiter,
        },
    )
    assert ref.attrs["fv_scheme"] == "flux" and ref.attrs["fv_dt_max"] == model.dt_max
    m_ref, c_ref = ref["mass"].values, ref["concentration"].values
    assert np.max(np.abs(masses - m_ref)) <= RTOL * np.max(np.abs(m_ref))
    assert fields.shape == c_ref.shape
    assert np.max(np.abs(fields - c_ref)) <= RTOL * np.max(np.abs(c_ref))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example(path):
    scenario = _short(load_scenario(path))
    if scenario.free_cells is not None:  # obstacles: refused, not mirrored
        with pytest.raises(ScenarioError, match="gradients do not support obstacles"):
            FluxModel(scenario, fv={"refine": 1})
        return
    _agree(FluxModel(scenario, fv={"refine": 1}), scenario)


@pytest.mark.parametrize("limiter", ["vanleer", "minmod", "upwind"])
def test_pollination_each_limiter(limiter):
    scenario = _short(pollination(), 8)
    _agree(FluxModel(scenario, fv={"refine": 2, "limiter": limiter}), scenario)


def test_designed_scenario_runs_the_controls():
    """Velocity field over (x, y, t), a k per row and a D_act: the tables apply_controls writes
    make the numba scheme run exactly what the JAX model runs for the same values."""
    base = _short(pollination(), 12)
    rng = np.random.default_rng(3)
    t_end = base.time.t_end
    vx = ControlField(
        ("velocity", "flight", 0),
        ("x", "y", "t"),
        (np.linspace(0, 50, 9), np.linspace(0, 18, 4), np.linspace(0, t_end, 5)),
        rng.uniform(4, 8, (8, 3, 4)),
        lower=0.0,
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
    k = ControlField(
        ("rate", tuple(range(16))),
        ("x",),
        (np.array([0, 13, 25, 37, 50.0]),),
        rng.uniform(5, 15, 4),
        lower=0.0,
        upper=50.0,
        name="k",
    )
    D = Constant(("D_act", "flight"), 0.02, 0.0, 0.05, name="D")
    controls = Controls((vx, vy, k, D))
    model = FluxModel(base, controls, fv={"refine": 1})
    designed = apply_controls(base, controls)
    assert designed.motions["flight"].velocity == ("design_vx", "design_vy")
    _agree(model, designed)
    # masses alone (their own compiled function) are the masses of the run with every field
    np.testing.assert_allclose(model.masses(), model.outputs()[0], rtol=1e-12, atol=0)


def test_gradient_memory_is_estimated_and_refused_before_work(monkeypatch):
    from adrswarm import resources
    from adrswarm.adjoint.flux import memory_estimate

    scenario = pollination()
    model = FluxModel(scenario, fv={"refine": 2})
    est = model.resource_estimate()
    cells = 100 * 36
    assert est.memory["gradient tape"] == memory_estimate(
        cells, 9, model.n_steps, 4, model.chunk, whole=not model.checkpoint
    )
    # checkpointing keeps the tape far below the whole one
    assert est.memory["gradient tape"] < 0.1 * memory_estimate(cells, 9, model.n_steps, 4, whole=True)
    monkeypatch.setattr(resources, "machine_memory", lambda: int(est.total))
    with pytest.raises(resources.ResourceError, match="gradient tape"):
        FluxModel(scenario, fv={"refine": 2})
    FluxModel(scenario, fv={"refine": 2}, allow_large=True)


def test_designed_scenario_flies_in_the_micro_model_and_as_a_policy():
    """The design is data every model reads: the micro model flies its tables, the exported
    policy carries them (and refuses a k past c_d dt <= 1, as for any scenario)."""
    from adrswarm.design.optimal_control import flight_speed_limit, rate_limit
    from adrswarm.policy import from_scenario

    base = pollination(t_end=0.6)  # 1e4 robots: the micro step probabilities of Par 1
    vmax = flight_speed_limit(base, "flight")
    assert vmax == pytest.approx(16.4 - 2 * np.sqrt(2 * base.motions["flight"].D * 0.002) / 0.002)
    vx = ControlField(
        ("velocity", "flight", 0),
        ("x", "t"),
        (np.linspace(0, 50, 3), np.array([0.0, 0.3, 0.6])),
        np.array([[8.0, 4.0], [6.0, 2.0]]),
        lower=0.0,
        upper=vmax,
        name="vx",
    )
    designed = apply_controls(base, Controls((vx,)))
    micro = simulate(designed, "micro", seed=1)
    x = micro["concentration"].sel(species=["B0", "B1", "B2", "B3"]).sum("species")
    assert float(x.isel(time=-1).sum()) > 0
    policy = from_scenario(designed)
    assert policy is not None
    k_max = rate_limit(base, 0)
    too_fast = Constant(("k", tuple(range(16))), 1.01 * k_max, 0.0, 2 * k_max, name="k")
    with pytest.raises(ValueError, match="c_d dt"):
        from_scenario(apply_controls(base, Controls((too_fast,))))
