"""Pollination metrics against hand-computed masses and the well-mixed model's conservation law."""

import numpy as np
import pytest

from adrswarm.metrics import (
    eta_poll,
    eta_waste,
    pollinated_fraction,
    pollination_ratio,
    species_mass,
)
from adrswarm.result import make_result
from adrswarm.scenarios import pollination
from adrswarm.simulate import simulate


@pytest.fixture(scope="module")
def scenario():
    return pollination("par1", n_robots=1000, t_end=1.0, output_every=0.5)


def _result(scenario, masses: dict[str, list[float]]):
    """A Result whose mass variable is set by hand (fields are zero: metrics use masses only)."""
    names = scenario.species_names
    times = np.array([0.0, 0.5, 1.0])
    mass = np.zeros((len(times), len(names)))
    for s, values in masses.items():
        mass[:, names.index(s)] = values
    conc = np.zeros((len(times), len(names)) + scenario.grid.shape)
    return make_result(scenario, "wellmixed", times, conc, mass)


def test_metrics_match_hand_computation(scenario):
    r = _result(
        scenario,
        {"U1": [36, 30, 20], "U2": [36, 36, 28], "P1": [0, 6, 16], "P2": [0, 0, 8], "W": [0, 2, 6]},
    )
    m0 = 72.0
    np.testing.assert_allclose(eta_poll(r), [0, 6 / m0, 24 / m0], rtol=1e-15)
    np.testing.assert_allclose(eta_waste(r), [0, 2 / m0, 6 / m0], rtol=1e-15)
    ratio = pollination_ratio(r)
    assert np.isnan(ratio[0])  # 0/0 before any visit
    np.testing.assert_allclose(ratio[1:], [3.0, 4.0], rtol=1e-15)
    assert eta_poll(r, time=1.0) == pytest.approx(24 / m0, rel=1e-15)
    assert isinstance(eta_waste(r, time=0.5), float)
    assert pollinated_fraction(r, 1.0, cultivar=1) == pytest.approx(16 / 36, rel=1e-15)
    assert pollinated_fraction(r, 1.0, cultivar=2) == pytest.approx(8 / 36, rel=1e-15)
    assert pollinated_fraction(r, 1.0) == eta_poll(r, 1.0)
    assert species_mass(r, ["P1", "P2"], 0.5) == 6.0


def test_ratio_is_infinite_when_only_waste_is_zero(scenario):
    r = _result(scenario, {"U1": [36, 30, 30], "U2": [36, 36, 36], "P1": [0, 6, 6]})
    assert pollination_ratio(r, 0.5) == np.inf


def test_bad_input_is_rejected(scenario):
    r = _result(scenario, {"U1": [36, 30, 20], "P1": [0, 6, 16]})
    with pytest.raises(ValueError, match="not an output time"):
        eta_poll(r, time=0.7)
    with pytest.raises(ValueError, match="cultivar"):
        pollinated_fraction(r, cultivar=3)
    with pytest.raises(ValueError, match="no flowers of cultivar 2"):
        pollinated_fraction(r, cultivar=2)
    empty = _result(scenario, {"W": [0, 1, 2]})
    with pytest.raises(ValueError, match="no flower mass"):
        eta_waste(empty)


def test_wellmixed_conserves_flowers_so_eta_poll_is_one_minus_unpollinated(scenario):
    # U_k + P_k is conserved by (20): eta_poll = 1 - (M_U1 + M_U2) / M_0(t=0) to solver tolerance.
    r = simulate(scenario, model="wellmixed")
    m0 = species_mass(r, ["U1", "U2"], 0.0)
    expected = 1.0 - species_mass(r, ["U1", "U2"]) / m0
    np.testing.assert_allclose(eta_poll(r), expected, atol=1e-9)
    assert np.all(np.diff(eta_waste(r)) >= 0)  # W only grows
