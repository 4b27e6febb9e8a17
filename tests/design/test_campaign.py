"""Multi-flight campaigns: the carried-over state (exact per element in the micro model, exact
fields in the macro model, conservation of flowers across flights), robot losses, validation,
and the campaign loop with a receding-horizon controller (small: few robots, two flights)."""

from __future__ import annotations

import numpy as np
import pytest

import adrswarm
from adrswarm.design import objectives as obj
from adrswarm.design.campaign import FixedPolicy, RecedingHorizon, campaign, load_campaign, moving_region
from adrswarm.flight_state import FlightState, carried_species, markers
from adrswarm.micro.state import StationaryElements
from adrswarm.scenario import ScenarioError

FLOWERS = ["U1", "U2", "P1", "P2"]


def small(**kw):
    args = {"n_robots": 300, "flowers_per_plant": 40, "t_end": 2.6, "output_every": None}
    args.update(kw)
    return adrswarm.scenarios.pollination(**args)


@pytest.fixture(scope="module")
def micro_flight():
    return adrswarm.simulate(small(), model="micro", seed=3, keep_stationary=True)


def test_markers_are_w_only_in_pollination():
    s = small()
    assert markers(s) == ("W",)
    assert carried_species(s) == ("U1", "U2", "P1", "P2")
    data = s.to_dict()
    data["species"].append({"name": "Z"})  # in no reaction: kept as it is, not reset
    assert carried_species(adrswarm.Scenario.from_dict(data)) == ("U1", "U2", "P1", "P2", "Z")


def test_micro_carry_over_is_exact_per_element(micro_flight):
    state = FlightState.from_result(micro_flight)
    assert state.elements is not None and state.robots == 300
    # No visits in flight 2 (k = 0): every flower must end exactly where and as flight 1 left it.
    second = adrswarm.simulate(small(k=0.0), model="micro", seed=4, keep_stationary=True, initial=state)
    assert np.array_equal(second["stationary_position"].values, micro_flight["stationary_position"].values)
    assert np.array_equal(second["stationary_species"].values, micro_flight["stationary_species"].values)
    before = micro_flight["concentration"].isel(time=-1).sel(species=FLOWERS)
    after = second["concentration"].isel(time=0).sel(species=FLOWERS)
    assert np.array_equal(before.values, after.values)
    assert float(second["mass"].isel(time=0).sel(species="W")) == 0.0  # markers restart each flight
    assert int(second["count"].isel(time=0).sel(species=["B0"]).sum()) == 300  # the robots start afresh


def test_flowers_are_conserved_cell_by_cell_over_flights(micro_flight):
    s = small()
    initial = s.initial_counts()
    names = s.species_names
    state = FlightState.from_result(micro_flight)
    second = adrswarm.simulate(s, model="micro", seed=5, keep_stationary=True, initial=state)
    m, vc = float(second.attrs["element_mass"]), float(second.attrs["cell_volume"])
    counts = np.rint(second["concentration"].isel(time=-1).values * vc / m).astype(np.int64)
    for k in (1, 2):
        u, p = names.index(f"U{k}"), names.index(f"P{k}")
        assert np.array_equal(counts[u] + counts[p], initial[u] + initial[p])
    poll = [float(r["mass"].isel(time=-1).sel(species=["P1", "P2"]).sum()) for r in (micro_flight, second)]
    assert poll[1] >= poll[0] > 0  # pollinated flowers carry over and only grow


def test_macro_state_starts_the_next_flight_with_its_fields_exactly():
    s = small()
    flight = adrswarm.simulate(s, model="macro", fv={"refine": 2})
    state = FlightState.from_result(flight)
    assert state.elements is None
    assert state.robots == pytest.approx(300, rel=1e-9)  # robots that left the field come home
    nxt = state.with_robots(120).start(s)
    fields = nxt.initial_concentration()
    for i, name in enumerate(state.species):
        assert np.array_equal(fields[nxt.species_names.index(name)], state.fields[i])
    assert nxt.mass == state.mass
    assert int(nxt.initial_counts()[nxt.species_names.index("B0")].sum()) == 120
    second = adrswarm.simulate(s, model="macro", initial=state.with_robots(120), fv={"refine": 2})
    total = {r: float(x["mass"].isel(time=-1).sel(species=FLOWERS).sum()) for r, x in (("1", flight), ("2", second))}
    assert total["2"] == pytest.approx(total["1"], rel=1e-12)  # U + P is conserved across flights


