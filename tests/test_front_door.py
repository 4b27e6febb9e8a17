"""Every class of bad input of issue 13 (scenario files, options, the Python API, built-ins and
their -p assignments) refused before work: a ScenarioError whose every problem is one line and
names the field. "Before work" is checked by replacing every model's ``run`` with a function that
fails the test, and each case has a short timeout (never a wall-clock assertion)."""

from __future__ import annotations

import copy

import pytest

import adrswarm
from adrswarm import ScenarioError, simulate
from adrswarm.scenarios import builtin, parse_assignments, scenario_from_arg
from adrswarm.simulate import MODELS, model_module

INF, NAN = float("inf"), float("nan")


@pytest.fixture(scope="module")
def data():
    """The built-in pollination scenario as the dict a TOML file gives."""
    return adrswarm.scenarios.pollination(n_robots=3000).to_dict()


def _set(data: dict, path: str, value):
    data = copy.deepcopy(data)
    *parents, leaf = path.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if key.isdigit() else node[key]
    node[int(leaf) if leaf.isdigit() else leaf] = value
    return data


# (path to change in the scenario dict, new value, text the message must name)
SCENARIO_CASES = [
    ("time.t_end", INF, "time.t_end must be a finite number, got inf"),
    ("time.t_end", NAN, "time.t_end must be a finite number"),
    ("time.dt", -INF, "time.dt"),
    ("time.t_end", 1e300, "time.t_end / time.dt must be at most"),
    ("motions.flight.velocity", [NAN, 0.0], "motions.flight.velocity[0] must be a finite number"),
    ("motions.flight.velocity", [INF, 0.0], "motions.flight.velocity[0] must be a finite number"),
    ("motions.flight.velocity", ["1e400", 0.0], "motions.flight.velocity[0]"),
    (
        "motions.flight.velocity",
        ["sqrt(y - x + 40)", 0.0],
        "motions.flight.velocity[0] = 'sqrt(y - x + 40)' must be finite",
    ),
    ("motions.flight.velocity", ["8 + 1 / (x - 50)", 0.0], "motions.flight.velocity[0]"),
    ("motions.flight.velocity", ["log(t - 1)", 0.0], "motions.flight.velocity[0]"),
    ("motions.flight.velocity", [True, 0.0], "motions.flight.velocity[0]"),
    ("motions.flight.velocity", [[1.0], 0.0], "motions.flight.velocity[0] must be a number or a string"),
    ("motions.flight.D_act", INF, "motions.flight.D_act must be a finite number"),
    ("motions.flight.D_inh", NAN, "motions.flight.D_inh must be a finite number"),
    ("reactions.0.k", INF, "reactions[0].k must be a finite number"),
    ("reactions.0.k", NAN, "reactions[0].k must be a finite number"),
    ("reactions.0.k", 1e300, "reactions[0].k = 1e+300 is too large"),
    ("reactions.0.k", "fast", "reactions[0].k: 'fast': unknown name 'fast'; allowed: numbers, the variables"),
    ("reactions.0.equation", "99999999999 B0 -> B1", "reactions[0].equation: coefficient of 'B0'"),
    (
        "reactions.1.equation",
        "U1 + B0 -> U1 + B1",
        "reactions[1].equation 'U1 + B0 -> U1 + B1' repeats reactions[0] ('B0 + U1 -> B1 + U1')",
    ),
    ("reactions.0.equation", "B0 " * 400 + "-> B1", "reactions[0].equation must have at most 1000 characters"),
    ("domain.upper", [INF, 18.0], "domain.upper[0] must be a finite number, got inf"),
    ("domain.lower", [-1e308, 0.0], "domain"),
    ("domain.upper", [50.0, 18.0, 3.0], "domain.upper must have 2 component(s)"),
    ("initial.0.concentration", INF, "initial[0].concentration must be a finite number"),
    ("initial.0.concentration", 1e308, "initial[0]"),
    ("initial.1.count", 1e20, "initial[1].count"),
    ("initial.1.count", 1.5, "initial[1].count must be a whole number, got 1.5"),
    ("initial.0.region.radius", INF, "initial[0].region"),
    ("population.n_robots", 1e20, "population.n_robots"),
    ("population.n_robots", 10**16, "population.n_robots must be <= 1e+15"),
    ("population.n_robots", 1.5, "population.n_robots must be a whole number, got 1.5"),
    ("population.n_robots", True, "population.n_robots must be a number, not a boolean"),
    ("time", {"dt": 0.002, "t_end": 6.2, "output_times": []}, "time.output_times must have at least 1"),
    ("time", {"dt": 0.002, "t_end": 6.2, "output_every": 1e-7}, "time.output_every = 1e-07 gives 6.2e+07 output times"),
    ("time", {"dt": 0.002, "t_end": 6.2, "output_every": 1e-300}, "time.output_every"),
    ("time", {"dt": 0.002, "t_end": 6.2, "output_times": [0.0, NAN]}, "time.output_times[1] must be a finite number"),
    ("output.cells", [1e20, 18], "output.cells[0]"),
    ("output.cells", [50.5, 18], "output.cells[0] must be a whole number, got 50.5"),
    ("output.cells", [10**7, 10**7], "output.cells = [10000000, 10000000] gives 1e+14 cells"),
    ("options.macro.h", INF, "options.macro.h must be a finite number"),
    ("options.macro.fv.dt", NAN, "options.macro.fv.dt must be a finite number"),
    ("options.micro.r_sim", INF, "options.micro.r_sim must be a finite number"),
    ("options.wellmixed.atol", INF, "options.wellmixed.atol must be a finite number"),
    ("options.macro.particle_sets.flight.upper", [INF, 17.0], "options.macro.particle_sets.flight.upper[0]"),
]


