"""The warm-up compiles a scenario's kernels in other processes, so that this one loads them."""

from __future__ import annotations

import subprocess
import sys

import numba
import pytest

from adrswarm.warmup import VARIANTS, WARM_STEPS, _groups, _shortened, cached_kernels, warm_cases, warm_up
from box_scenarios import box_scenario


def test_every_variant_of_every_scenario():
    cases = warm_cases(["a.toml", "b.toml"])
    assert len(cases) == 2 * len(VARIANTS)
    assert {(c.model, str(c.options)) for c in cases} == {(m, str(o)) for m, o in VARIANTS}


def test_a_warm_run_is_the_scenario_cut_to_a_few_steps():
    scenario = box_scenario(dim=1)
    short = _shortened(scenario)
    assert short.time.n_steps == WARM_STEPS
    assert list(short.time.outputs()) == [0.0, WARM_STEPS * scenario.time.dt]
    assert short.population == scenario.population and short.output == scenario.output


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="no compiled kernels without jit")
def test_warm_up_leaves_every_model_warm(tmp_path):
    path = tmp_path / "box.toml"
    box_scenario(dim=1).to_toml(path)
    cases = warm_up([str(path)], workers=2)
    assert len(cases) == len(VARIANTS)
    ran = [label for label, _, skipped in cases if skipped is None]
    assert any(" micro" in label for label in ran) and any(" macro" in label for label in ran)
    # the kernels the other processes compiled are now in this process's cache
    for model, (cached, total) in cached_kernels().items():
        assert 0 < cached <= total, model


def test_info_reports_the_kernel_cache():
    out = subprocess.run([sys.executable, "-m", "adrswarm.cli", "info"], capture_output=True, text=True, check=True)
    assert "kernel cache" in out.stdout
    assert "micro  kernels" in out.stdout and "macro  kernels" in out.stdout


def test_the_first_scenario_compiles_the_shared_kernels_first():
    phases = _groups(warm_cases(["a.toml", "b.toml", "c.toml"]))
    assert [len(groups) for groups in phases] == [2, 4]  # micro and macro of a; then b and c, each model
    assert {case.scenario for group in phases[0] for case in group} == {"a.toml"}
    for group in phases[1]:
        assert len({(case.scenario, case.model) for case in group}) == 1


def test_a_scenario_that_cannot_be_read_is_skipped_with_its_reason(tmp_path):
    from adrswarm.warmup import WarmCase, _run_case

    path = tmp_path / "broken.toml"
    path.write_text('name = "broken"\n')
    label, _, skipped = _run_case(WarmCase(str(path), "macro"))
    assert "broken.toml" in label and skipped
