"""``adrswarm run --model micro`` with checkpoints."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from adrswarm.cli import main
from adrswarm.result import load_result

ARGS = [
    "run",
    "pollination",
    "-m",
    "micro",
    "--seed",
    "5",
    "--no-progress",
    "-p",
    "n_robots=400",
    "-p",
    "flowers_per_plant=300",
    "-p",
    "t_end=0.2",
]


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