def _assert_clear(error: ScenarioError, fragment: str) -> None:
    assert error.problems, "a ScenarioError with no problem listed"
    for problem in error.problems:
        assert "\n" not in problem and "np.float64" not in problem, problem
    assert any(fragment in p for p in error.problems), error.problems


@pytest.fixture
def no_work(monkeypatch):
    """Every model's run fails the test: refusing must happen before it."""

    def refuse(*args, **kwargs):
        raise AssertionError("a model started work on a bad input")

    for model in MODELS:
        monkeypatch.setattr(model_module(model), "run", refuse)


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("path", "value", "fragment"), SCENARIO_CASES, ids=[f"{p}={v!r}"[:50] for p, v, _ in SCENARIO_CASES]
)
def test_a_bad_scenario_value_is_refused_naming_its_field(data, path, value, fragment, tmp_path, no_work):
    bad = _set(data, path, value)
    with pytest.raises(ScenarioError) as info:
        scenario = adrswarm.Scenario.from_dict(bad)
        for model in MODELS:  # only reached if validation let it through: then every model must refuse
            simulate(scenario, model=model)
    _assert_clear(info.value, fragment)


# (model, options given to simulate, text the message must name)
OPTION_CASES = [
    ("macro", {"method": "sph", "h": INF}, "option macro.h must be a finite number"),
    ("macro", {"method": "sph", "kappa": NAN}, "option macro.kappa must be a finite number"),
    ("macro", {"fv": {"courant": INF}}, "option macro.fv.courant must be a finite number"),
    ("macro", {"fv": {"refine": 2.5}}, "option macro.fv.refine must be a whole number"),
    ("macro", {"fv": {"refine": True}}, "option macro.fv.refine must be a number, not a boolean"),
    ("micro", {"r_e": NAN}, "option micro.r_e must be a finite number"),
    ("micro", {"chunk": 1e30}, "option micro.chunk"),
    ("wellmixed", {"rtol": NAN}, "option wellmixed.rtol must be a finite number"),
    ("wellmixed", {"bogus": 1}, "option wellmixed.bogus is not a known key"),
    ("macro", {"method": "sph", "h": 1e-4}, "SPH particles"),
    ("macro", {"fv": {"refine": 256}, "method": "fv"}, "FV cells"),
]


