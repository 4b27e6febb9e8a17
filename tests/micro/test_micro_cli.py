"""``adrswarm run --model micro`` with checkpoints, and Ctrl-C."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from adrswarm.cli import main
from adrswarm.result import load_result


def _args(**params) -> list[str]:
    """A short micro orchard flight on the command line (400 robots, seed 5), with ``params``
    as further ``-p KEY=VALUE``."""
    args = ["run", "pollination", "-m", "micro", "--seed", "5", "--no-progress"]
    for key, value in {"n_robots": 400, "flowers_per_plant": 300, **params}.items():
        args += ["-p", f"{key}={value}"]
    return args


ARGS = _args(t_end=0.2)


def test_checkpointed_run_equals_plain_run_and_cleans_up(tmp_path):
    runner = CliRunner()
    plain, ckpt = tmp_path / "plain.nc", tmp_path / "ckpt.nc"
    assert runner.invoke(main, ARGS + ["-o", str(plain)]).exit_code == 0
    res = runner.invoke(main, ARGS + ["-o", str(ckpt), "--checkpoint-every", "30"])
    assert res.exit_code == 0, res.output
    assert not (tmp_path / "ckpt.nc.ckpt.npz").exists()  # removed once the Result is saved
    a, b = load_result(plain), load_result(ckpt)
    np.testing.assert_array_equal(a["concentration"].values, b["concentration"].values)
    # --resume without a checkpoint starts afresh, and may replace the output it would finish
    res = runner.invoke(main, ARGS + ["-o", str(ckpt), "--resume"])
    assert res.exit_code == 0, res.output
    np.testing.assert_array_equal(load_result(ckpt)["count"].values, a["count"].values)


def test_run_control_flags_are_micro_only(tmp_path):
    res = CliRunner().invoke(main, ["run", "pollination", "-m", "wellmixed", "-o", str(tmp_path / "w.nc"), "--resume"])
    assert res.exit_code != 0 and "micro only" in res.output


def test_ctrl_c_in_the_cli_saves_a_partial_result_that_resume_completes(tmp_path, monkeypatch):
    from adrswarm.micro import run as simulator

    class StopAtTheSecondCheck(simulator._Interrupt):
        checks = 0

        @property
        def hit(self):
            StopAtTheSecondCheck.checks += 1
            return StopAtTheSecondCheck.checks > 1

        @hit.setter
        def hit(self, value):
            pass

    args = _args(t_end=0.1, output_every=0.02) + ["-o", str(tmp_path / "r.nc")]
    monkeypatch.setattr(simulator, "_Interrupt", StopAtTheSecondCheck)
    monkeypatch.setattr(simulator, "_ROBOT_STEPS_PER_CALL", 400 * 10)
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 130 and "complete = 0" in res.stderr
    partial = load_result(tmp_path / "r.nc")
    assert partial.attrs["complete"] == 0 and 0 < partial.sizes["time"] < 6
    compared = CliRunner().invoke(main, ["compare", str(tmp_path / "r.nc"), str(tmp_path / "r.nc")])
    assert compared.exit_code == 0 and "partial Result" in compared.stderr
    monkeypatch.undo()
    done = CliRunner().invoke(main, args + ["--resume"])
    assert done.exit_code == 0, done.output
    assert load_result(tmp_path / "r.nc").attrs["complete"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.nc", "r.nc.json"]  # checkpoint removed, no temporary
