"""Decision variables (names, dotted paths, ties), objectives and the run cache."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from adrswarm import scenarios, simulate
from adrswarm.design import FlightSpeedTie, InfeasibleDesign, ResultCache, ScenarioTemplate, Variable, parse_objective
from adrswarm.design.cache import cache_key, run_request, source_fingerprint
from adrswarm.design.objectives import robots_lost
from adrswarm.design.variables import parse_path, set_path
from adrswarm.scenarios.pollination import constrained_D


def test_parse_and_set_paths():
    assert parse_path("reactions[*].k") == ["reactions", "*", "k"]
    assert parse_path("motions.flight.velocity[0]") == ["motions", "flight", "velocity", 0]
    data = {"reactions": [{"k": 1}, {"k": 2}], "motions": {"a": {"D_act": 0}, "b": {"D_act": 0}}}
    assert set_path(data, "reactions[*].k", 5) == 2
    assert set_path(data, "motions.*.D_act", 0.5) == 2
    assert data["reactions"] == [{"k": 5}, {"k": 5}] and data["motions"]["b"]["D_act"] == 0.5
    with pytest.raises(KeyError, match=r"reactions\[3\] does not exist \(2 entries\)"):
        set_path(data, "reactions[3].k", 1)
    with pytest.raises(KeyError, match="motions.c does not exist"):
        set_path(data, "motions.c.D_act", 1)
    with pytest.raises(ValueError, match="cannot parse the path"):
        parse_path("reactions[x].k")


def test_template_from_builtin_and_from_a_scenario_file(tmp_path):
    builtin = ScenarioTemplate(builtin="pollination", arguments={"t_end": 6.2})
    sc = builtin.build({"v": 5.0, "k": 3.0})
    assert sc.motions["flight"].velocity == (5.0, 0.0) and sc.time.t_end == 6.2
    assert {r.k for r in sc.reactions} == {3.0}
    path = tmp_path / "p.toml"
    scenarios.pollination().to_toml(path)
    from_file = ScenarioTemplate.from_arg(str(path))
    sc2 = from_file.build({"reactions[*].k": 3.0, "motions.flight.D_act": 0.02})
    assert {r.k for r in sc2.reactions} == {3.0} and sc2.motions["flight"].D == 0.02
    assert from_file.check_names(["k"])[0].startswith("'k': simple names address arguments")
    with pytest.raises(InfeasibleDesign, match="must be >= 0"):
        from_file.build({"reactions[0].k": -1.0})


def test_flight_speed_tie_is_model_md_5_3():
    tie = FlightSpeedTie(16.4)
    for v in (1.0, 8.2, 12.5):
        sc = tie.apply(scenarios.pollination(v=v))
        D = sc.motions["flight"].D
        sigma = math.sqrt(2 * D * 0.002)
        assert v + 2 * sigma / 0.002 == pytest.approx(16.4, rel=1e-12)
        assert D == pytest.approx(constrained_D(v, 0.002), rel=1e-12)
    with pytest.raises(InfeasibleDesign, match="below the inherent noise"):
        tie.apply(scenarios.pollination(v=16.0, D=0.01, D_inh=0.005))


def test_variable_unit_maps():
    v = Variable("k", 1.0, 100.0, log=True)
    assert v.to_unit(10.0) == pytest.approx(0.5)
    assert v.from_unit(0.5) == pytest.approx(10.0)
    assert v.from_unit(1.7) == 100.0  # clipped into the bounds
    with pytest.raises(ValueError, match="log=True needs lower > 0"):
        Variable("k", 0.0, 1.0, log=True)


def test_objectives_from_text_and_their_values():
    r = simulate(scenarios.pollination(k=3.0), model="wellmixed")
    m = r["mass"].sel(time=6.2, method="nearest")
    flowers = float(m.sel(species=["U1", "U2", "P1", "P2"]).sum())
    poll, waste = float(m.sel(species=["P1", "P2"]).sum()), float(m.sel(species="W"))
    assert parse_objective("eta_poll@6.2")(r) == pytest.approx(poll / flowers, rel=1e-12)
    assert parse_objective("eta_waste@6.2")(r) == pytest.approx(waste / flowers, rel=1e-12)
    assert parse_objective("ratio@6.2")(r) == pytest.approx(poll / waste, rel=1e-12)
    deadline = parse_objective("pollinated@3")
    assert deadline.time == 3.0 and deadline.sense == "max"
    assert deadline(r) < parse_objective("pollinated@6.2")(r)
    assert parse_objective("eta_waste").sense == "min" and parse_objective("max:eta_waste").sense == "max"
    assert parse_objective("numpy:mean").name == "mean"
    with pytest.raises(ValueError, match="unknown objective"):
        parse_objective("speed")
    with pytest.raises(ValueError, match="cannot import"):
        parse_objective("no_such_module:f")
    assert parse_objective("ratio@7").check(scenarios.pollination())[0].startswith("objective ratio@7 reads t = 7")


def test_mass_objectives_read_any_species_of_any_scenario():
    r = simulate(scenarios.pollination(k=3.0), model="wellmixed")
    m = r["mass"].sel(time=6.2, method="nearest")
    both = parse_objective("mass[P1 + P2]@6.2")
    assert both.name == "mass[P1+P2]@6.2" and both.sense == "max" and both.species == ("P1", "P2")
    assert both(r) == pytest.approx(float(m.sel(species=["P1", "P2"]).sum()), rel=1e-12)
    assert parse_objective("min:mass[W]").sense == "min"
    assert parse_objective("mass[W]")(r) == pytest.approx(float(r["mass"].sel(species="W")[-1]), rel=1e-12)
    assert parse_objective("mass[W]@6.2").check(scenarios.pollination()) == []
    problems = parse_objective("mass[D]@7").check(scenarios.pollination())
    assert problems[0].startswith("objective mass[D]@7 reads species 'D', which the scenario does not have")
    assert "reads t = 7" in problems[1]
    with pytest.raises(ValueError, match="inside mass"):
        parse_objective("mass[]")


def test_robots_lost_counts_robot_mass_that_left_the_grid():
    r = simulate(scenarios.pollination(), model="wellmixed")
    assert robots_lost(6.2)(r) == pytest.approx(0.0, abs=1e-12)
    # Take away a quarter of the robot concentration at the last time: a quarter is lost.
    conc = r["concentration"].copy(deep=True)
    robots = ["B0", "B1", "B2", "B3"]
    conc.loc[dict(time=conc["time"][-1], species=robots)] *= 0.75
    assert robots_lost()(r.assign(concentration=conc)) == pytest.approx(0.25, rel=1e-9)


def test_cache_round_trip_and_key(tmp_path):
    sc = scenarios.pollination()
    r = simulate(sc, model="wellmixed")
    cache = ResultCache(tmp_path)
    key = cache_key(sc.hash, "wellmixed", {"rtol": 1e-8}, None)
    assert key != cache_key(sc.hash, "wellmixed", {"rtol": 1e-8}, 1)
    assert key != cache_key(sc.hash, "macro", {"rtol": 1e-8}, None)
    assert key == cache_key(sc.hash, "wellmixed", {"rtol": 1e-8}, None)
    request = run_request(sc.hash, "wellmixed", {"rtol": 1e-8}, None)
    assert cache.get(key, request) is None and key not in cache
    cache.put(key, r, request)
    back = cache.get(key, request)
    np.testing.assert_array_equal(back["concentration"].values, r["concentration"].values)
    assert back.attrs["scenario_hash"] == sc.hash and cache.keys() == [key]
    assert not list(tmp_path.glob("**/*.tmp"))


def test_an_edit_to_the_sources_changes_every_cache_key(tmp_path, monkeypatch):
    import shutil

    import adrswarm
    from adrswarm.design import cache as cache_module

    copy = tmp_path / "pkg"
    shutil.copytree(Path(adrswarm.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = source_fingerprint(copy)
    assert before == source_fingerprint(Path(adrswarm.__file__).parent)  # names and contents only
    model = copy / "wellmixed.py"
    model.write_text(model.read_text() + "\n# an edit\n")
    assert source_fingerprint.__wrapped__(copy) != before
    (copy / "wellmixed.py").rename(copy / "well_mixed.py")  # a rename is an edit too
    renamed = source_fingerprint.__wrapped__(copy)
    assert renamed not in (before, source_fingerprint.__wrapped__(copy / "macro"))

    sc = scenarios.pollination()
    key = cache_key(sc.hash, "wellmixed", None, None)
    monkeypatch.setattr(cache_module, "source_fingerprint", lambda: renamed)
    assert cache_key(sc.hash, "wellmixed", None, None) != key
