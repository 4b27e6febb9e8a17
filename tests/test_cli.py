import json

from click.testing import CliRunner

from adrswarm import load_result
from adrswarm.cli import main


def test_run_builtin_wellmixed_writes_result_and_record(tmp_path):
    out = tmp_path / "run.nc"
    res = CliRunner().invoke(
        main, ["run", "pollination", "--model", "wellmixed", "--out", str(out), "-p", "k=3", "-p", 'params="par2"']
    )
    assert res.exit_code == 0, res.output
    ds = load_result(out)
    assert ds.attrs["model"] == "wellmixed" and "par2" in ds.attrs["scenario_toml"]
    assert json.loads((tmp_path / "run.nc.json").read_text())["model"] == "wellmixed"
    again = CliRunner().invoke(main, ["run", "pollination", "--model", "wellmixed", "--out", str(out)])
    assert again.exit_code != 0 and "--overwrite" in again.output


def test_run_reports_bad_option_without_writing(tmp_path):
    out = tmp_path / "bad.nc"
    res = CliRunner().invoke(main, ["run", "pollination", "--model", "wellmixed", "--out", str(out), "-O", "rtol=5"])
    assert res.exit_code == 1 and "rtol must be < 1, got 5" in res.output
    assert not out.exists()


def test_info_and_help():
    res = CliRunner().invoke(main, ["info"])
    assert res.exit_code == 0 and "numba threads" in res.output
    res = CliRunner().invoke(main, ["--help"])
    for name in ("run", "validate", "info", "reproduce", "plot", "policy", "sweep", "optimize"):
        assert name in res.output
