"""The API reference (docs/api, Sphinx + numpydoc) builds from the docstrings with every
warning an error: a docstring that does not render breaks the test, not the published page."""

import subprocess
import sys
from pathlib import Path

import numpydoc  # noqa: F401 - the extension the reference needs (a dev dependency)
import pytest
import sphinx  # noqa: F401

DOCS = Path(__file__).resolve().parent.parent / "docs" / "api"


@pytest.mark.slow
def test_the_api_reference_builds_without_a_warning(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    assert run.stderr.strip() == "", run.stderr
    index = (tmp_path / "py-modindex.html").read_text()
    for module in ("adrswarm.simulate", "adrswarm.scenario", "adrswarm.probe", "adrswarm.policy", "adrswarm.design"):
        assert module in index, module
    # the docstrings' "name : what" lines are definition lists, not one run-on paragraph
    assert "<dt>switch_probability</dt>" in (tmp_path / "design.html").read_text()
