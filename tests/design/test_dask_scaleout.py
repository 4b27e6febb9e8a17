"""Scale-out: a real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, and a
sweep killed midway that resumes from the on-disk cache."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from adrswarm.design import ResultCache, objectives, sweep
from adrswarm.policy import load_policy


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """End a process we started (and its own process group), politely first."""
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=15)


@pytest.fixture
def dask_cluster(tmp_path):
    """``python -m dask scheduler`` + two ``python -m dask worker`` on localhost; yields the address."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    logs = []
    try:
        log = open(tmp_path / "scheduler.log", "w")
        logs.append(log)
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "dask",
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    str(port),
                    "--no-dashboard",
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        for i in range(2):
            log = open(tmp_path / f"worker{i}.log", "w")
            logs.append(log)
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "dask",
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--no-nanny",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--name",
                        f"w{i}",
                    ],
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )
        deadline = time.monotonic() + 90
        with Client(address, timeout="60s") as c:
            while len(c.scheduler_info()["workers"]) < 2:
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                    raise RuntimeError("the dask processes did not start: " + (tmp_path / "worker0.log").read_text())
                time.sleep(0.2)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for log in logs:
            log.close()


def test_sweep_through_an_existing_scheduler_with_two_workers(dask_cluster, tmp_path):
    from click.testing import CliRunner

    from adrswarm.cli import main

    ks = [1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0, 15.0]
    ds = sweep(
        "pollination",
        {"k": ks},
        [objectives.ratio(6.2)],
        model="wellmixed",
        cache=tmp_path / "cache",
        scheduler=dask_cluster,
    )
    assert ds.attrs["scheduler"] == dask_cluster and ds.attrs["n_workers"] == 2
    assert ds.attrs["n_computed"] == len(ks)
    assert len(set(ds["worker"].values.tolist())) == 2  # both workers ran points
    # The same cluster serves the CLI's optimizer, and the optimum's policy is exported.
    out, policy = tmp_path / "opt.nc", tmp_path / "best.json"
    res = CliRunner().invoke(
        main,
        [
            "optimize",
            "pollination",
            "--model",
            "wellmixed",
            "--var",
            "k=1:15",
            "--method",
            "bounded",
            "--objective",
            "ratio@6.2",
            "--budget",
            "30",
            "--scheduler",
            dask_cluster,
            "--cache",
            str(tmp_path / "cache"),
            "--out",
            str(out),
            "--policy",
            str(policy),
            "--no-progress",
        ],
    )
    assert res.exit_code == 0, res.output
    best = json.loads(xr.open_dataset(out).attrs["best"])
    # the sampled curve peaks at 11 (test_sweeps); the optimizer finds the continuous maximum next to it
    assert 9.0 < best["k"] < 13.0
    assert load_policy(policy).encounters[0].k == pytest.approx(best["k"])


SLOW_OBJECTIVE = """
import os
import time
from adrswarm import metrics

def slow_ratio(result, t):
    # long enough for the test to kill the sweep between two points (only in the run it kills)
    time.sleep(float(os.environ.get("SLOWOBJ_SLEEP", "0")))
    return metrics.pollination_ratio(result, time=t)
"""


def test_killed_sweep_resumes_from_the_cache_and_gives_the_same_dataset(tmp_path, client):
    (tmp_path / "slowobj.py").write_text(SLOW_OBJECTIVE)
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    cache = tmp_path / "cache"
    out = tmp_path / "sweep.nc"
    cmd = [
        sys.executable,
        "-m",
        "adrswarm.cli",
        "sweep",
        "pollination",
        "--model",
        "wellmixed",
        "--vary",
        "k=1:15:1",
        "--objective",
        "slowobj:slow_ratio@6.2",
        "--workers",
        "1",
        "--cache",
        str(cache),
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd,
        env={**env, "SLOWOBJ_SLEEP": "0.4"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while len(ResultCache(cache).keys()) < 3:
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, "the sweep made no progress"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the client and its LocalCluster workers, mid-sweep
        proc.wait(timeout=30)
    finally:
        _stop(proc)
    done = len(ResultCache(cache).keys())
    assert 3 <= done < 15 and not out.exists()

    rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    resumed = xr.open_dataset(out)
    assert resumed.attrs["n_cached"] == done
    assert resumed.attrs["n_computed"] == 15 - done
    assert int(resumed["from_cache"].sum()) == done
    assert len(ResultCache(cache).keys()) == 15

    # An uninterrupted sweep from scratch gives the same values, point for point.
    sys.path.insert(0, str(tmp_path))
    try:
        from adrswarm.design import parse_objective

        fresh = sweep(
            "pollination",
            {"k": np.arange(1.0, 16.0)},
            [parse_objective("slowobj:slow_ratio@6.2")],
            model="wellmixed",
            cache=tmp_path / "fresh",
            client=client,
        )
    finally:
        sys.path.remove(str(tmp_path))
    keep = ["slow_ratio_at_6.2", "feasible", "flight_speed", "D_flight"]
    xr.testing.assert_equal(resumed[keep].load(), fresh[keep])
    assert Path(out).stat().st_size > 0
