import copy

import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner
from pydantic import ValidationError

from adrswarm import Scenario, ScenarioError, load_scenario
from adrswarm.cli import main

BASE = {
    "name": "base",
    "units": {"length": "m", "time": "s"},
    "domain": {"lower": [0.0, 0.0], "upper": [4.0, 2.0], "boundary": "reflecting"},
    "motions": {"m": {"velocity": [1.0, "0.1 * sin(x)"], "D_inh": 0.001, "D_act": 0.01}},
    "species": [{"name": "A", "motion": "m"}, {"name": "F"}, {"name": "W"}],
    "reactions": [{"equation": "A + F -> A + F + W", "k": 2.0}],
    "initial": [
        {
            "species": "A",
            "region": {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [1.0, 1.0]},
            "concentration": 1.0,
        },
        {"species": "F", "region": {"shape": "disc", "center": [3.0, 1.0], "radius": 0.5}, "count": 50},
    ],
    "population": {"n_robots": 100},
    "time": {"dt": 0.01, "t_end": 1.0, "output_times": [0.0, 0.5, 1.0]},
    "output": {"cells": [8, 4]},
}


def mutate(path: str, value):
    """A copy of BASE with the value at a dotted path (list items as [i]) set; None deletes."""
    data = copy.deepcopy(BASE)
    keys = path.replace("[", ".").replace("]", "").split(".")
    node = data
    for key in keys[:-1]:
        node = node[int(key)] if key.isdigit() else node[key]
    last = int(keys[-1]) if keys[-1].isdigit() else keys[-1]
    if value is None:
        del node[last]
    else:
        node[last] = value
    return data


BAD = [
    (mutate("reactions[0].equation", "A + Q -> A"), "reactions[0].equation names unknown species 'Q'"),
    (mutate("species[1].name", "A"), "species[1].name 'A' duplicates species[0]"),
    (mutate("motions.m.D_act", -1.0), "motions.m.D_act must be >= 0, got -1.0"),
    (mutate("reactions[0].k", -1.0), "reactions[0].k must be >= 0, got -1.0"),
    (mutate("time.dt", 0.0), "time.dt must be > 0, got 0.0"),
    (mutate("time.output_times", [0.0, 2.0]), "time.output_times[1] must lie in [0, t_end = 1.0], got 2.0"),
    (mutate("initial[0].region.upper", [5.0, 1.0]), "initial[0].region reaches outside the domain"),
    (mutate("population.n_robots", 0), "population.n_robots must be >= 1, got 0"),
    (mutate("motions.m.velocity", [1.0, "sin(x"]), "motions.m.velocity[1]: cannot parse"),
    (
        mutate("motions.m.velocity", [1.0, "__import__('os').getcwd()"]),
        "the functions sin, cos",
    ),
    (
        mutate("motions.m.velocity", [1.0, 0.0, 0.0]),
        "motions.m.velocity must have 2 component(s) (the domain is 2-D), got 3",
    ),
    (mutate("colour", "blue"), "colour is not a known key"),
    (mutate("time.dtt", 0.1), "time.dtt is not a known key"),
    (mutate("species[0].motion", "fly"), "species[0].motion 'fly' is not defined in motions"),
    (mutate("initial[0].species", "Z"), "initial[0].species 'Z' is not a declared species"),
    (mutate("initial[0].count", 10), "initial[0] must give exactly one of concentration or count"),
    (mutate("domain.lower", [5.0, 0.0]), "domain.lower[0] must be < domain.upper[0]"),
    (mutate("output.cells", [8, 0]), "output.cells[1] must be >= 1, got 0"),
    (mutate("motions.m.velocity", [1.0, "z"]), "motions.m.velocity[1] uses z, not a coordinate of a 2-D domain"),
    (mutate("reactions[0].equation", "A => B"), "must contain exactly one '->'"),
    (mutate("time", None), "time is required but missing"),
    (
        mutate("initial[1].region.shape", "hexagon"),
        "initial[1].region.shape must be 'rectangle' or 'disc', got 'hexagon'",
    ),
    (mutate("time.output_times", [0.5, 0.0]), "time.output_times must be in increasing order"),
    (mutate("time.dt", 2.0), "time.dt must be <= time.t_end"),
    (mutate("population.mass", 0.1), "population must give exactly one of n_robots or mass"),
    (mutate("initial[1].region.radius", 0.01), "initial[1].region contains no output cell centre"),
    (mutate("species[0].name", "1A"), "species[0].name must be a name of letters"),
    (
        mutate("domain.boundary", [["periodic", "open"], "open"]),
        "domain.boundary[0]: periodic must apply to both sides",
    ),
    (mutate("options", {"micro": {"r_sim": -1.0}}), "options.micro.r_sim must be >= 1, got -1.0"),
    (
        mutate("domain.boundary", "sticky"),
        "domain.boundary must be one of 'open', 'reflecting' or 'periodic', got 'sticky'",
    ),
    (mutate("time.t_end", 1.005), "must be a whole number of steps"),
    (mutate("initial[0].region.lower", [0.0]), "initial[0].region must have 2 component(s)"),
    (mutate("motions.m.velocity", [1.0, "x.real"]), "attribute access ('.real') is not allowed"),
    # strict types: a number in quotes is text, refused where only a number is allowed
    (mutate("population.n_robots", "10000"), "population.n_robots must be a whole number, not text ('10000'"),
    (mutate("motions.m.D_inh", "0.01"), "motions.m.D_inh must be a number, not text ('0.01'"),
    (mutate("output.cells", ["8", 4]), "output.cells[0] must be a whole number, not text ('8'"),
    (mutate("time.dt", "0.01"), "time.dt must be a number, not text ('0.01'"),
    (
        mutate("options", {"macro": {"fv": {"refine": "2"}}}),
        "options.macro.fv.refine must be a whole number, not text ('2'",
    ),
]