def test_mismatched_state_is_refused_before_any_run(micro_flight):
    state = FlightState.from_result(micro_flight)
    with pytest.raises(ScenarioError, match="grid"):
        state.start(small(cell_size=2.0))
    foraging = adrswarm.load_scenario("examples/foraging.toml")
    with pytest.raises(ScenarioError, match="species"):
        state.start(foraging)
    wrong = StationaryElements(position=state.elements.position[1:], species=state.elements.species[1:])
    with pytest.raises(ScenarioError, match="counts per output cell"):
        adrswarm.simulate(
            state.start(small()), model="micro", seed=1, initial=FlightState(**{**state.__dict__, "elements": wrong})
        )
    with pytest.raises(ValueError, match="micro model only"):
        adrswarm.simulate(small(), model="macro", keep_stationary=True)


def failures(n_robots=400):
    data = adrswarm.load_scenario("examples/pollination-failures.toml").to_dict()
    for ic in data["initial"][1:]:
        ic["count"] = 240  # 40 flowers per plant, as small()
    data.update(population={"n_robots": n_robots}, time={"dt": 0.002, "t_end": 3.0})
    return adrswarm.Scenario.from_dict(data)


def test_failure_rate_in_both_models_against_the_exact_decay():
    # The whole swarm is over the field until 3 s, so the failed mass is 6 (1 - exp(-0.05 t)).
    s = failures(n_robots=2000)
    exact = 1.0 - np.exp(-0.05 * 3.0)
    macro = adrswarm.simulate(s, model="macro", fv={"refine": 2})
    assert float(macro["mass"].isel(time=-1).sel(species="X")) / 6.0 == pytest.approx(exact, rel=1e-6)
    micro = adrswarm.simulate(s, model="micro", seed=7)
    failed = int(micro["count"].isel(time=-1).sel(species="X"))
    sd = np.sqrt(2000 * exact * (1 - exact))  # binomial
    assert abs(failed - 2000 * exact) < 4 * sd


def test_failed_robots_do_not_fly_again():
    s = failures()
    result = adrswarm.simulate(s, model="micro", seed=2, keep_stationary=True)
    failed = int(result["count"].isel(time=-1).sel(species="X"))
    state = FlightState.from_result(result)
    assert failed > 0 and state.robots == 400 - failed
    assert "X" in markers(s)


@pytest.mark.parametrize("lost", [0.0, 0.25])
def test_campaign_with_feedback_flies_its_plans_and_writes_every_flight(tmp_path, lost):
    template, lane, keep = moving_region(small(t_end=6.2), 0, 1, 0.0, 15.0)
    ties = [keep]
    method = "bounded" if lost else "grid"  # both planners: Brent (optimize) and a sweep of lanes
    controller = RecedingHorizon((lane,), obj.eta_poll(), method=method, budget=2, options={"fv": {"refine": 1}})
    ds = campaign(
        template,
        controller,
        flights=2,
        progress_objective=obj.eta_poll(),
        waste_objective=obj.eta_waste(),
        target=0.99,
        ties=ties,
        lost_fraction=lost,
        seed=1,
        out=tmp_path,
    )
    assert ds.sizes["flight"] == 2 and ds.attrs["flights_to_target"] == "not reached"
    assert ds["robots_flown"].values[0] == 300
    assert ds["robots_flown"].values[1] == round(ds["robots_home"].values[0] * (1 - lost))
    assert (ds["planning_runs"].values >= 2).all()
    flights = [adrswarm.result.load_result(tmp_path / f"flight-0{i}.nc") for i in (1, 2)]
    lanes = ds["decision:initial[0].region.lower[1]"].values
    for flown, y in zip(flights, lanes):
        hive = adrswarm.result.scenario_of(flown).initial[0].region
        assert hive.lower[1] == pytest.approx(y) and hive.upper[1] - hive.lower[1] == pytest.approx(3.0)
    assert ds["progress"].values[1] == pytest.approx(obj.eta_poll()(flights[1]))
    assert np.all(np.diff(ds["progress"].values) >= 0)
    saved = load_campaign(tmp_path / "campaign.nc")
    assert np.array_equal(saved["decision:initial[0].region.lower[1]"].values, lanes)
    with pytest.raises(FileExistsError):
        campaign(template, FixedPolicy({}), flights=1, progress_objective=obj.eta_poll(), out=tmp_path)


