"""The CLI's one error path: every bad input is one line on stderr (exit 1, usage errors 2),
before any work, with no output file and no temporary left behind; --debug adds the traceback;
an unexpected exception is reported as a bug; -q / -v set the logging level."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

import adrswarm
from adrswarm.cli import main
from adrswarm.result import save_result

WM = ["run", "pollination", "-m", "wellmixed", "-p", "t_end=0.2"]
MICRO = ["-m", "micro", "--no-progress", "-p", "n_robots=400", "-p", "flowers_per_plant=300", "-p", "t_end=0.1"]


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def stderr_lines(res) -> list[str]:
    return [line for line in res.stderr.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Inputs shared by the cases: two small Results on different grids, broken files, policies."""
    d = tmp_path_factory.mktemp("inputs")
    sc = adrswarm.scenarios.pollination(n_robots=500, flowers_per_plant=100, t_end=0.2)
    save_result(adrswarm.simulate(sc, model="wellmixed"), d / "a.nc")
    coarse = adrswarm.scenarios.pollination(n_robots=500, flowers_per_plant=100, t_end=0.2, cell_size=2.0)
    save_result(adrswarm.simulate(coarse, model="wellmixed"), d / "coarse.nc")
    save_result(xr.Dataset({"ratio": ("k", np.arange(3.0))}, attrs={"kind": "sweep"}), d / "sweep.nc")
    (d / "text.nc").write_text("not netcdf\n")
    (d / "empty.nc").write_bytes(b"")
    (d / "truncated.nc").write_bytes((d / "a.nc").read_bytes()[:2000])
    (d / "latin1.toml").write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    (d / "regular").write_text("a file, not a directory\n")
    assert invoke(["policy", "pollination", "-p", "k=4", "--out", d / "policy.json"]).exit_code == 0
    good = json.loads((d / "policy.json").read_text())
    (d / "list.json").write_text("[1, 2, 3]")
    (d / "dt0.json").write_text(json.dumps({**good, "dt": 0}))
    fast = json.loads(json.dumps(good))
    fast["tasks"][0]["velocity"] = [1e6, 0.0]
    (d / "fast.json").write_text(json.dumps(fast))
    nan_speed = json.loads(json.dumps(good))
    nan_speed["tasks"][0]["velocity"] = [float("nan"), 0.0]
    (d / "nanv.json").write_text(json.dumps(nan_speed))
    # a Result whose run broke: no finite value anywhere
    broken = xr.load_dataset(d / "a.nc")
    broken["concentration"][:] = np.nan
    broken["mass"][:] = np.nan
    save_result(broken, d / "nan.nc")
    (d / "s.toml").write_text(adrswarm.scenarios.pollination(t_end=0.2).to_toml())
    # A checkpoint of a micro run (seed 5) that CLI runs with another seed or scenario try to resume.
    small = adrswarm.scenarios.pollination(n_robots=400, flowers_per_plant=300, t_end=0.1)
    adrswarm.simulate(small, model="micro", seed=5, checkpoint=d / "ck.nc.ckpt.npz", checkpoint_every=20)
    return d


