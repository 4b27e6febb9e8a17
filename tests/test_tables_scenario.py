"""Tables in scenarios: TOML and NetCDF forms, validation before any work, and every model
running a tabulated field against the same field given as an expression.

Where the comparison is exact: a linear (or bilinear) function on a grid that covers every point
a model reads (moving SPH sets and co-moving FV grids reach beyond the domain, where a table is
clamped and a formula is not) is reproduced by linear interpolation up to float64 rounding, so
the deterministic models agree to 1e-12 and the micro model, with the same seed, draws the same
robots to the same decisions.
"""

from __future__ import annotations

import numpy as np
import pytest

from adrswarm import ScenarioError, load_scenario, simulate
from adrswarm.tables import Table, to_dataset
from box_scenarios import box_scenario

XS = np.linspace(-6.0, 7.0, 14)  # wider than anything a model reads in 1 s at these speeds
YS = np.linspace(-6.0, 7.0, 3)
TS = np.array([0.0, 0.5, 1.0])
U_TEXT, W_TEXT, K_TEXT = "0.2 + 0.1 * y", "-0.1 + 0.05 * x", "0.5 + 0.03 * x + 0.2 * t"


def _grid(f, a, b):
    A, B = np.meshgrid(a, b, indexing="ij")
    return f(A, B).tolist()


TABLES = {
    "u": {
        "axes": ["x", "y"],
        "x": XS.tolist(),
        "y": YS.tolist(),
        "values": _grid(lambda x, y: 0.2 + 0.1 * y, XS, YS),
        "units": "m/s",
    },
    "w": {
        "axes": ["x", "y"],
        "x": XS.tolist(),
        "y": YS.tolist(),
        "values": _grid(lambda x, y: -0.1 + 0.05 * x, XS, YS),
    },
    "kk": {
        "axes": ["x", "t"],
        "x": XS.tolist(),
        "t": TS.tolist(),
        "values": _grid(lambda x, t: 0.5 + 0.03 * x + 0.2 * t, XS, TS),
        "units": "1/s",
    },
    "kt": {
        "axes": ["t"],
        "t": TS.tolist(),
        "values": (0.5 + 0.2 * TS).tolist(),
        "interpolation": "linear",
        "outside": "error",
        "units": "s-1",
    },
}


def two_species(velocity, k, tables=None, D=0.01, **extra):
    return box_scenario(
        2,
        reactions=[("A -> B", k)],
        species=[{"name": "A", "motion": "m"}, {"name": "B"}],
        motions={"m": {"velocity": velocity, "D_act": D}},
        tables=tables or {},
        **extra,
    )


TABULATED = dict(velocity=["u", "w"], k="kk", tables=TABLES)
FORMULA = dict(velocity=[U_TEXT, W_TEXT], k=K_TEXT)


# --------------------------------------------------------------------------- scenario
def test_a_tabulated_scenario_round_trips_through_toml(tmp_path):
    s = two_species(**TABULATED)
    path = tmp_path / "s.toml"
    s.to_toml(path)
    back = load_scenario(path)
    assert back == s and back.hash == s.hash
    assert back.table_data["kk"] == s.table_data["kk"]
    assert s.rate_bounds == two_species(**FORMULA).rate_bounds  # the table's nodes are probed


def test_with_tables_builds_a_new_scenario_from_values():
    s = two_species(**TABULATED)
    kk = s.table_data["kk"]
    doubled = s.with_tables(kk=kk.with_values(2 * kk.values))
    assert doubled.table_data["kk"] == kk.with_values(2 * kk.values)
    assert doubled.rate_bounds[0] == pytest.approx(2 * s.rate_bounds[0])
    assert s.table_data["kk"] == kk  # the original is unchanged


def test_netcdf_tables_are_read_relative_to_the_scenario(tmp_path):
    u = Table(("x", "y"), (XS / 1000.0, YS / 1000.0), np.array(TABLES["u"]["values"]) * 3.6, units="km/h")
    w = Table(("x", "y"), (XS / 1000.0, YS / 1000.0), np.array(TABLES["w"]["values"]) * 3.6, units="km/h")
    to_dataset(
        {"u": u, "v": w}, {"x": "km", "y": "km"}, standard_names={"u": "eastward_wind", "v": "northward_wind"}
    ).to_netcdf(tmp_path / "wind.nc", engine="h5netcdf")
    nc = str(tmp_path / "wind.nc")
    s = two_species(
        ["u", "w"],
        K_TEXT,
        {"u": {"file": nc, "variable": "eastward_wind"}, "w": {"file": nc, "variable": "northward_wind"}},
    )
    path = tmp_path / "s.toml"
    path.write_text(s.to_toml().replace(nc, "wind.nc"))  # a relative file is read beside the scenario
    back = load_scenario(path)
    np.testing.assert_allclose(back.table_data["u"].coords[0], XS)
    np.testing.assert_allclose(back.table_data["u"].values, np.array(TABLES["u"]["values"]), rtol=1e-14)
    pts = np.random.default_rng(0).uniform(0, 1, (20, 2))
    np.testing.assert_allclose(
        back.motions["m"].field(pts, 0.3), two_species(**FORMULA).motions["m"].field(pts), atol=1e-14
    )


