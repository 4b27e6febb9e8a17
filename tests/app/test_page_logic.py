"""The design page's logic without a browser: sliders generated from the scenario, objective
values equal to simulate + the objective functions, violations as the policy module states them,
bad files refused with the CLI's message, downloads that read back, the verification equal to
design.ensemble, the latest-only worker, and the ``adrswarm app`` command's refusals."""

from __future__ import annotations

import sys
import threading

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

import adrswarm
from adrswarm.app.controls import build, controls_for
from adrswarm.app.downloads import policy_bytes, scenario_bytes
from adrswarm.app.jobs import LatestJob
from adrswarm.app.preview import Preview, PreviewSettings
from adrswarm.app.sources import load_upload
from adrswarm.app.update import compute_update
from adrswarm.app.verification import verify
from adrswarm.app.violations import violations
from adrswarm.cli import main
from adrswarm.cli.errors import describe
from adrswarm.design import objectives as obj
from adrswarm.design.variables import InfeasibleDesign
from adrswarm.policy import PolicyError, from_scenario, load_policy

V = "motions.flight.velocity[0]"
D = "motions.flight.D_act"


@pytest.fixture(scope="module")
def short():
    """The pollination orchard flown for 1 s (the first row of plants)."""
    return adrswarm.scenarios.pollination(t_end=1.0)


def test_sliders_are_the_scenarios_decision_variables(short):
    controls = {c.name: c for c in controls_for(short)}
    rates = [c for c in controls.values() if c.variable.targets[0].startswith("reactions")]
    assert len(rates) == 1  # the 16 visits share one k: one slider moves all of them
    assert rates[0].variable.targets == tuple(f"reactions[{i}].k" for i in range(16))
    assert rates[0].variable.log and rates[0].value == 10.0
    assert set(controls) == {rates[0].name, V, D, "population.n_robots", "time.t_end"}
    assert controls[V].value == 8.2 and controls[D].value == 0.01681
    assert controls["population.n_robots"].integer
    for c in controls.values():
        assert c.variable.lower <= c.value <= c.variable.upper
    # reachable limits: a flight speed above 16.4 ft/s, a decision probability above 1
    assert controls[V].variable.upper > 16.4 - 8.2 and controls["population.n_robots"].variable.lower <= 500


def test_sliders_of_a_file_follow_its_reactions_and_motions(make_box):
    sc = make_box(
        species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}],
        reactions=[("A -> B", 2.0), ("B -> A", 0.5)],
        motions={"m": {"velocity": ["0.1*x", 0.3], "D_act": 0.01}},
    )
    names = [c.name for c in controls_for(sc)]
    # distinct rate constants: one slider each; an expression is not a number to slide
    assert names == [
        "reactions[0].k",
        "reactions[1].k",
        "motions.m.velocity[1]",
        "motions.m.D_act",
        "population.n_robots",
        "time.t_end",
    ]


def _result(scenario, last: dict) -> xr.Dataset:
    """A Result of ``scenario`` on a 2 x 3 grid at t = 0, 1, 2, zero but for the species of
    ``last`` {name: value in one cell} at the last time."""
    names = list(scenario.species_names)
    conc = np.zeros((3, len(names), 2, 3))
    for name, value in last.items():
        conc[-1, names.index(name), 1, 2] = value
    return xr.Dataset(
        {"concentration": (("time", "species", "y", "x"), conc)},
        coords={"time": [0.0, 1.0, 2.0], "species": names, "y": [0.5, 1.5], "x": [0.5, 1.5, 2.5]},
    )


def test_the_page_opens_on_the_field_and_time_that_show_the_design(make_box):
    from adrswarm.app.figure import ROBOTS, opening_view

    sc = adrswarm.scenarios.pollination(t_end=1.0)
    # pollinated flowers (a flower a reaction turns into) at the last time, the cultivar with more:
    # a short flight pollinates cultivar 2 first, and an empty P1 would show nothing
    assert opening_view(sc, _result(sc, {"P2": 0.05, "W": 0.07, "B0": 1.0})) == ("P2", None)
    assert opening_view(sc, _result(sc, {"P1": 0.2, "P2": 0.05, "W": 0.07})) == ("P1", None)
    # no flower pollinated yet: the unproductive visits (created beside the flower)
    assert opening_view(sc, _result(sc, {"W": 0.07, "B0": 1.0})) == ("W", None)
    # nothing made yet, or nothing a reaction makes: the robots mid-flight
    assert opening_view(sc, _result(sc, {"B0": 1.0})) == (ROBOTS, 0.5)
    tasks = make_box(
        species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}],
        reactions=[("A -> B", 2.0)],
        motions={"m": {"velocity": [0.1, 0.0]}},
    )
    assert opening_view(tasks, _result(tasks, {"A": 1.0, "B": 1.0})) == (ROBOTS, tasks.time.t_end / 2)