# (id, arguments with {d} for the inputs folder and {o} for a fresh output folder, exit code, message part)
CASES = [
    ("param-unknown", [*WM, "-p", "bogus=3", "-o", "{o}/r.nc"], 1, "bogus"),
    ("param-not-a-number", [*WM, "-p", "k=abc", "-o", "{o}/r.nc"], 1, "k"),
    ("param-unknown-preset", [*WM, "-p", 'params="par9"', "-o", "{o}/r.nc"], 1, "par9"),
    (
        "fv-courant-flux",
        ["run", "pollination", "-O", "fv.advection=flux", "-O", "fv.courant=2", "-o", "{o}/r.nc"],
        1,
        "courant",
    ),
    ("seed-negative", [*WM, "--seed", "-1", "-o", "{o}/r.nc"], 2, "--seed"),
    ("seed-huge", [*WM, "--seed", str(2**64), "-o", "{o}/r.nc"], 2, "--seed"),
    ("k-1e300", ["run", "pollination", "-p", "k=1e300", "-p", "t_end=0.2", "-o", "{o}/r.nc"], 1, "k"),
    ("resume-other-seed", ["run", "pollination", *MICRO, "--seed", "6", "--resume", "-o", "{d}/ck.nc"], 1, "seed"),
    (
        "resume-other-scenario",
        ["run", "pollination", *MICRO, "-p", "k=3", "--seed", "5", "--resume", "-o", "{d}/ck.nc"],
        1,
        "scenario_hash",
    ),
    ("toml-not-utf8", ["run", "{d}/latin1.toml", "-m", "wellmixed", "-o", "{o}/r.nc"], 1, "UTF-8"),
    ("validate-not-utf8", ["validate", "{d}/latin1.toml"], 1, "UTF-8"),
    ("scenario-missing", ["run", "{d}/nothing.toml", "-m", "wellmixed", "-o", "{o}/r.nc"], 1, "not found"),
    ("compare-grid", ["compare", "{d}/a.nc", "{d}/coarse.nc"], 1, "grid"),
    ("compare-text", ["compare", "{d}/text.nc", "{d}/a.nc"], 1, "not a readable Result"),
    ("compare-empty", ["compare", "{d}/a.nc", "{d}/empty.nc"], 1, "empty"),
    ("compare-truncated", ["compare", "{d}/truncated.nc", "{d}/a.nc"], 1, "truncated.nc"),
    ("compare-species", ["compare", "{d}/a.nc", "{d}/a.nc", "-s", "Q7"], 1, "Q7"),
    ("compare-sweep", ["compare", "{d}/sweep.nc", "{d}/a.nc"], 1, "sweep"),
    ("compare-directory", ["compare", "{d}", "{d}/a.nc"], 2, "directory"),
    ("policy-list", [*WM, "--policy", "{d}/list.json", "-o", "{o}/r.nc"], 1, "JSON object"),
    ("policy-dt0", [*WM, "--policy", "{d}/dt0.json", "-o", "{o}/r.nc"], 1, "dt"),
    ("policy-too-fast", [*WM, "--policy", "{d}/fast.json", "-o", "{o}/r.nc"], 1, "max_flight_speed"),
    # the field as the user wrote it, not pydantic's union branches (velocity[0].float, .str)
    (
        "policy-nan-velocity",
        [*WM, "--policy", "{d}/nanv.json", "-o", "{o}/r.nc"],
        1,
        "nanv.json: tasks[0].velocity[0] must be a finite number, got nan",
    ),
    # a problem that 16 reactions (and 4 tasks) share is one line each, not 16 and 4
    (
        "policy-repeated",
        ["policy", "pollination", "--r-e", "0.001", "-o", "{o}/p.json"],
        1,
        "2 problems with the policy: reactions[0] (B0 + U1 -> B1 + U1) and 15 more (reactions 1-15): decision",
    ),
    ("policy-nan-speed", ["policy", "pollination", "--max-flight-speed", "nan", "-o", "{o}/p.json"], 2, "finite"),
    ("policy-out-under-file", ["policy", "pollination", "-o", "{d}/regular/p.json"], 1, "not a directory"),
    ("run-out-proc", [*WM, "-o", "/proc/x.nc"], 1, "/proc"),
    ("run-out-under-file", [*WM, "-o", "{d}/regular/x.nc"], 1, "not a directory"),
    ("run-out-missing-dir", [*WM, "-o", "{o}/no/such/x.nc"], 1, "does not exist"),
    ("run-out-is-dir", [*WM, "-o", "{o}"], 2, "directory"),
    ("run-resume-not-micro", [*WM, "--resume", "-o", "{o}/r.nc"], 2, "micro only"),
    (
        "sweep-vary-twice",
        [
            "sweep",
            "pollination",
            "-m",
            "wellmixed",
            "--vary",
            "k=1:2:1",
            "--vary",
            "k=3,4",
            "--objective",
            "ratio",
            "-o",
            "{o}/s.nc",
        ],
        2,
        "twice",
    ),
    (
        "sweep-out-proc",
        ["sweep", "pollination", "-m", "wellmixed", "--vary", "k=1:2:1", "--objective", "ratio", "-o", "/proc/s.nc"],
        1,
        "/proc",
    ),
    (
        "optimize-sigma0",
        ["optimize", "pollination", "--var", "k=1:15", "--objective", "ratio", "--sigma0", "-1", "-o", "{o}/o.nc"],
        2,
        "--sigma0",
    ),
    (
        "optimize-tol",
        ["optimize", "pollination", "--var", "k=1:15", "--objective", "ratio", "--tol", "0", "-o", "{o}/o.nc"],
        2,
        "--tol",
    ),
    (
        "optimize-policy-under-file",
        [
            "optimize",
            "pollination",
            "--var",
            "k=1:15",
            "--objective",
            "ratio",
            "--policy",
            "{d}/regular/p.json",
            "-o",
            "{o}/o.nc",
        ],
        1,
        "not a directory",
    ),
    ("plot-out-under-file", ["plot", "{d}/a.nc", "-o", "{d}/regular/fig"], 1, "not a directory"),
    ("plot-time-inf", ["plot", "{d}/a.nc", "-t", "inf", "-o", "{o}/fig"], 2, "finite"),
    ("reproduce-out-file", ["reproduce", "fig2", "--quick", "-o", "{d}/regular"], 2, "is a file"),
    ("reproduce-out-under-file", ["reproduce", "fig2", "--quick", "-o", "{d}/regular/x"], 1, "not a directory"),
    ("unknown-option", ["run", "pollination", "--bogus", "-o", "{o}/r.nc"], 2, "--bogus"),
    # usage errors of KEY=VALUE pairs exit 2, naming the pair
    ("param-no-equals", [*WM, "-p", "k3", "-o", "{o}/r.nc"], 2, "--param 'k3' must look like KEY=VALUE"),
    (
        "param-on-a-file",
        ["run", "{d}/s.toml", "-m", "wellmixed", "-p", "k=3", "-o", "{o}/r.nc"],
        2,
        "--param applies to built-in scenarios only",
    ),
    (
        "option-value-and-table",
        [*WM, "-O", "fv=1", "-O", "fv.refine=2", "-o", "{o}/r.nc"],
        2,
        "fv is given both as a value and as a table",
    ),
    (
        "policy-other-scenario",
        [*WM, "--policy", "{d}/policy.json", "-o", "{o}/r.nc"],
        1,
        "was exported for scenario 'pollination'",
    ),
    ("compare-all-nan", ["compare", "{d}/nan.nc", "{d}/a.nc"], 1, "nan.nc: every value of concentration is NaN"),
    ("plot-all-nan", ["plot", "{d}/nan.nc", "-o", "{o}/fig"], 1, "nan.nc: every value of concentration is NaN"),
    ("unknown-command", ["rnu"], 2, "rnu"),
]


