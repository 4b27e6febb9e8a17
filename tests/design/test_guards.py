"""Bad study arguments are refused before any work (no cluster, no run), and a study runs each
point with only the outputs its objectives read."""

from __future__ import annotations

import numpy as np
import pytest

from adrswarm import scenarios, simulate
from adrswarm.design import Objective, Variable, objectives, optimize, sweep
from adrswarm.design.evaluate import outputs_read
from adrswarm.design.optimize import check_arguments
from adrswarm.design.sweep import MAX_AXIS_POINTS, MAX_SWEEP_POINTS, parse_values

# Nothing listens here: a study that tried to reach its cluster would fail with another error.
NOWHERE = "tcp://127.0.0.1:9"


@pytest.mark.parametrize(
    "text, message",
    [
        ("0:1e9:1", f"values k=0:1e9:1 give 1e+09 points; a sweep axis has at most {MAX_AXIS_POINTS}"),
        ("1:1e300:1e-300", "give inf points; a sweep axis has at most"),
        (f"1:2:{MAX_AXIS_POINTS + 1}j", f"give {MAX_AXIS_POINTS + 1} points"),
        ("1:inf:1", "values k=1:inf:1: start, stop and step must be finite numbers"),
        ("-inf:1:1", "must be finite numbers"),
        ("1,nan,3", "values k=1,nan,3: every value must be a finite number, got nan"),
        ("1:5:-1", "cannot read values k=1:5:-1"),
    ],
)
def test_sweep_ranges_are_refused_with_the_argument_and_the_limit(text, message):
    with pytest.raises(ValueError) as info:
        parse_values(text, "k")
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_largest_allowed_axis_is_made():
    assert len(parse_values(f"1:{MAX_AXIS_POINTS}:1", "k")) == MAX_AXIS_POINTS


def test_a_sweep_too_large_or_not_finite_is_refused_before_its_cluster():
    side = int(np.sqrt(MAX_SWEEP_POINTS)) + 1
    grid = {"k": np.linspace(1, 2, side), "v": np.linspace(1, 2, side)}
    with pytest.raises(ValueError, match=f"the sweep has {side * side} points .* at most {MAX_SWEEP_POINTS}"):
        sweep("pollination", grid, [objectives.ratio()], model="wellmixed", cache=False, scheduler=NOWHERE)
    with pytest.raises(ValueError, match="every value must be a finite number, got inf"):
        sweep("pollination", {"k": [1.0, np.inf]}, [objectives.ratio()], model="wellmixed", scheduler=NOWHERE)


def test_optimize_checks_every_argument_before_its_cluster(chains):
    k = Variable("k1", 0.1, 10.0, targets=("reactions[0].k",))
    loss = Objective("B", lambda r: 0.0, "max")
    bad = {"sigma0": -0.1, "tol": -1e-6, "seed": -1, "popsize": 1, "budget": 0, "run_seed": -2}
    with pytest.raises(ValueError) as info:
        optimize(chains(), [k], loss, model="wellmixed", cache=False, scheduler=NOWHERE, **bad)
    message = str(info.value)
    for expected in [
        "sigma0 (the initial CMA-ES step in the unit cube) must lie in (0, 1], got -0.1",
        "tol must lie in (0, 1), got -1e-06",
        "seed must be an integer >= 0, got -1",
        "popsize must be an integer >= 2, got 1",
        "budget must be an integer >= 1, got 0",
        "run_seed must be an integer >= 0, got -2",
    ]:
        assert expected in message
    assert "\n" not in message
    for name, value in [("sigma0", float("nan")), ("sigma0", 2.0), ("tol", float("inf")), ("workers", 0)]:
        with pytest.raises(ValueError, match=name):
            check_arguments([k], **{name: value})
    with pytest.raises(ValueError, match=r"x0 names unknown variables \['k9'\]"):
        check_arguments([k], x0={"k9": 1.0})
    with pytest.raises(ValueError, match="variable names must be distinct"):
        check_arguments([k, k])
    check_arguments([k], x0={"k1": 2.0}, popsize=4, run_seed=1)  # good arguments pass


def test_outputs_read_keeps_only_what_the_objectives_read():
    full = scenarios.pollination(k=3.0)
    assert len(full.output_times()) > 50
    one = outputs_read(full, [objectives.ratio(6.2), objectives.eta_poll(6.2)])
    np.testing.assert_array_equal(one.output_times(), [6.2])
    two = outputs_read(full, [objectives.robots_lost(3.0), objectives.eta_waste()])
    np.testing.assert_array_equal(two.output_times(), [0.0, 3.0, full.time.t_end])
    early = outputs_read(full, [objectives.pollinated(3.0)])
    assert early.time.t_end == 3.0 and early.time.dt == full.time.dt
    # An objective that does not say what it reads keeps every output.
    assert outputs_read(full, [objectives.ratio(6.2), Objective("mine", lambda r: 0.0)]) is full
    assert outputs_read(full, [Objective.from_callable(lambda r: 0.0, reads=[2.0])]).time.t_end == 2.0


@pytest.mark.parametrize("model", ["wellmixed", "micro"])
def test_trimmed_outputs_give_the_objective_values_of_the_full_run(model):
    options = {"n_robots": 400, "flowers_per_plant": 200} if model == "micro" else {}
    full = scenarios.pollination(k=3.0, **options)
    objs = [objectives.ratio(3.0), objectives.robots_lost(3.0), objectives.eta_poll()]
    trimmed = outputs_read(full, objs)
    assert trimmed.time.t_end == full.time.t_end and len(trimmed.output_times()) == 3
    a, b = simulate(full, model=model, seed=5), simulate(trimmed, model=model, seed=5)
    for o in objs:
        assert o(b) == pytest.approx(o(a), rel=1e-12, abs=1e-15), o.name
