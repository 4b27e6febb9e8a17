"""The exported C decides exactly as the micro model's policy mode, and the Python runtime exactly
as the C: every decision of the tracked robots of each shipped example the policy mode serves,
over at least 1e5 robot-steps each, from the inputs the micro model used (tests/robot/twin.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from twin import policy_scenario, replay

from adrswarm.policy import from_scenario
from adrswarm.robot import ExportError, Runtime, program_of
from adrswarm.robot.harness import compile_harness
from adrswarm.scenario import Scenario, load_scenario
from adrswarm.scenarios import builtin_path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
MIN_DECISIONS = 100_000

# (example, robots flown, robots tracked, t_end): few robots, many steps
CASES = {
    "pollination": (builtin_path("pollination"), 400, 40, None),
    "pollination-failures": (EXAMPLES / "pollination-failures.toml", 400, 40, None),
    "pollination-return": (EXAMPLES / "pollination-return.toml", 400, 40, None),
    "pollination-rows": (EXAMPLES / "pollination-rows.toml", 400, 40, None),
    "pollination-gust": (EXAMPLES / "pollination-gust.toml", 400, 40, None),
    "foraging": (EXAMPLES / "foraging.toml", 400, 55, None),
    "recruitment": (EXAMPLES / "recruitment.toml", 400, 55, None),
}
# A robot senses with one r_e (as the micro model's policy mode): recruitment's default radii,
# each task's own sigma, differ, so its policy is made with one.
R_E = {"recruitment": 0.05}


def noisy_pollination(tmp_path) -> Path:
    """The built-in with robots that have inherent noise (D_inh > 0: the controller adds D_act)."""
    data = load_scenario(builtin_path("pollination")).to_dict()
    data["motions"]["flight"].update({"D_inh": 0.005, "D_act": 0.01181})
    path = tmp_path / "noisy.toml"
    path.write_text(Scenario.from_dict(data).to_toml())
    return path


def tabulated_pollination(tmp_path) -> Path:
    """The built-in with fields given as data: the flight speed a table over t, every encounter
    rate a piecewise-constant table over y (10 over rows 1-2, 0 over row 3)."""
    data = load_scenario(builtin_path("pollination")).to_dict()
    t = np.linspace(0.0, 6.2, 13)
    data["tables"] = {
        "gustv": {"axes": ["t"], "t": t.tolist(), "values": (8.2 - 0.8 * np.sin(t) ** 2).tolist()},
        "rowk": {"axes": ["y"], "y": [0.0, 12.0, 18.0], "values": [10.0, 0.0, 0.0], "interpolation": "constant"},
    }
    data["motions"]["flight"]["velocity"] = ["gustv", 0.0]
    for r in data["reactions"]:
        r["k"] = "rowk"
    path = tmp_path / "tables.toml"
    path.write_text(Scenario.from_dict(data).to_toml())
    return path


def strong_recruitment(tmp_path) -> Path:
    """Recruitment with carriers from the start among the searchers and a recruitment rate 100 x
    the example's (k = 300): every step has claims, robots claimed by two carriers, carriers
    claimed themselves, so the pair rule's order and the partner's task change are exercised."""
    data = load_scenario(EXAMPLES / "recruitment.toml").to_dict()
    data["initial"].append({**data["initial"][0], "species": "C"})
    for r in data["reactions"]:
        if r["equation"] == "C + S -> C + R":
            r["k"] = 300.0
    path = tmp_path / "strong.toml"
    path.write_text(Scenario.from_dict(data).to_toml())
    return path


VARIANTS = {
    "pollination-noisy": noisy_pollination,
    "pollination-tables": tabulated_pollination,
    "recruitment-strong": strong_recruitment,
}


@pytest.mark.parametrize("name", [*CASES, *VARIANTS])
def test_every_decision_equals_the_micro_model(name, tmp_path):
    if name in VARIANTS:
        path, n_robots, n_track, t_end = VARIANTS[name](tmp_path), 400, 55 if "recruitment" in name else 40, None
    else:
        path, n_robots, n_track, t_end = CASES[name]
    scenario = load_scenario(path)
    r_e = R_E.get(name.split("-")[0])
    policy, flown = policy_scenario(scenario, n_robots=n_robots, t_end=t_end, r_e=r_e)
    program = program_of(policy, tables=scenario.table_data)
    native = compile_harness(program, tmp_path)
    tally = replay(flown, native, Runtime(program), seed=11, n_track=n_track)
    print(name, tally)
    assert tally.mismatches[:5] == []
    assert tally.decisions >= MIN_DECISIONS
    assert tally.encounters > 0 and tally.sensed > tally.encounters
    if program.has_pairs:  # robots heard, claimed, and claims settled against the micro model's
        assert tally.heard > tally.claims > 0 and tally.swarm_claims >= tally.claims


def test_a_robot_robot_rate_that_depends_on_position_is_refused_in_one_line():
    # the micro model runs only constant k between two robots, so no policy mode to be equal to
    policy = from_scenario(load_scenario(EXAMPLES / "recruitment.toml"), r_e=0.05)
    pairs = [e.model_copy(update={"k_expression": "3 * (x < 5)"}) if e.partner_mobile else e for e in policy.encounters]
    with pytest.raises(ExportError) as err:
        program_of(policy.model_copy(update={"encounters": pairs}))
    assert "\n" not in str(err.value) and "C + S -> C + R" in str(err.value) and "between two robots" in str(err.value)
