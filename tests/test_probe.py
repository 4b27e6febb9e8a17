"""The one probe (adrswarm.probe): where and when every check, bound and step reads a field."""

import copy

import numpy as np
import pytest

from adrswarm import Scenario, ScenarioError, probe
from adrswarm.expression import Expression
from adrswarm.motion import VelocityField

BASE = {
    "domain": {"lower": [0.0, 0.0], "upper": [4.0, 2.0], "boundary": "reflecting"},
    "motions": {"m": {"velocity": [1.0, 0.0]}},
    "species": [{"name": "A", "motion": "m"}],
    "initial": [
        {
            "species": "A",
            "region": {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [1.0, 1.0]},
            "concentration": 1.0,
        },
    ],
    "population": {"n_robots": 100},
    "time": {"dt": 0.01, "t_end": 2.0, "output_times": [0.0, 0.37, 2.0]},
    "output": {"cells": [8, 4]},
}


def _scenario(**changes) -> Scenario:
    data = copy.deepcopy(BASE)
    data.update(changes)
    return Scenario(**data)


def _as_set(points) -> set:
    return {tuple(np.round(q, 12)) for q in points}


def test_points_hold_every_corner_and_every_cell_centre_of_a_small_grid():
    s = _scenario()
    pts = _as_set(probe.points(s))
    corners = {(x, y) for x in (0.0, 4.0) for y in (0.0, 2.0)}
    assert corners <= pts
    assert _as_set(s.grid.centers()) <= pts
    # the lattice: 65 points per axis in 2-D (steps 1/16 and 1/32), which holds these centres already
    assert len(pts) == 65 * 65


def test_points_of_a_large_grid_stay_small_and_reach_both_ends():
    s = _scenario(
        domain={"lower": [0.0], "upper": [1.0]},
        motions={"m": {"velocity": [1.0]}},
        initial=[
            {"species": "A", "region": {"shape": "rectangle", "lower": [0.0], "upper": [0.5]}, "concentration": 1.0}
        ],
        output={"cells": [10**7]},
    )
    pts = probe.points(s)[:, 0]
    assert len(pts) <= 2 * 257  # no grid of 1e7 centres is built
    h = 1e-7
    assert np.isclose(pts, h / 2, rtol=0, atol=1e-15).any() and np.isclose(pts, 1 - h / 2, atol=1e-15).any()


def test_times_are_zero_for_a_steady_field_and_cover_the_run_otherwise():
    s = _scenario()
    assert list(probe.times(s, Expression.parse("x + 1"))) == [0.0]
    t = probe.times(s, Expression.parse("t * x"))
    assert t[0] == 0.0 and t[-1] == 2.0 and 0.37 in t and len(t) == 257 + 1  # 0.37 is an output time
    fine = probe.times(s, Expression.parse("t"), every_step=True)
    assert np.isin(np.arange(0, 401) * 0.005, fine).sum() >= 400  # every step's start and middle


def test_first_nonfinite_names_the_first_bad_point_and_time():
    s = _scenario()
    pts = probe.points(s)
    # 1 / (t - 1): the 257 times over [0, 2] hold t = 1 exactly; x outermost, so the first point is (0, 0)
    q, t = probe.first_nonfinite(Expression.parse("1 / (t - 1) + x"), pts, probe.times(s, Expression.parse("t")))
    assert t == 1.0 and tuple(q) == (0.0, 0.0)
    # sqrt(y - x + 3) < 0 first where x - y > 3, scanning x outermost: x = 3.0625 (lattice step 1/16), y = 0
    q, t = probe.first_nonfinite(Expression.parse("sqrt(y - x + 3)"), pts, [0.0])
    assert tuple(q) == (3.0625, 0.0) and t == 0.0
    assert probe.first_nonfinite(Expression.parse("sqrt(y - x + 4)"), pts, [0.0]) is None
    # vector fields: a bad component at any point is found
    assert probe.first_nonfinite(VelocityField.from_spec(["1", "1 / (x - 4)"]), pts, [0.0])[0][0] == 4.0


def test_max_speed_is_exact_where_the_largest_value_lies_on_the_probe():
    # |v| = sqrt(x^2 + y^2) is largest at the corner (4, 2); t * x at t_end and x = 4
    s = _scenario(motions={"m": {"velocity": ["x", "y"]}})
    assert probe.max_speed(s, s.motions["m"]) == pytest.approx(np.hypot(4.0, 2.0), rel=1e-15)
    s = _scenario(motions={"m": {"velocity": ["t * x", "0"]}})
    assert probe.max_speed(s, s.motions["m"]) == 8.0
    assert list(probe.max_speed_per_axis(s, [s.motions["m"].field])) == [8.0, 0.0]
    # a shift (a moving frame's velocity) is taken off before the maximum
    shift = lambda t: np.array([t * 2.0, 0.0])  # noqa: E731
    assert list(probe.max_abs(s, s.motions["m"].field, shift)) == [4.0, 0.0]  # t (x - 2) at t = 2, x = 4


def test_validation_reads_velocities_through_the_probe():
    # a pole at t = 1.0 only: found because the probe's times hold 1.0 (9 times over [0, 2] did too,
    # a pole at t = 1.0078125 = 129/128 only the 257 do)
    with pytest.raises(ScenarioError, match=r"t = 1.0078125"):
        _scenario(motions={"m": {"velocity": ["1 / (t - 1.0078125)", "0"]}})
    with pytest.raises(ScenarioError, match=r"divergence .* \(x, y\) = \(0.0, 0.0\)"):
        _scenario(motions={"m": {"velocity": ["sqrt(x)", "0"]}})
