"""One contract for every model and macro method: what ``simulate`` checks and what it returns.

Parametrised over every implementation (micro with both encounter rules, SPH as the paper and
with a chosen integrator, finite volumes co-moving and with fluxes, well-mixed), so that a new
model or method is held to the same rules: the Result schema and its CF metadata, conservation
laws, thread-count independence, and a clear error before any work for every broken option.
"""

from __future__ import annotations

import typing

import numpy as np
import pytest
from pydantic import BaseModel

import adrswarm
from adrswarm import ScenarioError, simulate
from adrswarm._jit import get_threads, set_threads
from adrswarm.options import FiniteVolumeOptions, MacroOptions, MicroOptions, ModelOptions, WellMixedOptions
from adrswarm.simulate import MODELS, model_module
from cf_conventions import cf_problems

#: name -> (model, options)
IMPLEMENTATIONS = {
    "micro-shortcut": ("micro", {"encounter": "shortcut"}),
    "micro-policy": ("micro", {"encounter": "policy"}),
    "sph-paper": ("macro", {"method": "paper"}),
    "sph-rk2": ("macro", {"method": "sph", "integrator": "rk2", "dt": 0.004}),
    "fv-comoving": ("macro", {"method": "fv", "fv": {"advection": "comoving"}}),
    "fv-flux": ("macro", {"method": "fv", "fv": {"advection": "flux", "refine": 2}}),
    "wellmixed": ("wellmixed", {}),
}


@pytest.fixture(scope="module")
def scenario():
    """Par 1 for 0.6 s: the swarm reaches the first row, so every reaction kind happens."""
    return adrswarm.scenarios.pollination(params="par1", n_robots=3000).replace(
        time={"dt": 0.002, "t_end": 0.6, "output_every": 0.2}
    )


@pytest.fixture(scope="module")
def results(scenario):
    return {name: simulate(scenario, model=model, seed=7, **opts) for name, (model, opts) in IMPLEMENTATIONS.items()}


def test_every_model_is_registered_with_check_and_run():
    assert tuple(MODELS) == ("micro", "macro", "wellmixed") == tuple(ModelOptions.model_fields)
    for model in MODELS:
        module = model_module(model)
        assert callable(module.check) and callable(module.run)


@pytest.mark.parametrize("name", IMPLEMENTATIONS)
def test_result_schema(name, scenario, results):
    ds = results[name]
    model = IMPLEMENTATIONS[name][0]
    n_t = len(scenario.output_times())
    assert ds["concentration"].dims == ("time", "species", "y", "x")
    assert ds["concentration"].shape == (n_t, len(scenario.species_names), 18, 50)
    assert ds["mass"].dims == ("time", "species")
    assert list(ds["species"].values) == list(scenario.species_names)
    np.testing.assert_allclose(ds["time"].values, scenario.output_times())
    assert ds.attrs["model"] == model
    # the Result records the scenario it ran: this one with the run's options applied
    assert ds.attrs["scenario_hash"] == scenario.with_options(model, **IMPLEMENTATIONS[name][1]).hash
    for key in ("options", "seed", "adrswarm_version", "scenario_toml", "element_mass", "cell_volume"):
        assert key in ds.attrs, key
    assert np.all(np.isfinite(ds["concentration"].values)) and np.all(np.isfinite(ds["mass"].values))
    if model == "micro":
        assert ds["count"].dims == ("time", "species")


@pytest.mark.parametrize("name", IMPLEMENTATIONS)
def test_cf_metadata(name, results, tmp_path):
    ds = results[name]
    assert cf_problems(ds) == []
    path = adrswarm.save_result(ds, tmp_path / f"{name}.nc")
    assert cf_problems(adrswarm.load_result(path)) == []


@pytest.mark.parametrize("name", IMPLEMENTATIONS)
def test_conservation(name, results):
    """Robots only change task and flowers only change state: B0+..+B3 (inside plus what left
    through an open side), U1+P1 and U2+P2 keep their mass. Micro counts are integers, so exact."""
    ds = results[name]
    mass = ds["mass"]
    # The FV grids are sized so that almost nothing spreads off them; they record what did.
    lost = float(ds.attrs.get("fv_mass_lost_off_grid", 0.0))
    robots = (mass + ds["left"]).sel(species=["B0", "B1", "B2", "B3"]).sum("species").values
    assert abs(robots[-1] + lost - robots[0]) <= 1e-12 * robots[0]
    assert np.all(np.diff(robots) <= 1e-12 * robots[0]) and lost <= 1e-6 * robots[0]
    for group in (["U1", "P1"], ["U2", "P2"]):
        total = mass.sel(species=group).sum("species").values
        np.testing.assert_allclose(total, total[0], rtol=1e-12, err_msg=str(group))
    # and the swarm did react: pollen was picked up
    assert float(mass.sel(species="B1").isel(time=-1)) > 0