def test_the_opening_update_picks_the_view_from_the_preview(short):
    # choice None: the page's first request; by 1 s the robots have visited the first row only
    # (waste, no pollination yet), so the unproductive visits at the end, not the empty P1
    update = compute_update(short, controls_for(short), {}, Preview(), time=None, choice=None)
    assert update.ok and (update.choice, update.time) == ("W", 1.0)
    moved = compute_update(short, controls_for(short), {V: 7.0}, Preview(), time=update.time, choice=update.choice)
    assert moved.choice == "W" and moved.png != update.png  # a slider move changes the picture


def test_building_applies_the_values_and_leaves_the_rest(short):
    controls = controls_for(short)
    k = controls[0].name
    assert build(short, controls, {}).hash == short.hash  # no move: the scenario itself
    moved = build(short, controls, {k: 3.0, V: 6.0, "population.n_robots": 2000.4})
    assert [r.k for r in moved.reactions] == [3.0] * 16
    assert moved.motions["flight"].velocity == (6.0, 0.0) and moved.population.n_robots == 2000
    assert moved.initial == short.initial and moved.options == short.options
    with pytest.raises(InfeasibleDesign, match="t_end"):
        build(short, controls, {"time.t_end": -1.0})


def test_preview_settings_thin_the_outputs_and_coarsen_the_grid():
    sc = adrswarm.scenarios.pollination()  # 63 outputs, refine 8
    run = PreviewSettings(refine=2, max_outputs=32).apply(sc)
    times = run.output_times()
    assert len(times) <= 32 and times[-1] == sc.output_times()[-1] and times[0] == 0.0
    assert set(np.round(times, 9)) <= set(np.round(sc.output_times(), 9))
    assert run.options.macro.fv.refine == 2 and run.options.macro.fv.threshold == sc.options.macro.fv.threshold


def test_objectives_on_the_page_are_simulate_plus_the_objective_functions(short):
    controls = controls_for(short)
    preview = Preview()
    values = {V: 7.0}
    update = compute_update(short, controls, values, preview, time=0.5)
    assert update.ok and update.time == 0.5 and not update.cached and update.png.startswith(b"\x89PNG")
    design = build(short, controls, values)
    result = adrswarm.simulate(preview.settings.apply(design), model="macro")
    for make in (obj.eta_poll, obj.eta_waste, obj.ratio):
        name = make().name
        assert update.at_time[name] == make(0.5)(result)
        assert update.at_end[name] == make(None)(result)
    assert update.at_end["eta_waste"] > 0  # by 1 s the robots visit the first row only: waste, no pollination yet
    again = compute_update(short, controls, values, preview, time=1.0)
    assert again.cached and again.preview_seconds == 0.0 and again.at_end == update.at_end


def test_violations_too_fast_and_decision_probability_above_one(short):
    assert violations(short) == []
    fast = compute_update(short, controls_for(short), {V: 12.0}, Preview(), time=None)
    # one line for the four tasks B0..B3 that share it word for word; the run is still previewed
    assert len(fast.violations) == 1 and fast.violations[0].startswith("task B0 and 3 more (B1, B2, B3): ")
    assert all("20.2 ft/s exceeds max_flight_speed = 16.4" in v for v in fast.violations)
    assert fast.at_end  # a violation does not stop the preview
    few = adrswarm.scenarios.pollination(n_robots=500, t_end=1.0)  # m x20: c_d dt = 1.14
    lines = violations(few)
    (line,) = [v for v in lines if "decision probability c_d dt = k m dt / V_e = 1.136" in v]  # 16 reactions
    assert "and 15 more (reactions 1-15)" in line
    assert any("partners" in v and "within r_e" in v for v in lines)  # crowded canopies too