@pytest.mark.parametrize("args, code, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_before_any_work(files, tmp_path, args, code, message):
    before = {p: p.stat().st_mtime_ns for p in files.rglob("*")}
    res = invoke([a.format(d=files, o=tmp_path) for a in args])
    lines = stderr_lines(res)
    assert res.exit_code == code, res.output
    assert len(lines) == 1, res.stderr
    # validate names the file it could not read, as it names each invalid file
    assert lines[0].startswith("error: " if args[0] != "validate" else f"{files}/") and message in lines[0], lines[0]
    assert "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []  # no output and no temporary
    assert {p: p.stat().st_mtime_ns for p in files.rglob("*")} == before  # inputs untouched


def test_no_command_shows_the_help():
    res = invoke([])
    assert res.exit_code == 2 and "Commands:" in res.stderr + res.stdout and "error:" not in res.output
    assert invoke(["--version"]).exit_code == 0 and invoke(["run", "--help"]).exit_code == 0


def test_debug_shows_the_traceback_of_a_known_error(files, tmp_path):
    res = invoke(["--debug", "compare", files / "text.nc", files / "a.nc"])
    assert res.exit_code == 1 and "Traceback" in res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith("error: ")
    after = invoke(["compare", files / "text.nc", files / "a.nc", "--debug"])  # also after the command
    assert after.exit_code == 1 and "Traceback" in after.stderr


def test_an_unexpected_exception_is_reported_as_a_bug(monkeypatch, tmp_path):
    import sys

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(sys.modules["adrswarm.simulate"], "simulate", broken)
    res = invoke([*WM, "-o", tmp_path / "r.nc"])
    lines = stderr_lines(res)
    assert res.exit_code == 70 and len(lines) == 1
    assert "bug in adrswarm" in lines[0] and "RuntimeError: boom" in lines[0] and "report" in lines[0]
    assert "Traceback" not in res.stderr
    debug = invoke(["--debug", *WM, "-o", tmp_path / "r.nc"])
    assert debug.exit_code == 70 and "Traceback" in debug.stderr and "boom" in debug.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_existing_record_is_not_overwritten(tmp_path):
    out = tmp_path / "r.nc"
    record = tmp_path / "r.nc.json"
    record.write_text("mine\n")
    res = invoke([*WM, "-o", out])
    assert res.exit_code == 1 and "r.nc.json" in res.stderr and "--overwrite" in res.stderr
    assert record.read_text() == "mine\n" and not out.exists()
    res = invoke([*WM, "-o", out, "--overwrite"])
    assert res.exit_code == 0, res.output
    assert json.loads(record.read_text())["model"] == "wellmixed"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.nc", "r.nc.json"]  # no temporary


def test_logging_levels(tmp_path):
    quiet = invoke(["-q", *WM, "-o", tmp_path / "q.nc"])
    assert quiet.exit_code == 0 and quiet.stdout == "" and quiet.stderr == ""
    plain = invoke([*WM, "-o", tmp_path / "p.nc"])
    assert plain.exit_code == 0 and "finished" in plain.stdout and "INFO" not in plain.stderr
    info = invoke([*WM, "-o", tmp_path / "i.nc", "-v"])
    assert info.exit_code == 0 and "INFO adrswarm.cli.run: running wellmixed" in info.stderr
    assert "DEBUG" not in info.stderr
    debug = invoke(["-v", *WM, "-o", tmp_path / "d.nc", "-v"])  # -v before and after the command add up
    assert debug.exit_code == 0 and "INFO" in debug.stderr
    # The handler is the CLI's for the time of one command only.
    assert not any(type(h) is logging.StreamHandler for h in logging.getLogger("adrswarm").handlers)


def test_a_partial_result_is_compared_with_a_warning(files, tmp_path):
    ds = adrswarm.load_result(files / "a.nc")
    ds.attrs["complete"] = 0
    save_result(ds, tmp_path / "partial.nc")
    res = invoke(["compare", tmp_path / "partial.nc", files / "a.nc"])
    assert res.exit_code == 0 and "partial Result" in res.stderr and "WARNING" in res.stderr
    assert "eps" in res.stdout
    assert invoke(["-q", "compare", tmp_path / "partial.nc", files / "a.nc"]).stderr == ""


def test_report_written_atomically(tmp_path):
    from adrswarm.reproduce.common import Section
    from adrswarm.reproduce.report import write_report

    section = Section(id="fig2", title="Figure 2")
    path = write_report([section], tmp_path / "reproduction.md", header={"command": "test"}, figures_from=tmp_path)
    assert "Figure 2" in path.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures", "reproduction.md"]
