"""The gradient optimiser on a problem with a known optimum, its checkpoint and resume.

A 1-D swarm starts on [4, 6) and drifts with a velocity that is a control in each of four time
intervals; the objective is the squared distance of its centre of mass from x* = 12 at T = 2.
With the upwind limiter the flux scheme moves the discrete first moment by exactly
(mass) * v dt per step (summation by parts; central diffusion leaves it unchanged, RK4 is exact
for the linear moment equation) while the swarm stays far from the open ends, so the centre
is 5 + (T/4) sum_j v_j: the optimum is every sum of 14, and the time-smoothness penalty makes
it unique: v_j = 3.5 for every interval.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("jax")

from adrswarm.adjoint import ControlField, Controls  # noqa: E402
from adrswarm.adjoint.gradient import GradientObjective  # noqa: E402
from adrswarm.design.optimal_control import design_scenario, optimize_controls  # noqa: E402
from box_scenarios import box_scenario  # noqa: E402

T, TARGET = 2.0, 12.0


def _problem():
    scenario = box_scenario(
        dim=1,
        domain={"lower": [0.0], "upper": [20.0]},
        initial=[
            {"species": "A", "region": {"shape": "rectangle", "lower": [4.0], "upper": [6.0]}, "concentration": 1.0}
        ],
        time={"dt": 0.01, "t_end": T, "output_every": 0.5},
        output={"cells": [40]},
    )
    v = ControlField(
        ("velocity", "m", 0), ("t",), (np.linspace(0, T, 5),), np.full(4, 1.0), lower=0.0, upper=6.0, name="v"
    )

    def miss(tr):
        c = tr.concentration("A")[0, 0]
        x = 0.25 + 0.5 * np.arange(c.shape[-1])  # fine cell centres at refine 1 (cells of 0.5)
        centre = (c * x).sum() / c.sum()
        return (centre - TARGET) ** 2

    return scenario, Controls((v,)), GradientObjective("miss", miss, "min", fields=True)


def test_steers_the_swarm_to_the_target(tmp_path):
    scenario, controls, objective = _problem()
    path = tmp_path / "run.json"
    ds = optimize_controls(
        scenario,
        controls,
        objective,
        budget=60,
        smoothness=(0.0, 1e-3),
        fv={"refine": 1, "limiter": "upwind"},
        checkpoint=path,
    )
    v = ds["design_v"].values
    assert np.allclose(v, 3.5, atol=2e-3), v
    assert ds["objective"].values.min() < 1e-5
    assert ds.attrs["method"] == "gradient" and ds.attrs["n_evaluations"] == ds.sizes["evaluation"]
    # the designed scenario reads the field as a table, in every model
    designed = design_scenario(ds)
    assert designed.motions["m"].velocity == ("design_v",)
    assert np.allclose(designed.table_data["design_v"].values, v, rtol=0, atol=0)
    # resume: the stored evaluations replay bit for bit, to the same design, and none is recomputed
    again = optimize_controls(
        scenario,
        controls,
        objective,
        budget=60,
        smoothness=(0.0, 1e-3),
        fv={"refine": 1, "limiter": "upwind"},
        checkpoint=path,
        resume=True,
    )
    assert again["from_checkpoint"].values.all()
    assert np.array_equal(again["design_v"].values, v)
    # a checkpoint of another problem is not trusted
    other = optimize_controls(
        scenario,
        controls,
        objective,
        budget=3,
        smoothness=(0.0, 2e-3),
        fv={"refine": 1, "limiter": "upwind"},
        checkpoint=path,
        resume=True,
    )
    assert not other["from_checkpoint"].values.any()
    assert json.loads(path.read_text())["evaluations"]  # rewritten for the new problem


def test_bad_arguments_are_refused_before_work():
    scenario, controls, objective = _problem()
    with pytest.raises(ValueError, match="solver must be one of"):
        optimize_controls(scenario, controls, objective, solver="newton")
    with pytest.raises(ValueError, match="budget must be an integer"):
        optimize_controls(scenario, controls, objective, budget=0)
    with pytest.raises(ValueError, match="resume needs a checkpoint"):
        optimize_controls(scenario, controls, objective, resume=True)


def test_optimize_routes_method_gradient():
    from adrswarm.design.optimize import METHODS, optimize

    scenario, controls, objective = _problem()
    assert "gradient" in METHODS
    with pytest.raises(ValueError, match="solver must be one of"):
        optimize(scenario, controls, objective, method="gradient", gradient={"solver": "newton"})
    with pytest.raises(ValueError, match="apply to method='gradient' only"):
        optimize(scenario, [], objective, method="cma", gradient={"solver": "SLSQP"})


def _centre(t):
    def centre(tr):
        c = tr.concentration("A", t)[0, 0]
        x = 0.25 + 0.5 * np.arange(c.shape[-1])
        return (c * x).sum() / c.sum()

    return GradientObjective(f"centre@{t:g}", centre, "max", fields=True)


@pytest.mark.parametrize("start", [0.5, 1.0], ids=["inside", "on the constraint"])
def test_constrained_design_reaches_the_known_optimum(start):
    """Maximise the centre at T with the centre at t = 1 held <= 6: by the moment law above the
        centres are 5 + (v1 + v2) / 2 and 5 + (v1 + v2 + v3 + v4) / 2, so the optimum has v1 + v2 = 2
        (the limit active) and v3 = v4 = 6 (the bound): centre 12 (less the little mass whose front
    reaches the open end at x = 20). From inside, and from a start on
        the constraint itself (v = 1), where SLSQP used to return the start."""
    from adrswarm.design.optimal_control import Limit

    scenario, controls, _ = _problem()
    controls = Controls((controls.items[0].with_values(np.full(4, start)),))
    ds = optimize_controls(
        scenario,
        controls,
        _centre(T),
        limits=[Limit(_centre(1.0), upper=6.0)],
        solver="SLSQP",
        budget=40,
        fv={"refine": 1, "limiter": "upwind"},
    )
    v = ds["design_v"].values
    best = json.loads(ds.attrs["best"])
    assert best["centre@2"] == pytest.approx(12.0, abs=2e-3), (v, best)  # 1.2e-3 of the front leaves at x = 20
    assert best["centre@1"] <= 6.0 * (1 + 1e-9)
    assert v[2:] == pytest.approx(6.0, abs=1e-3) and v[:2].sum() == pytest.approx(2.0, abs=2e-3)