@pytest.mark.parametrize(
    "change, message",
    [
        ({"k": "nope"}, "reactions[0].k: 'nope': unknown name 'nope'"),
        (
            {"velocity": ["kk", "w"]},
            "motions.m.velocity[0] reads tables.kk, whose units '1/s' are 1/time; it needs length/time",
        ),
        ({"k": "u"}, "reactions[0].k reads tables.u, whose units 'm/s' are length/time; it needs 1/time"),
        (
            {"tables": {**TABLES, "kk": {**TABLES["kk"], "values": (-np.array(TABLES["kk"]["values"])).tolist()}}},
            "reactions[0].k = tables.kk must be >= 0, got -0.9",
        ),
        (
            {"tables": {**TABLES, "kt": {**TABLES["kt"], "t": [0.0, 0.5, 0.9]}}},
            'tables.kt: t = 0 .. 0.9 does not cover the run (0 .. 1) and outside = "error"',
        ),
        ({"tables": {**TABLES, "sin": TABLES["kt"]}}, "tables.sin: a table's name must be an identifier other than"),
        (
            {"tables": {**TABLES, "z3": {"axes": ["z"], "z": [0.0, 1.0], "values": [1.0, 2.0]}}},
            "tables.z3 has axis z, which a 2-D domain does not have",
        ),
        ({"tables": {**TABLES, "f": {"file": "/no/such/file.nc", "variable": "u"}}}, "does not exist"),
        ({"tables": {**TABLES, "kk": {**TABLES["kk"], "x": XS[::-1].tolist()}}}, "x must be strictly increasing"),
        ({"tables": {**TABLES, "kk": {**TABLES["kk"], "units": "1/fortnight"}}}, "unknown unit 'fortnight'"),
        ({"tables": {**TABLES, "kk": {**TABLES["kk"], "values": [[1.0]]}}}, "values must have shape [14, 3]"),
        ({"D": "kt"}, "motions.m.D_act reads tables.kt, whose units '1/s' are 1/time; it needs length^2/time"),
    ],
)
def test_bad_tables_are_refused_before_any_work(change, message):
    data = {**TABULATED, **change}
    with pytest.raises(ScenarioError) as info:
        two_species(**data)
    assert any(message in p for p in info.value.problems), info.value.problems
    assert all("\n" not in p for p in info.value.problems)


# --------------------------------------------------------------------------- every model
@pytest.mark.parametrize(
    "options",
    [{}, {"fv": {"advection": "flux"}}, {"method": "sph"}],
    ids=["fv-comoving", "fv-flux", "sph"],
)
def test_macro_runs_a_table_as_its_formula(options):
    a = simulate(two_species(**TABULATED), model="macro", **options)
    b = simulate(two_species(**FORMULA), model="macro", **options)
    np.testing.assert_allclose(a["concentration"].values, b["concentration"].values, rtol=0, atol=1e-12)


def test_micro_runs_a_table_as_its_formula():
    a = simulate(two_species(**TABULATED), model="micro", seed=3)
    b = simulate(two_species(**FORMULA), model="micro", seed=3)
    np.testing.assert_array_equal(a["concentration"].values, b["concentration"].values)
    assert float(b["concentration"].isel(time=-1, species=1).sum()) > 0  # reactions happened


def test_wellmixed_runs_a_time_table_and_refuses_a_space_table():
    a = simulate(two_species([0.0, 0.0], "kt", TABLES), model="wellmixed")
    b = simulate(two_species([0.0, 0.0], "0.5 + 0.2 * t"), model="wellmixed")
    np.testing.assert_allclose(a["concentration"].values, b["concentration"].values, rtol=1e-10)
    with pytest.raises(ScenarioError, match="depends on position"):
        simulate(two_species(**TABULATED), model="wellmixed")


