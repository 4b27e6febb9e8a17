"""The "compiling kernels, first run only" notice: shown when numba's on-disk cache misses, not
when it hits. Kept cheap: the cache test compiles one small kernel (``neighbors.flat_cell``) in
subprocesses with their own ``NUMBA_CACHE_DIR``; the CLI test compiles a two-line function."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

import numba
import pytest
from click.testing import CliRunner

from adrswarm._jit import COMPILE_MESSAGE, compile_notice
from adrswarm.cli import main

simulate_module = importlib.import_module("adrswarm.simulate")  # the package exports the function
NOTICE = COMPILE_MESSAGE.split(" (")[0]  # "compiling kernels, first run only"

_SMALL_KERNEL = """
import sys
import numpy as np
from adrswarm._jit import compile_notice
from adrswarm.neighbors import flat_cell
with compile_notice(lambda message: print(message, file=sys.stderr)) as listener:
    value = flat_cell(np.array([1, 2], dtype=np.int64), np.array([3, 4], dtype=np.int64))
print(value, listener.heard)
"""


def _run_small_kernel(cache_dir) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    return subprocess.run([sys.executable, "-c", _SMALL_KERNEL], env=env, capture_output=True, text=True, timeout=300)


def test_notice_on_a_cache_miss_only(tmp_path):
    cache = tmp_path / "numba-cache"
    cold = _run_small_kernel(cache)
    assert cold.returncode == 0, cold.stderr
    assert cold.stdout.split() == ["7", "True"]  # 1 + 2 * 3
    assert NOTICE in cold.stderr and str(cache) in cold.stderr
    assert list(cache.rglob("*flat_cell*.nbi")), "the fresh NUMBA_CACHE_DIR received the compiled kernel"
    warm = _run_small_kernel(cache)
    assert warm.returncode == 0, warm.stderr
    assert warm.stdout.split() == ["7", "False"]
    assert NOTICE not in warm.stderr


def test_notice_is_said_once_and_only_inside_the_block():
    heard = []

    def fresh():  # a new dispatcher without a disk cache compiles on every first call
        return numba.njit(lambda x: x + 1)

    with compile_notice(heard.append) as listener:
        fresh()(1)
        fresh()(2.5)
    fresh()(3)
    assert listener.heard and len(heard) == 1 and heard[0].startswith(NOTICE)


@pytest.mark.parametrize(
    ("compiles", "quiet", "shown"), [(True, False, True), (True, True, False), (False, False, False)]
)
def test_cli_run_says_so_on_stderr(tmp_path, monkeypatch, compiles, quiet, shown):
    real = simulate_module.simulate

    def simulate(*args, **kwargs):
        if compiles:
            numba.njit(lambda x: 2 * x)(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(simulate_module, "simulate", simulate)
    args = ["run", "pollination", "--model", "wellmixed", "--out", str(tmp_path / "wm.nc")] + (["-q"] if quiet else [])
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    assert (NOTICE in res.stderr) is shown
    assert NOTICE not in res.stdout
