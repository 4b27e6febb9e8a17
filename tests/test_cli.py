import json

import pytest
from click.testing import CliRunner

from adrswarm import load_result
from adrswarm.cli import main
from adrswarm.result import scenario_of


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


def test_dotted_option_keys_name_nested_options():
    from adrswarm import ScenarioError
    from adrswarm.scenarios import parse_assignments

    got = parse_assignments(("fv.refine=4", "fv.limiter=minmod", "h=0.5", 'encounter="policy"'), "--option")
    assert got == {"fv": {"refine": 4, "limiter": "minmod"}, "h": 0.5, "encounter": "policy"}
    with pytest.raises(ScenarioError, match="both as a value and as a table"):
        parse_assignments(("fv=1", "fv.refine=4"), "--option")


def test_info_and_help():
    res = CliRunner().invoke(main, ["info"])
    assert res.exit_code == 0 and "numba threads" in res.output
    res = CliRunner().invoke(main, ["--help"])
    for name in ("run", "validate", "info", "reproduce", "plot", "policy", "sweep", "optimize"):
        assert name in res.output


def test_a_leftover_record_alone_does_not_block_a_run_and_the_hint_is_a_flag(tmp_path):
    out = tmp_path / "r.nc"
    args = ["run", "pollination", "-m", "wellmixed", "-p", "t_end=0.2", "--out", str(out)]
    assert CliRunner().invoke(main, [*args[:-2], "-p", "k=3", "--out", str(out)]).exit_code == 0
    out.unlink()  # the Result is deleted, its record OUT.json is left: it must not block the next run
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    assert "k=3" not in (tmp_path / "r.nc.json").read_text()  # the new run's record
    assert json.loads((tmp_path / "r.nc.json").read_text())["model"] == "wellmixed"
    again = CliRunner().invoke(main, args)  # now the Result is there: refused, with the flag to pass
    assert again.exit_code == 1 and "pass --overwrite to replace it" in again.stderr
    assert "overwrite=True" not in again.output


def test_a_policy_for_another_scenario_is_refused_unless_forced(tmp_path):
    policy = tmp_path / "policy.json"
    assert CliRunner().invoke(main, ["policy", "pollination", "--out", str(policy), "-p", "k=4"]).exit_code == 0
    args = ["run", "pollination", "-m", "wellmixed", "-p", "t_end=0.2", "--policy", str(policy)]
    res = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "a.nc")])
    assert res.exit_code == 1 and not (tmp_path / "a.nc").exists()
    (line,) = [x for x in res.stderr.splitlines() if x.strip()]
    assert "was exported for scenario 'pollination' (hash " in line and "--force" in line, line
    res = CliRunner().invoke(main, [*args, "--force", "--out", str(tmp_path / "b.nc")])
    assert res.exit_code == 0, res.output
    assert "was exported for scenario" in res.stderr and "running it anyway (--force)" in res.stderr


def test_run_under_an_exported_policy(tmp_path):
    policy = tmp_path / "policy.json"
    # The policy fixes per-robot probabilities c_d dt = k m dt / V_e; the same population (so
    # the same m) must give back the same k.
    res = CliRunner().invoke(main, ["policy", "pollination", "--out", str(policy), "-p", "k=4", "-p", "t_end=0.1"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "micro.nc"
    args = ["run", "pollination", "--model", "micro", "--out", str(out), "--seed", "1", "--policy", str(policy)]
    res = CliRunner().invoke(main, args + ["-p", "t_end=0.1", "-p", "k=4"])
    assert res.exit_code == 0, res.output
    ds = load_result(out)
    sc = scenario_of(ds)
    assert sc.options.micro.encounter == "policy"
    assert [r.k for r in sc.reactions] == pytest.approx([4.0] * 16, rel=1e-12)
    assert int(ds["count"].sel(species=["B0", "B1", "B2", "B3"]).isel(time=-1).sum()) == 10_000