def test_a_piecewise_constant_schedule_in_micro_and_macro():
    """k(t) steps from 0 to 2 at t = 0.5 (a "constant" table): the run equals the same step
    written as an expression, and the exact law for stationary robots, exp(-2 (t - 0.5)) after
    the step, holds to one step's rate mis-timed at the jump (k dt = 0.02) in the macro model
    and to 5 binomial standard errors of the remaining fraction (4000 robots) in the micro."""
    step = {"ks": {"axes": ["t"], "t": [0.0, 0.5], "values": [0.0, 2.0], "interpolation": "constant"}}
    s = two_species([0.0, 0.0], "ks", step, D=0.0, population={"n_robots": 4000})
    formula = two_species([0.0, 0.0], "2 * (t >= 0.5)", D=0.0, population={"n_robots": 4000})
    exact = np.exp(-2.0 * np.clip(s.output_times() - 0.5, 0.0, None))
    for model in ("macro", "micro"):
        r = simulate(s, model=model, seed=5)
        np.testing.assert_array_equal(
            r["concentration"].values, simulate(formula, model=model, seed=5)["concentration"].values
        )
        mass = r["concentration"].sum(dim=[d for d in r["concentration"].dims if d not in ("time", "species")])
        frac = (mass.isel(species=0) / mass.isel(species=0, time=0)).values
        tol = 2.0 * 0.01 if model == "macro" else 5 * np.sqrt(exact * (1 - exact) / 4000) + 1e-12
        assert np.all(np.abs(frac - exact) <= tol), (model, frac, exact)


# --------------------------------------------------------------------------- policy
def test_the_policy_carries_tables_as_data_and_applies_them(tmp_path):
    from adrswarm.policy import apply_policy, from_scenario, load_policy, save_policy

    s = two_species(**TABULATED)
    policy = from_scenario(s)
    assert set(policy.tables) == {"u", "w", "kk"}  # kt is declared but read by no field
    assert policy.tables["kk"]["values"] == s.table_data["kk"].values.tolist()
    assert policy.tasks[0].velocity == ("u", "w") and policy.switches[0].k_expression == "kk"
    back = load_policy(save_policy(policy, tmp_path / "p.json"))
    assert back == policy
    flown = apply_policy(
        s.replace(tables={}, motions={"m": {"velocity": [0.0, 0.0]}}, reactions=[{"equation": "A -> B", "k": 1.0}]),
        back,
    )
    assert flown.table_data["kk"] == s.table_data["kk"]
    pts = np.random.default_rng(1).uniform(0, 1, (10, 2))
    np.testing.assert_array_equal(flown.motions["m"].field(pts, 0.2), s.motions["m"].field(pts, 0.2))


def test_sph_refuses_a_velocity_with_jumps_in_space():
    step = {"vs": {"axes": ["x"], "x": [0.0, 0.5], "values": [0.1, 0.3], "interpolation": "constant"}}
    with pytest.raises(ScenarioError, match=r"tables.vs, piecewise constant in x: SPH moves mass with div v"):
        simulate(two_species(["vs", 0.0], 0.0, step), model="macro", method="sph")


def test_the_design_page_slides_the_numbers_and_keeps_the_tables():
    from adrswarm.app.controls import build, controls_for

    s = two_species(**TABULATED)
    controls = controls_for(s)
    assert [c.name for c in controls] == ["motions.m.D_act", "population.n_robots", "time.t_end"]
    moved = build(s, controls, {"motions.m.D_act": 0.02})
    assert moved.motions["m"].D_act == 0.02 and moved.table_data == s.table_data


def test_the_wind_example_file_is_what_its_script_writes(tmp_path):
    """examples/make_wind.py reproduces examples/wind.nc, and the scenario reads it in feet."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    subprocess.run(
        [sys.executable, str(root / "examples" / "make_wind.py"), "--out", str(tmp_path / "wind.nc")],
        check=True,
        capture_output=True,
    )
    from adrswarm.tables import read_netcdf

    for variable in ("eastward_wind", "northward_wind"):
        made, committed = (
            read_netcdf(tmp_path / "wind.nc", variable),
            read_netcdf(root / "examples" / "wind.nc", variable),
        )
        assert made[0] == committed[0] and made[1:] == committed[1:]
    s = load_scenario(root / "examples" / "pollination-windfield.toml")
    u = s.table_data["wind_v"]
    np.testing.assert_allclose(u.coordinate("x")[-1], 16.0 / 0.3048)  # 16 m in ft
    # the gust's full 0.25 m/s times the across-orchard profile at the nodes next to x = 7.5 m
    assert u.units == "ft/s" and u.maximum() == pytest.approx(0.25 * (1 - 0.5 * (0.5 / 7.5) ** 2) / 0.3048, rel=1e-6)
