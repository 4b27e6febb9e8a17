"""The conflict rule on a robot equals the micro model's: robots crowd a few flowers, so many
choose a flower another robot changes first in the same step (tests/robot/twin.py replays every
such resolution with the export's retarget and compares it with the micro model)."""

from __future__ import annotations

import pytest
from twin import replay

import adrswarm
from adrswarm.policy import apply_policy, from_scenario
from adrswarm.robot import Runtime, program_of
from adrswarm.robot.harness import compile_harness
from adrswarm.scenario import Scenario

A = 60.0  # k m dt / V_e = 60 * 1e-3 * 0.01 / (pi 0.1^2) = 0.019 per flower sensed (B + U: 0.038)


def crowd(k: str | None = None, t_end: float = 10.0, n_robots: int = 400) -> Scenario:
    """``n_robots`` robots A crowd 30 flowers U on the same disc (r_e = 0.1: about 100 robots
    within r_e of each flower at the start, each choosing it with 0.019 per step): A turns U
    into P and becomes B, B turns P back and becomes A again, spontaneously too. The conflicts
    retarget with k_new / k_chosen = 1/2 (A chose U, finds P) and 2 (B chose P, finds U: the
    rule saturates). ``k``: every encounter rate times this factor of x, y (None: 1)."""
    f = "" if k is None else f" * ({k})"
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": "reflecting"},
            "motions": {"m": {"velocity": [0.0, 0.0], "D_act": 1e-4}},
            "species": [
                {"name": "A", "motion": "m"},
                {"name": "B", "motion": "m"},
                {"name": "U"},
                {"name": "P"},
                {"name": "W"},
            ],
            "reactions": [
                {"equation": "A + U -> B + P", "k": f"{A}{f}"},
                {"equation": "A + P -> B + P", "k": f"{A / 2}{f}"},
                {"equation": "B + P -> A + U", "k": f"{A}{f}"},
                {"equation": "B + U -> A + U + W", "k": f"{2 * A}{f}"},
                {"equation": "B -> A", "k": 1.0},
            ],
            "initial": [
                {"species": "A", "region": {"shape": "disc", "center": [0.5, 0.5], "radius": 0.2}, "count": n_robots},
                {"species": "U", "region": {"shape": "disc", "center": [0.5, 0.5], "radius": 0.2}, "count": 30},
            ],
            "population": {"mass": 1e-3},
            "time": {"dt": 0.01, "t_end": t_end, "output_every": t_end},
            "output": {"cells": [10, 10]},
            "options": {"micro": {"encounter": "policy", "r_e": 0.1}},
        }
    )


# "x < 0.5": the rates are 0 over half the flowers, so a robot at x < 0.5 that chose a flower at
# x >= 0.5 meets k_chosen = 0 where the flower is when it conflicts (micro.compiled.conflict_share)
@pytest.mark.parametrize("k", [None, "x < 0.5"])
def test_every_conflict_resolves_as_in_the_micro_model(k, tmp_path):
    scenario = crowd(k)
    policy = from_scenario(scenario)
    flown = apply_policy(scenario, policy)
    program = program_of(policy)
    native = compile_harness(program, tmp_path)
    tally = replay(flown, native, Runtime(program), seed=5, n_track=110)
    assert tally.mismatches[:5] == []
    assert tally.decisions >= 100_000
    # conflicts of the tracked robots, each checked (the final task), and of all robots on the
    # flowers the tracked ones chose (the flower's species after the step)
    assert tally.conflicts > 1000 and tally.flowers > tally.conflicts


def test_a_zero_rate_where_the_flower_is_does_not_stop_the_micro_model():
    # before micro.compiled.conflict_share, k_new / k_chosen raised ZeroDivisionError in numba
    # here (a robot at x < 0.5 that chose a flower at x >= 0.5 and conflicts). The rule counts
    # k_chosen = 0 as its limit:
    # a matching reaction with k_new > 0 fires, one with k_new = 0 adds nothing.
    scenario = crowd("x < 0.5", t_end=1.0)
    flown = apply_policy(scenario, from_scenario(scenario))
    res = adrswarm.simulate(flown, model="micro", seed=3)
    assert res.attrs["conflicts"] > 100