def test_base_scenario_is_valid():
    sc = Scenario.from_dict(BASE)
    assert sc.dim == 2 and sc.species_names == ("A", "F", "W")
    assert sc.mass == pytest.approx(1.0 * 4 * 0.25 / 100)  # 4 cells of 0.5 x 0.5 m^2 hold x = 1


@pytest.mark.parametrize("data, message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_scenario_file_is_reported(tmp_path, data, message):
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert any(message in p for p in info.value.problems), info.value.problems
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 1
    assert message in result.output


def test_a_rate_in_quotes_is_an_expression_with_the_same_value():
    # k takes a number or an expression of x, y, z, t; "10000" is the constant expression 10000,
    # folded to the number at parse time, so the run is the run of k = 10000
    quoted, plain = Scenario(**mutate("reactions[0].k", "10000")), Scenario(**mutate("reactions[0].k", 10000.0))
    assert quoted.network.k.tolist() == plain.network.k.tolist() == [10000.0]
    assert quoted.network.k_expr == plain.network.k_expr


def test_a_problem_shared_by_several_items_is_one_line():
    from adrswarm.scenario.messages import fold_repeats

    lines = [f"reactions[{i}] (A{i} -> B): k is too large" for i in (0, 1, 2, 4)]
    lines += ["reactions[3] (A3 -> B): k must be >= 0", "task B0: too fast", "task B1: too fast", "other"]
    assert fold_repeats(lines) == [
        "reactions[0] (A0 -> B) and 3 more (reactions 1-2, 4): k is too large",
        "reactions[3] (A3 -> B): k must be >= 0",
        "task B0 and 1 more (B1): too fast",
        "other",
    ]
    assert ScenarioError(lines).problems == fold_repeats(lines)


def test_validate_lists_every_problem(tmp_path):
    data = mutate("reactions[0].k", -1.0)
    data["time"]["dt"] = -0.1
    data["colour"] = 1
    path = tmp_path / "three.toml"
    path.write_text(tomli_w.dumps(data))
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 3 and all(line.startswith(f"{path}: ") for line in lines), lines


def test_not_toml_and_missing_file(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text("domain = [")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "nope.toml")


def test_toml_round_trip_is_lossless(tmp_path):
    sc = Scenario.from_dict(BASE).with_options("micro", encounter="policy", r_e=0.05)
    path = tmp_path / "s.toml"
    sc.to_toml(path)
    again = load_scenario(path)
    assert again == sc and again.hash == sc.hash
    assert again.options.micro.r_e == 0.05


def test_particle_sets_in_a_file_that_states_method_fv_warn_in_one_line(tmp_path):
    import warnings

    from adrswarm.scenarios import pollination

    # the built-in carries the paper's particle_sets for SPH runs and leaves the method at its
    # default: written and read back, it is equal and says nothing
    sc = pollination()
    path = tmp_path / "p.toml"
    text = sc.to_toml(path)
    assert "particle_sets" in text and "method" not in text.split("[options.macro]")[1].split("\n[")[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_scenario(path) == sc
    # a file that chose method = "fv" beside particle_sets is told they are not read
    path.write_text(text.replace("[options.macro]\n", '[options.macro]\nmethod = "fv"\n', 1))
    with pytest.warns(UserWarning, match=r'particle_sets is not read with method = "fv"') as caught:
        assert load_scenario(path) == sc
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    # a chosen SPH method reads them: no warning
    path.write_text(text.replace("[options.macro]\n", '[options.macro]\nmethod = "sph"\n', 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_scenario(path).options.macro.method == "sph"


def test_with_options_changes_only_the_nested_keys_it_names():
    sc = Scenario.from_dict(BASE).with_options("macro", fv={"refine": 4, "limiter": "minmod"})
    again = sc.with_options("macro", fv={"refine": 2}, h=0.5)
    assert again.options.macro.fv.refine == 2 and again.options.macro.fv.limiter == "minmod"
    assert again.options.macro.h == 0.5


def test_scenario_is_inert_and_replace_validates():
    sc = Scenario.from_dict(BASE)
    with pytest.raises(ValidationError, match="frozen"):
        sc.name = "other"
    with pytest.raises(ScenarioError, match="time.dt must be > 0"):
        sc.replace(time={"dt": -1.0, "t_end": 1.0})
    assert sc.replace(name="x").name == "x" and sc.name == "base"


def test_count_initial_condition_spreads_mass_over_cells():
    sc = Scenario.from_dict(BASE)
    x0 = sc.initial_concentration()
    cells = np.count_nonzero(x0[1])
    assert x0[1].sum() * sc.grid.cell_volume == pytest.approx(sc.mass * 50)
    assert sc.initial_counts()[1].sum() == 50 and cells > 0


def test_velocity_divergence():
    sc = Scenario.from_dict(mutate("motions.m.velocity", ["x * y", "-y"]))
    field = sc.motion_of("A").field
    pts = np.array([[1.0, 2.0], [0.5, 0.5]])
    np.testing.assert_allclose(field.divergence(pts), pts[:, 1] - 1.0)
    assert not field.is_divergence_free and Scenario.from_dict(BASE).motion_of("A").field.is_divergence_free


def test_shipped_examples_state_only_the_options_they_change():
    # an option pinned at its default goes stale when the default changes: examples leave it out
    import tomllib
    from pathlib import Path

    from adrswarm.options import ModelOptions

    defaults = ModelOptions().model_dump()

    def pinned(table: dict, default: dict, where: str):
        for key, value in table.items():
            if key == "particle_sets" or key not in default:
                continue
            if isinstance(value, dict):
                yield from pinned(value, default[key], f"{where}.{key}")
            elif value == default[key] or (isinstance(default[key], tuple) and tuple(value) == default[key]):
                yield f"{where}.{key} = {value!r}"

    examples = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.toml"))
    assert examples
    for path in examples:
        data = tomllib.loads(path.read_text())
        assert list(pinned(data.get("options", {}), defaults, f"{path.name}: options")) == []
