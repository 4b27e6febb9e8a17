"""examples/quickstart.ipynb runs top to bottom in a fresh kernel; a failing cell fails the test.

The notebook is stored without outputs and executed here from scratch (nbclient, ipykernel), so
what it shows is what the current code gives.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"
WIDGET = "application/vnd.jupyter.widget-view+json"


def _execute(nb, cwd: Path):
    client = NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(cwd)}})
    return client.execute()


def _outputs(nb) -> list:
    return [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]


def test_quickstart_is_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_quickstart_runs_top_to_bottom(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    _execute(nb, tmp_path)  # raises CellExecutionError at the first failing cell
    outputs = _outputs(nb)
    assert not [o for o in outputs if o.output_type == "error"]
    html = [o["data"]["text/html"] for o in outputs if o.output_type == "execute_result" and "text/html" in o["data"]]
    assert any("scenario &#x27;pollination&#x27;" in h for h in html)  # the Scenario's _repr_html_
    assert any("policy for &#x27;pollination&#x27;" in h for h in html)
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the mass plot
    # tqdm.auto in a kernel: the progress bars are widgets, not text written to stderr
    assert any(WIDGET in o.get("data", {}) for o in outputs if o.output_type == "display_data")


def test_a_failing_cell_fails_the_run(tmp_path):
    nb = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell("x = 1"), nbformat.v4.new_code_cell("raise RuntimeError('cell 2 broke')")],
        metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
    )
    with pytest.raises(CellExecutionError, match="cell 2 broke"):
        _execute(nb, tmp_path)