def test_a_bad_file_is_refused_with_the_cli_message(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    good = adrswarm.scenarios.pollination(t_end=1.0).to_toml()
    assert "dt = 0.002" in good and "t_end = 1.0" in good
    cases = {
        "bad.toml": good.replace("dt = 0.002", "dt = 0").replace("t_end = 1.0", "t_end = -1.0").encode(),
        "broken.toml": b"name = [",
        "latin1.toml": 'name = "caf\xe9"\n'.encode("latin-1"),
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        cli = CliRunner().invoke(main, ["run", name, "-o", "out.nc"])
        with pytest.raises((ValueError, UnicodeError)) as refused:
            load_upload(name, data)
        assert cli.exit_code == 1 and cli.stderr.strip() == f"error: {describe(refused.value)}", name
    assert "dt" in describe(refused.value) or "UTF-8" in describe(refused.value)


def test_downloads_read_back(tmp_path, short):
    path = tmp_path / "policy.json"
    path.write_bytes(policy_bytes(short))
    assert load_policy(path) == from_scenario(short)
    (tmp_path / "s.toml").write_bytes(scenario_bytes(short))
    assert adrswarm.load_scenario(tmp_path / "s.toml").hash == short.hash
    with pytest.raises(PolicyError, match="exceeds max_flight_speed"):
        policy_bytes(short.replace(motions={"flight": {"velocity": [12.0, 0.0], "D_act": 0.01681}}))


def test_verification_is_design_ensemble_beside_the_macro_prediction():
    from adrswarm.app.verification import flown_scenario
    from adrswarm.design.ensemble import ensemble

    sc = adrswarm.scenarios.pollination(n_robots=200, flowers_per_plant=200, k=1.0, t_end=1.0)
    seen = []
    result = verify(sc, n=3, seed=7, on_member=lambda done, n: seen.append((done, n)))
    assert seen == [(1, 3), (2, 3), (3, 3)]
    objectives = [obj.eta_poll(), obj.eta_waste(), obj.ratio()]
    ens = ensemble(flown_scenario(sc), objectives, n=3, seed=7, model="micro", workers=1)
    macro = adrswarm.simulate(sc, model="macro")
    for row, o in zip(result.rows, objectives):
        assert row.name == o.name
        assert np.array_equal(result.values[o.name], ens[o.name].values, equal_nan=True)
        assert (row.mean, row.low, row.high) == tuple(float(ens[f"{o.name}_{s}"]) for s in ("mean", "low", "high"))
        assert row.prediction == o(macro)
    with pytest.raises(PolicyError, match="c_d dt"):
        verify(sc.replace(reactions=[{"equation": r.equation, "k": 50.0} for r in sc.reactions]), n=2)


def test_latest_job_runs_the_newest_and_drops_stale_results():
    job = LatestJob("test")
    gate, ran, delivered = threading.Event(), [], []
    finished = threading.Event()
    job.submit(lambda: (gate.wait(10), ran.append(1))[1], lambda v, e: delivered.append(1))
    while not job.busy or job._pending is not None:  # the first job has started
        pass
    job.submit(lambda: ran.append(2), lambda v, e: delivered.append(2))
    job.submit(lambda: ran.append(3) or 3, lambda v, e: (delivered.append((v, e)), finished.set()))
    gate.set()
    assert finished.wait(10)
    job.close(10)
    assert ran == [1, 3]  # 2 was replaced before it started
    assert delivered == [(3, None)]  # 1 finished after newer submissions: stale, not delivered
    errors = []
    other = LatestJob("errors")
    done = threading.Event()
    other.submit(lambda: 1 / 0, lambda v, e: (errors.append(e), done.set()))
    assert done.wait(10) and isinstance(errors[0], ZeroDivisionError)
    other.close(10)


def test_app_command_without_panel_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "panel", None)  # import panel raises ImportError
    res = CliRunner().invoke(main, ["app"])
    assert res.exit_code == 1
    assert res.stderr.strip() == "error: the design page needs Panel; install it with: pip install 'adrswarm[app]'"


def test_app_command_refuses_a_bad_scenario_before_serving(tmp_path):
    res = CliRunner().invoke(main, ["app", str(tmp_path / "missing.toml")])
    assert res.exit_code == 1 and res.stderr.startswith("error: ") and "file not found" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = CliRunner().invoke(main, ["app", "pollination", "-p", "k=-1"])
    assert res.exit_code == 1 and "k" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_the_page_object_shows_violations_and_survives_a_bad_upload(short):
    """The Panel page without a server: its workers apply updates at once."""
    import time

    from adrswarm.app.page import DesignPage

    page = DesignPage(short, "pollination", describe=describe)

    def settled(condition):
        deadline = time.monotonic() + 600
        while not condition():
            assert time.monotonic() < deadline, "the page did not update"
            time.sleep(0.01)

    try:
        settled(lambda: page.last is not None)
        assert page.last.ok and "adr-feasible" in page.violation_box.object
        assert "ratio" in page.objectives.object and page.figure.object == page.last.png
        page.upload.filename = "broken.toml"
        page.upload.value = b"name = ["
        assert page.message.object.count("error: broken.toml: 1 problem in scenario: not valid TOML") == 1
        assert page.scenario is short  # the session keeps its scenario
        first = page.last
        page.sliders[V].value = 12.0
        page.request_update()
        settled(lambda: page.last is not first)
        assert len(page.last.violations) == 1 and page.violation_box.object.count('class="adr-violation"') == 1
        assert page.policy_download.disabled and page.verify_button.disabled
    finally:
        page.close()
