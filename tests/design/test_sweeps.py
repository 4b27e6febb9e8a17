"""Grid sweeps: values, shapes, ties and constraints, the cache, and the k curve of Fig. 6."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrswarm import scenarios, simulate
from adrswarm.design import FlightSpeedTie, Objective, ResultCache, best, objectives, sweep
from adrswarm.design.sweep import parse_values
from adrswarm.policy import RobotConstraints


def test_parse_values():
    assert parse_values("1:15:1") == [float(k) for k in range(1, 16)]
    assert parse_values("0.1:0.5:0.1") == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
    assert parse_values("1:3:5j") == [1.0, 1.5, 2.0, 2.5, 3.0]
    assert parse_values("1, 2,5") == [1.0, 2.0, 5.0]
    for bad in ("1:2", "3:1:1", "1:5:-1", "a,b"):
        with pytest.raises(ValueError, match="cannot read values"):
            parse_values(bad)


def test_dotted_path_grid_matches_the_closed_form(chains, client, tmp_path):
    # B(T) = k T exp(-k T) when both rates of the chain are k (A0 = 1, unit volume).
    ks, T = [0.5, 1.0, 2.0, 4.0], 0.5
    b = Objective("B", lambda r: float(r["mass"].sel(species="B").values[-1]), "max")
    ds = sweep(
        chains(T), {"reactions[0].k": ks, "reactions[1].k": ks}, [b], model="wellmixed", cache=tmp_path, client=client
    )
    assert ds["B"].shape == (4, 4)
    diagonal = np.diag(ds["B"].values)
    assert diagonal == pytest.approx([k * T * math.exp(-k * T) for k in ks], rel=1e-6)
    assert best(ds)["reactions[0].k"] == 4.0  # over an unequal pair B is largest for fast A -> B...
    assert best(ds)["reactions[1].k"] == 0.5  # ...and slow B -> C
    assert ds.attrs["n_computed"] == 16 and ds.attrs["n_cached"] == 0


def test_rerun_loads_every_point_from_the_cache(chains, client, tmp_path):
    b = Objective("B", lambda r: float(r["mass"].sel(species="B").values[-1]), "max")
    vary = {"reactions[*].k": [1.0, 2.0, 3.0]}
    first = sweep(chains(), vary, [b], model="wellmixed", cache=tmp_path, client=client)
    assert len(ResultCache(tmp_path).keys()) == 3
    second = sweep(chains(), vary, [b], model="wellmixed", cache=tmp_path, client=client)
    assert second.attrs["n_computed"] == 0 and second.attrs["n_cached"] == 3
    assert bool(second["from_cache"].all())
    np.testing.assert_array_equal(first["B"].values, second["B"].values)
    # Other options are another run: a different key, so nothing is reused.
    third = sweep(chains(), vary, [b], model="wellmixed", options={"rtol": 1e-10}, cache=tmp_path, client=client)
    assert third.attrs["n_computed"] == 3
    assert third["B"].values == pytest.approx(first["B"].values, rel=1e-6)


def test_flight_speed_tie_gives_table_one_diffusion(client, tmp_path):
    # Par 1 (v = 8.20) and Par 2 (v = 3.28) both sit on v + 2 sigma/dt = 16.4 ft/s (Table I).
    ds = sweep(
        "pollination",
        {"v": [3.28, 8.2]},
        [objectives.eta_poll(), objectives.robots_lost()],
        model="wellmixed",
        ties=[FlightSpeedTie(16.4)],
        cache=tmp_path,
        client=client,
    )
    assert ds["D_flight"].values == pytest.approx([0.04303, 0.01681], rel=2e-4)
    assert ds["flight_speed"].values == pytest.approx([16.4, 16.4], rel=1e-12)
    assert ds["robots_lost"].values == pytest.approx([0.0, 0.0], abs=1e-12)  # well-mixed keeps every robot
    tied = sweep(
        "pollination",
        {"v": [20.0]},
        [objectives.eta_poll()],
        model="wellmixed",
        ties=[FlightSpeedTie(16.4)],
        cache=tmp_path,
        client=client,
    )
    assert not bool(tied["feasible"].item())
    assert "exceeds the top flight speed" in str(tied["reason"].item())


def test_constraint_marks_points_infeasible_with_the_reason(client, tmp_path):
    ds = sweep(
        "pollination",
        {"v": [8.2, 9.0]},
        [objectives.ratio(6.2)],
        model="wellmixed",
        constraints=RobotConstraints(max_flight_speed=16.4),
        cache=tmp_path,
        client=client,
        options={"rtol": 1e-6},
    )
    assert ds["feasible"].values.tolist() == [True, False]
    assert math.isnan(float(ds["ratio_at_6.2"].sel(v=9.0)))
    assert "exceeds max_flight_speed" in str(ds["reason"].sel(v=9.0).item())
    assert ds.attrs["n_computed"] == 1 and ds.attrs["n_infeasible"] == 1


def test_bad_input_is_refused_before_any_run(client, tmp_path):
    with pytest.raises(ValueError, match="not an output time"):
        sweep("pollination", {"k": [1.0]}, [objectives.ratio(7.0)], model="wellmixed", cache=tmp_path, client=client)
    with pytest.raises(ValueError, match="not an argument of the built-in"):
        sweep("pollination", {"speed": [1.0]}, [objectives.ratio()], model="wellmixed", cache=tmp_path, client=client)
    with pytest.raises(ValueError, match="wellmixed.rtol must be < 1"):
        sweep(
            "pollination",
            {"k": [1.0]},
            [objectives.ratio()],
            model="wellmixed",
            options={"rtol": 5.0},
            cache=tmp_path,
            client=client,
        )
    assert ResultCache(tmp_path).keys() == []


def test_k_sweep_wellmixed_equals_direct_runs(client, tmp_path):
    ks = [1.0, 3.0, 7.0, 11.0, 15.0]
    ds = sweep(
        "pollination",
        {"k": ks},
        [objectives.ratio(6.2), objectives.eta_poll(6.2)],
        model="wellmixed",
        cache=tmp_path,
        client=client,
    )
    for k in ks:
        r = simulate(scenarios.pollination(k=k), model="wellmixed")
        m = r["mass"].isel(time=-1)
        poll = float(m.sel(species=["P1", "P2"]).sum())
        assert float(ds["ratio_at_6.2"].sel(k=k)) == pytest.approx(poll / float(m.sel(species="W")), rel=1e-12)
    # Without space the ratio keeps rising to k ~ 11 (the spatial model peaks at k = 3, Fig. 6).
    assert best(ds, "ratio@6.2")["k"] == 11.0


@pytest.mark.slow
def test_k_sweep_macro_has_the_shape_of_fig6(client, tmp_path):
    ks = [1.0, 3.0, 6.0, 15.0]
    ds = sweep("pollination", {"k": ks}, [objectives.ratio(6.2)], model="macro", cache=tmp_path, client=client)
    ratio = ds["ratio_at_6.2"].values
    peak = best(ds, "ratio@6.2")["k"]
    print(f"macro k sweep: peak of eta_poll/eta_waste at k = {peak}; ratio = {dict(zip(ks, ratio.round(3)))}")
    # Fig. 6: a single interior maximum near k = 3 and a ratio below 1 for the largest k.
    assert 2.0 <= peak <= 4.0
    assert ratio[0] < ratio.max() and ratio[-1] < 1.0
