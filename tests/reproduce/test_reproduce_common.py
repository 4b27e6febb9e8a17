"""Numerical helpers of the reproduction against exact answers, and the section record."""

import math

import numpy as np
import pytest

from adrswarm.reproduce.accuracy import _noise_floor
from adrswarm.reproduce.common import Check, Section, Table, crossing, peak, power_fit
from adrswarm.reproduce.report import format_cell, malformed_rows, non_finite_cells


def test_peak_is_exact_for_a_parabola_and_falls_back_at_the_ends():
    k = np.arange(1.0, 16.0)
    kp, vp = peak(k, 5.0 - 0.3 * (k - 3.4) ** 2)  # vertex off the grid
    assert kp == pytest.approx(3.4, abs=1e-12)
    assert vp == pytest.approx(5.0, abs=1e-12)
    assert peak(k, -k) == (1.0, -1.0)  # maximum at the first point: no refinement


def test_crossing_interpolates_linearly_and_respects_after():
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y = np.array([0.0, 2.0, 1.5, 0.5, 0.0])
    assert crossing(x, y, 1.0) == pytest.approx(2.5)
    assert crossing(x, y, 1.0, after=2.9) is None
    assert crossing(x, y, 5.0) is None


def test_power_fit_recovers_exponent_and_prefactor():
    n = np.geomspace(1e3, 1e6, 7)
    p, c = power_fit(n, 0.02 * n**-0.5)
    assert p == pytest.approx(-0.5, abs=1e-12)
    assert c == pytest.approx(0.02, rel=1e-10)


def test_noise_floor_fit_is_exact_on_noise_plus_floor():
    n = np.geomspace(1e3, 1e6, 7)
    a, f = _noise_floor(n, np.sqrt(4e-3 / n + (2e-5) ** 2))
    assert a == pytest.approx(4e-3, rel=1e-9)
    assert f == pytest.approx(2e-5, rel=1e-6)
    a0, f0 = _noise_floor(n, np.sqrt(4e-3 / n))  # pure noise: no floor
    assert f0 == pytest.approx(0.0, abs=1e-9)
    assert a0 == pytest.approx(4e-3, rel=1e-6)


def test_section_round_trips_and_non_finite_cells_are_found():
    sec = Section(
        "x",
        "X",
        tables=[Table("t", ["a", "b"], [[1.0, "text"], [math.nan, 2]])],
        checks=[Check("c", "p", "m", True)],
        figures=[("f.png", "cap")],
    )
    back = Section.from_json(sec.to_json())
    assert back.checks[0].matched is True and back.figures == [("f.png", "cap")]
    assert non_finite_cells([back]) == ["x/t/1/a"]
    assert malformed_rows([back]) == []
    back.tables[0].rows.append([1.0])
    assert malformed_rows([back]) == ["x/t/2"]


def test_format_cell():
    assert format_cell(3) == "3"
    assert format_cell(2.0) == "2"
    assert format_cell(1.23456e-4) == "0.0001235"
    assert format_cell("a|b") == "a\\|b"