@pytest.mark.timeout(30)
@pytest.mark.parametrize(("model", "options", "fragment"), OPTION_CASES, ids=[repr(o)[:40] for _, o, _ in OPTION_CASES])
def test_a_bad_option_is_refused_naming_it(data, model, options, fragment, no_work):
    scenario = adrswarm.Scenario.from_dict(data)
    if "FV cells" in fragment:
        scenario = scenario.replace(output={"cells": [500, 180]})
    with pytest.raises(ScenarioError) as info:
        simulate(scenario, model=model, **options)
    _assert_clear(info.value, fragment)


# (-p assignments given to the built-in, text the message must name)
PARAM_CASES = [
    (["bogus=3"], "bogus is not a parameter of the built-in 'pollination'; its parameters are: params, n_robots"),
    (["k=abc"], "k must be a number, got 'abc'"),
    (['params="par9"'], "params must be one of par1, par2, par3, par4, got 'par9'"),
    (["n_robots=1.5"], "n_robots must be a whole number, got 1.5"),
    (["n_robots=1e20"], "n_robots"),
    (["n_robots=1e12"], None),  # valid for the macro model: refused by micro's resource estimate below
    (["v=nan"], "v must be a finite number, got nan"),
    (["k=inf"], "k must be a finite number, got inf"),
    (["D=inf"], "D must be a finite number, got inf"),
    (["t_end=inf"], "t_end must be a finite number, got inf"),
    (["t_end=1e12"], "time.output_every = 0.1 gives 1e+13 output times"),
    (["output_every=1e-7"], "time.output_every = 1e-07"),
    (["output_times=[]"], "time.output_times must have at least 1"),
    (["dt=0"], "time.dt must be > 0"),
    (["flowers_per_plant=0.5"], "flowers_per_plant must be a whole number"),
    (["cell_size=1e-320"], "cell_size must give a finite number of cells"),
    (["hive=3"], "hive must be a list, got 3"),
    (["row_cultivars=[1, 3, 1, 2]"], "row_cultivars[1]"),
    (["D=0.001", "D_inh=0.01"], "D (0.001) must be >= D_inh (0.01)"),
    (["k=3", "k=4"], "k is given more than once"),
    (["=3"], "must look like KEY=VALUE"),
    (["k"], "must look like KEY=VALUE"),
    (["fv.refine=4", "fv=3"], "fv"),
]


@pytest.mark.timeout(30)
@pytest.mark.parametrize(("params", "fragment"), PARAM_CASES, ids=[" ".join(p)[:40] for p, _ in PARAM_CASES])
def test_a_bad_builtin_parameter_is_a_scenario_error(params, fragment, no_work):
    with pytest.raises(ScenarioError) as info:
        scenario = scenario_from_arg("pollination", params)
        if fragment is None:
            simulate(scenario, model="micro")
    _assert_clear(info.value, fragment or "population.n_robots = 1000000000000")


def test_an_unknown_builtin_lists_the_builtins():
    with pytest.raises(ScenarioError) as info:
        builtin("orchard")
    _assert_clear(info.value, "unknown built-in scenario 'orchard'; the built-ins are: pollination")


def test_parse_assignments_reads_values_as_toml():
    assert parse_assignments(["k=3", "fv.refine=4", "name=abc"], "-p") == {"k": 3, "fv": {"refine": 4}, "name": "abc"}


def test_messages_print_plain_numbers(data):
    import numpy as np

    bad = _set(data, "domain.lower", [np.float64(60.0), np.float64(0.0)])
    with pytest.raises(ScenarioError) as info:
        adrswarm.Scenario.from_dict(bad)
    _assert_clear(info.value, "domain.lower[0] must be < domain.upper[0], got 60.0 >= 50.0")


def test_every_case_class_is_covered():
    """The table holds at least one case per class of the issue's scenario/API part."""
    texts = " ".join(f for _, _, f in SCENARIO_CASES) + " ".join(f or "" for _, f in PARAM_CASES)
    for needle in (
        "finite number",
        "too large",
        "coefficient",
        "repeats",
        "output times",
        "whole number",
        "boolean",
        "must be finite",
        "not a parameter",
        "given more than once",
    ):
        assert needle in texts, needle


def count_cases() -> int:
    return len(SCENARIO_CASES) + len(OPTION_CASES) + len(PARAM_CASES) + 2