@pytest.mark.parametrize("name", [n for n, (m, _) in IMPLEMENTATIONS.items() if m != "wellmixed"])
def test_identical_on_one_and_two_threads(name, scenario):
    model, opts = IMPLEMENTATIONS[name]
    before = get_threads()
    runs = []
    try:
        for threads in (1, 2):
            set_threads(min(threads, before) if before < 2 else threads)
            extra = {"threads": threads} if model == "micro" else {}
            # micro goes parallel from 20 000 robots; fewer run serially on any thread count
            sc = scenario.replace(population={"n_robots": 30_000}) if model == "micro" else scenario
            runs.append(simulate(sc, model=model, seed=11, **opts, **extra))
    finally:
        set_threads(before)
    for var in ("concentration", "mass"):
        np.testing.assert_array_equal(runs[0][var].values, runs[1][var].values)


def _bad_values(field) -> list[object]:
    """Values that break one option: a wrong type, a word outside its choices, a number outside
    its bounds (read from the schema, as scikit-learn's common tests read parameter constraints)."""
    annotation = field.annotation
    args = typing.get_args(annotation)
    literals = [a for a in ([annotation] + list(args)) if typing.get_origin(a) is typing.Literal]
    if literals:
        return ["not-a-choice", 3]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [{"no_such_key": 1}]
    if typing.get_origin(annotation) is dict:
        return ["not-a-table"]
    out: list[object] = ["abc"]
    for meta in field.metadata:
        for attr in ("gt", "ge", "lt", "le"):
            bound = getattr(meta, attr, None)
            if bound is not None:
                out.append(bound - 1 if attr in ("gt", "ge") else bound * 2 + 1)
    return out


def _option_cases():
    schemas = {"micro": MicroOptions, "macro": MacroOptions, "wellmixed": WellMixedOptions}
    for model, schema in schemas.items():
        for name, field in schema.model_fields.items():
            for bad in _bad_values(field):
                yield model, {name: bad}, name
    for name, field in FiniteVolumeOptions.model_fields.items():
        for bad in _bad_values(field):
            yield "macro", {"fv": {name: bad}}, name


OPTION_CASES = list(_option_cases())


def test_every_option_of_every_model_is_broken_at_least_once():
    names = {field for _, _, field in OPTION_CASES}
    for schema in (MicroOptions, MacroOptions, WellMixedOptions, FiniteVolumeOptions):
        assert set(schema.model_fields) <= names


@pytest.mark.parametrize(("model", "options", "field"), OPTION_CASES, ids=lambda v: repr(v)[:40])
def test_a_broken_option_is_refused_before_work(model, options, field, scenario, monkeypatch):
    module = model_module(model)

    def no_work(*args, **kwargs):
        raise AssertionError("the model ran although an option was invalid")

    monkeypatch.setattr(module, "run", no_work)
    with pytest.raises(ScenarioError) as info:
        simulate(scenario, model=model, seed=1, **options)
    assert field in str(info.value)


@pytest.mark.parametrize(
    ("model", "options", "expected"),
    [
        ("macro", {"fv": {"advection": "flux", "courant": 2}}, "courant must be <= 1 for the flux scheme"),
        ("macro", {"method": "paper", "integrator": "rk4"}, "integrator must be 'euler' with method='paper'"),
        ("macro", {"method": "sph", "dt": 0.5}, "exceeds the stable step"),
        ("micro", {"encounter": "policy", "r_e": 1e-4}, "not realizable"),
    ],
)
def test_options_that_are_valid_alone_but_not_together_are_refused(model, options, expected, scenario):
    """Rules between options and the scenario come from each model's ``check`` (or, for the
    stable step, from the run's own first check), always as a ScenarioError."""
    with pytest.raises(ScenarioError, match=expected):
        simulate(scenario, model=model, seed=1, **options)
    if model == "macro" and options.get("method") != "sph":
        assert adrswarm.simulate.__module__  # the check alone finds it too:
        from adrswarm.simulate import check

        assert any(expected in p for p in check(scenario, model, **options))
