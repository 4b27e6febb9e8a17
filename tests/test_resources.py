"""The resource estimate: what a run needs, refused above the machine, allowed on request."""

from __future__ import annotations

import tracemalloc

import pytest

import adrswarm
from adrswarm import resources, simulate
from adrswarm.resources import MAX_STEPS, ResourceError, estimate, problems
from adrswarm.scenario import ScenarioError
from adrswarm.simulate import check, model_module

GiB = 1024**3


@pytest.fixture(scope="module")
def small():
    return adrswarm.scenarios.pollination(n_robots=3000).replace(time={"dt": 0.002, "t_end": 0.2, "output_every": 0.1})


def test_result_memory_is_output_times_species_cells(small):
    est = estimate(small, "wellmixed", small.options.wellmixed)
    # 3 output times x 9 species x 900 cells of float64, counted twice (model copy and Dataset)
    assert est.memory == {"Result": 2 * 8 * 3 * 9 * 900}
    assert est.steps == 0


def test_micro_counts_every_element_and_step(small):
    est = estimate(small, "micro", small.options.micro)
    # 3000 robots and 2 x 60 000 flowers; 0.2 s / 0.002 s steps
    assert est.memory["elements"] == pytest.approx((3000 + 120_000) * resources.BYTES_PER_ELEMENT)
    assert est.steps == pytest.approx(100)


def test_fv_cells_cover_at_least_the_refined_grid(small):
    est = estimate(small, "macro", small.options.macro)
    refine = small.options.macro.fv.refine
    assert est.memory["FV cells"] >= 900 * refine**2 * 9 * 8
    assert est.steps > 0


def test_a_run_beyond_the_memory_is_refused_with_the_estimate(small):
    est = estimate(small.replace(output={"cells": [100_000, 100_000]}), "wellmixed", small.options.wellmixed)
    found = problems(est, memory=int(23.4 * GiB))
    assert len(found) == 1
    assert found[0].startswith("output.cells = [100000, 100000] with 3 output times and 9 species needs about")
    assert "this machine has 23.4 GiB" in found[0] and "allow_large=True" in found[0]
    assert problems(estimate(small, "wellmixed", small.options.wellmixed), memory=int(23.4 * GiB)) == []


def test_steps_beyond_the_bound_are_refused(small):
    long = small.replace(time={"dt": 0.002, "t_end": 1e12, "output_times": [0.0, 1e12]})
    found = problems(estimate(long, "micro", long.options.micro), memory=10**15)
    assert found and "time.t_end / time.dt" in found[0] and f"{MAX_STEPS:.0e}" in found[0]


def test_validation_of_a_huge_grid_allocates_no_field(small):
    tracemalloc.start()
    try:
        big = small.replace(output={"cells": [100_000, 100_000]})  # its centres alone: 160 GB
        assert big.mass > 0
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50 * 1024**2


@pytest.mark.parametrize(
    ("change", "model", "options", "fragment"),
    [
        ({"output": {"cells": [100_000, 100_000]}}, "wellmixed", {}, "for the Result"),
        ({"population": {"n_robots": 10**12}}, "micro", {}, "for the elements"),
        ({"motions": {"flight": {"velocity": [8.2, 0.0], "D_act": 1e6}}}, "macro", {}, "for the FV cells"),
        ({}, "macro", {"method": "sph", "h": 1e-4}, "for the SPH particles"),
        ({"time": {"dt": 0.002, "t_end": 1e12, "output_times": [0.0, 1e12]}}, "micro", {}, "steps"),
    ],
)
def test_simulate_refuses_before_work_and_runs_when_allowed(small, change, model, options, fragment, monkeypatch):
    scenario = small.replace(**change) if change else small
    module = model_module(model)

    def no_work(*args, **kwargs):
        raise RuntimeError("reached run")

    monkeypatch.setattr(module, "run", no_work)
    with pytest.raises(ResourceError) as info:
        simulate(scenario, model=model, **options)
    assert isinstance(info.value, ScenarioError) and len(info.value.problems) == 1
    assert fragment in info.value.problems[0] and "\n" not in info.value.problems[0]
    if model != "macro":  # the FV and SPH checks themselves may refuse these for other reasons
        with pytest.raises(RuntimeError, match="reached run"):
            simulate(scenario, model=model, allow_large=True, **options)


def test_allow_large_runs_what_the_machine_limit_refuses(small, monkeypatch):
    monkeypatch.setattr(resources, "machine_memory", lambda: 1024)  # a 1 KiB machine
    with pytest.raises(ResourceError, match="this machine has 1 KiB"):
        simulate(small, model="wellmixed")
    assert any("allow_large" in p for p in check(small, "wellmixed"))
    assert check(small, "wellmixed", allow_large=True) == []
    ds = simulate(small, model="wellmixed", allow_large=True)
    assert ds["mass"].shape == (3, 9)
