"""``adrswarm sweep`` / ``adrswarm optimize``: input errors are reported before any work."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from adrswarm.cli import main


@pytest.mark.parametrize(
    "args, message",
    [
        (["--vary", "k=1:15", "--objective", "ratio@6.2"], "cannot read values"),
        (["--vary", "k", "--objective", "ratio@6.2"], "must look like NAME=VALUES"),
        (["--vary", "k=1:3:1", "--objective", "speed"], "unknown objective"),
        (["--vary", "k=1:3:1", "--objective", "ratio@9"], "not an output time"),
        (["--vary", "velocity=1:3:1", "--objective", "ratio"], "not an argument of the built-in"),
        (["--vary", "k=1:3:1", "--objective", "ratio", "-p", "params=par9"], "params must be one of"),
    ],
)
def test_sweep_input_errors(args, message, tmp_path):
    out = tmp_path / "s.nc"
    res = CliRunner().invoke(main, ["sweep", "pollination", "--model", "wellmixed", "--out", str(out), *args])
    assert res.exit_code != 0
    assert message in res.output
    assert not out.exists()


def test_optimize_input_errors_and_existing_output(tmp_path):
    runner = CliRunner()
    base = ["optimize", "pollination", "--model", "wellmixed", "--objective", "ratio@6.2"]
    res = runner.invoke(main, [*base, "--var", "k=15:1", "--out", str(tmp_path / "o.nc")])
    assert res.exit_code == 1 and "lower < upper" in res.output
    res = runner.invoke(main, [*base, "--var", "k=1:15:lin", "--out", str(tmp_path / "o.nc")])
    assert res.exit_code != 0 and "NAME=LOW:HIGH[:log]" in res.output
    res = runner.invoke(
        main, [*base, "--var", "k=1:15", "--var", "v=2:14", "--method", "bounded", "--out", str(tmp_path / "o.nc")]
    )
    assert res.exit_code == 1 and "optimises one variable" in res.output
    (tmp_path / "o.nc").write_text("keep me")
    res = runner.invoke(main, [*base, "--var", "k=1:15", "--out", str(tmp_path / "o.nc")])
    assert res.exit_code != 0 and "exists" in res.output
    assert (tmp_path / "o.nc").read_text() == "keep me"
