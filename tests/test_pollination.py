import numpy as np
import pytest

from adrswarm import load_scenario
from adrswarm.scenarios import PARAMETER_SETS, builtin_path, pollination
from adrswarm.scenarios.pollination import MAX_FLIGHT_SPEED, constrained_D, flight_speed


def test_shipped_toml_loads_to_the_builtin():
    assert load_scenario(builtin_path("pollination")) == pollination()


def test_element_mass_and_flower_concentration():
    sc = pollination(n_robots=10_000)
    assert sc.mass == pytest.approx(6e-4, rel=1e-12)
    x0 = sc.initial_concentration()
    for name in ("U1", "U2"):
        field = x0[sc.species_names.index(name)]
        assert np.count_nonzero(field) == 96  # G_Uk
        assert np.unique(field[field > 0]) == pytest.approx([0.375])
        assert field.sum() * sc.grid.cell_volume == pytest.approx(36.0)
    assert x0[0].sum() == pytest.approx(6.0)  # x_B0 = 1 on the 6 hive cells
    counts = sc.initial_counts()
    assert counts[0].sum() == 10_000 and counts[4].sum() == 60_000


def test_rates_equal_equations_20_21_term_by_term():
    k = 7.3
    sc = pollination(k=k)
    rng = np.random.default_rng(2)
    x = rng.uniform(size=(9, 5, 7))
    B0, B1, B2, B3, U1, U2, P1, P2, W = x
    expected = {
        "U1": -k * (B2 * U1 + B3 * U1),
        "P1": k * (B2 * U1 + B3 * U1),
        "U2": -k * (B1 * U2 + B3 * U2),
        "P2": k * (B1 * U2 + B3 * U2),
        "W": k * (B1 * U1 + B1 * P1 + B2 * U2 + B2 * P2 + B3 * P1 + B3 * P2),
        "B0": -k * B0 * (U1 + U2 + P1 + P2),
        "B1": k * (B0 * U1 + B0 * P1 - B1 * U2 - B1 * P2),
        "B2": k * (B0 * U2 + B0 * P2 - B2 * U1 - B2 * P1),
        "B3": k * (B1 * U2 + B1 * P2 + B2 * U1 + B2 * P1),
    }
    rates = sc.network.rates(x)
    for i, name in enumerate(sc.species_names):
        np.testing.assert_allclose(rates[i], expected[name], rtol=1e-13, atol=1e-15, err_msg=name)


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_table_one_presets_meet_the_flight_speed_constraint(name):
    sc = pollination(params=name)
    motion = sc.motion_of("B0")
    v, D = motion.field.vector[0], motion.D
    assert (v, D, sc.reactions[0].k) == (
        PARAMETER_SETS[name]["v"],
        PARAMETER_SETS[name]["D"],
        PARAMETER_SETS[name]["k"],
    )
    # Table I gives D to 4 significant figures, so the constraint holds to that precision.
    assert flight_speed(v, D, sc.time.dt) == pytest.approx(MAX_FLIGHT_SPEED, rel=2e-4)
    sigma_ratio = np.sqrt(2 * D * sc.time.dt) / (v * sc.time.dt)
    assert sigma_ratio == pytest.approx({"par1": 0.5, "par2": 2.0, "par3": 0.5, "par4": 2.0}[name], rel=2e-4)
    assert constrained_D(v, sc.time.dt) == pytest.approx(D, rel=2e-4)


def test_overrides_reach_the_scenario():
    sc = pollination(
        "par2",
        n_robots=1000,
        v=5.0,
        D=0.02,
        D_inh=0.005,
        k=3.0,
        dt=0.004,
        t_end=2.0,
        output_times=[0.0, 1.0, 2.0],
        flowers_per_plant=500,
        hive=((1.0, 6.0), (3.0, 9.0)),
        row_x=(10.0, 30.0),
        row_cultivars=(1, 2),
        plant_y=(5.0, 12.0),
        canopy=(2.0, 2.0),
    )
    m = sc.motion_of("B2")
    assert m.field.vector.tolist() == [5.0, 0.0] and m.D == pytest.approx(0.02) and m.D_inh == 0.005
    assert (
        {r.k for r in sc.reactions} == {3.0} and sc.time.dt == 0.004 and sc.output_times().tolist() == [0.0, 1.0, 2.0]
    )
    assert sc.initial_counts()[sc.species_names.index("U1")].sum() == 1000  # 2 plants x 500
    assert sc.mass == pytest.approx(6.0 / 1000)


def test_bad_override_is_reported():
    with pytest.raises(ValueError, match="params must be one of"):
        pollination("par9")
    with pytest.raises(ValueError, match="D_inh"):
        pollination(D=0.001, D_inh=0.01)