def test_campaign_arguments_are_checked():
    with pytest.raises(ScenarioError) as err:
        campaign(
            small(), FixedPolicy({}), flights=0, progress_objective=obj.eta_poll(), lost_fraction=1.0, model="nope"
        )
    text = str(err.value)
    assert "flights" in text and "lost_fraction" in text and "model" in text


def test_cli_flies_a_fixed_lane_and_reports_errors_in_one_line(tmp_path):
    from click.testing import CliRunner

    from adrswarm.cli import main

    params = ["-p", "n_robots=300", "-p", "flowers_per_plant=40", "-p", "t_end=2.6"]
    base = ["campaign", "pollination", *params, "--flights", "1", "--move-region", "0", "1", "0", "15"]
    res = CliRunner().invoke(main, [*base, "--fixed", "initial0_y=12", "--seed", "2", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert 'flight 1: {"initial[0].region.lower[1]": 12.0} robots 300' in res.output
    flown = adrswarm.result.scenario_of(adrswarm.result.load_result(tmp_path / "flight-01.nc"))
    assert list(flown.initial[0].region.lower) == [1.0, 12.0] and list(flown.initial[0].region.upper) == [3.0, 15.0]
    assert (tmp_path / "campaign.nc").exists()
    res = CliRunner().invoke(main, [*base, "--lost-fraction", "1", "--out", str(tmp_path / "x")])
    assert res.exit_code != 0 and "[0, 1)" in res.output and "Traceback" not in res.output
    res = CliRunner().invoke(main, [*base, "--fixed", "initial0_y", "--out", str(tmp_path / "x")])
    assert res.exit_code != 0 and "NAME=NUMBER" in res.output


def test_the_campaign_figure_shows_the_robot_count_only_when_robots_are_lost():
    import numpy as np
    import xarray as xr

    from adrswarm.design.campaign_plot import campaign_figure

    def summary(robots):
        n = len(robots)
        return xr.Dataset(
            {
                "progress": ("flight", np.linspace(0.2, 0.8, n)),
                "predicted": ("flight", np.full(n, np.nan)),
                "total_waste": ("flight", np.arange(n, dtype=float)),
                "robots_flown": ("flight", np.array(robots)),
            },
            coords={"flight": np.arange(1, n + 1)},
            attrs={"target": "none"},
        )

    steady = campaign_figure([summary([2000, 2000, 2000])], ["fixed"])
    assert len(steady.axes) == 2 and [a.get_title() for a in steady.axes] == [
        "measured (o), predicted (x)",
        "cumulative waste",
    ]
    # one campaign of two loses robots: the panel is back, with both campaigns' counts
    lossy = campaign_figure([summary([2000, 2000, 2000]), summary([2000, 1900, 1805])], ["fixed", "lossy"])
    assert len(lossy.axes) == 3 and lossy.axes[2].get_title() == "robots flown"
    assert [list(line.get_ydata()) for line in lossy.axes[2].get_lines()] == [[2000] * 3, [2000, 1900, 1805]]
