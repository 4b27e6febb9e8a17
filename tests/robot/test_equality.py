"""The exported C decides exactly as the micro model's policy mode, and the Python runtime exactly
as the C: every decision of the tracked robots of each shipped example the policy mode serves,
over at least 1e5 robot-steps each, from the inputs the micro model used (tests/robot/twin.py)."""

from __future__ import annotations

from pathlib import Path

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
}


def noisy_pollination(tmp_path) -> Path:
    """The built-in with robots that have inherent noise (D_inh > 0: the controller adds D_act)."""
    data = load_scenario(builtin_path("pollination")).to_dict()
    data["motions"]["flight"].update({"D_inh": 0.005, "D_act": 0.01181})
    path = tmp_path / "noisy.toml"
    path.write_text(Scenario.from_dict(data).to_toml())
    return path


@pytest.mark.parametrize("name", [*CASES, "pollination-noisy"])
def test_every_decision_equals_the_micro_model(name, tmp_path):
    if name == "pollination-noisy":
        path, n_robots, n_track, t_end = noisy_pollination(tmp_path), 400, 40, None
    else:
        path, n_robots, n_track, t_end = CASES[name]
    policy, flown = policy_scenario(load_scenario(path), n_robots=n_robots, t_end=t_end)
    native = compile_harness(policy, tmp_path)
    tally = replay(flown, native, Runtime(policy), seed=11, n_track=n_track)
    assert tally.mismatches[:5] == []
    assert tally.decisions >= MIN_DECISIONS
    assert tally.encounters > 0 and tally.sensed > tally.encounters


def test_recruitment_is_refused_in_one_line():
    policy = from_scenario(load_scenario(EXAMPLES / "recruitment.toml"))
    with pytest.raises(ExportError) as err:
        program_of(policy)
    assert "\n" not in str(err.value) and "C + S -> C + R" in str(err.value) and "between two robots" in str(err.value)
