"""``adrswarm reproduce all --quick``: the CI smoke test of the whole reproduction pipeline.

It runs the real micro and macro models on the quick plan and checks that every figure and
result file is produced, that the report links only existing figures, and that every number in
the report's tables is finite.
"""

import re

import numpy as np
import pytest
from click.testing import CliRunner

from adrswarm.cli import main
from adrswarm.reproduce import STEPS, reproduce
from adrswarm.reproduce.plan import QUICK
from adrswarm.reproduce.report import load_sections, malformed_rows, non_finite_cells
from adrswarm.result import load_result

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    res = CliRunner().invoke(main, ["reproduce", "all", "--out", str(out), "--quick", "--no-progress"])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.slow
def test_every_step_writes_its_section_and_figures(quick):
    sections = load_sections(quick / "sections")
    assert [s.id for s in sections] == list(STEPS)
    for s in sections:
        assert s.figures and s.tables, s.id
        for name, _ in s.figures:
            assert (quick / "figures" / name).read_bytes()[:8] == PNG


@pytest.mark.slow
def test_every_result_file_is_a_complete_result(quick):
    from adrswarm.reproduce import _step

    runs = {r.key for n in STEPS for r in _step(n)[0](QUICK)}
    files = {p.stem for p in (quick / "results").glob("*.nc")}
    assert files == runs
    for p in (quick / "results").glob("*.nc"):
        ds = load_result(p)
        assert np.all(np.isfinite(ds["concentration"].values)), p.name
        assert np.all(np.isfinite(ds["mass"].values)), p.name


@pytest.mark.slow
def test_report_numbers_are_finite_and_its_figures_exist(quick):
    sections = load_sections(quick / "sections")
    assert non_finite_cells(sections) == []
    assert malformed_rows(sections) == []
    text = (quick / "reproduction.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\((figures/[^)]+)\)", text)
    assert links and all((quick / link).exists() for link in links)
    table_rows = [line for line in text.splitlines() if line.startswith("|")]
    assert table_rows
    for line in table_rows:
        cells = [c.strip().lower() for c in line.strip("|").split("|")]
        assert not {"nan", "inf", "-inf"} & set(cells), line


@pytest.mark.slow
def test_saved_results_replot_without_rerunning(quick, tmp_path):
    result = next((quick / "results").glob(f"par1-N{QUICK.n_robots}-micro-*.nc"))
    res = CliRunner().invoke(main, ["plot", str(result), "-s", "P1", "-t", "6", "--out", str(tmp_path / "p")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "p_fields.png").read_bytes()[:8] == PNG


def test_bad_arguments_are_refused_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="unknown steps"):
        reproduce(["fig7"], tmp_path)
    with pytest.raises(ValueError, match="workers must be >= 1"):
        reproduce(["fig2"], tmp_path, workers=0)
    res = CliRunner().invoke(main, ["reproduce", "fig2", "--out", str(tmp_path), "--stand-in", "micro=bogus"])
    assert res.exit_code != 0 and "--stand-in" in res.output
    assert not any((tmp_path / "results").glob("*.nc"))
