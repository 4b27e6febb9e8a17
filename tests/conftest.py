"""Shared fixtures: small scenarios built through the public API."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest
from numba.core import event

from box_scenarios import box_scenario


@pytest.fixture
def make_box():
    return box_scenario


#: the files that take longest on a cold numba cache, started first so that ``pytest -n``
#: (``--dist loadfile``: one file per worker at a time) does not end on one of them alone
SLOWEST_FIRST = (
    "tests/test_tables_scenario.py",
    "tests/environment/test_macro_walls.py",
    "tests/adjoint/test_flux_mirror.py",
    "tests/robot/test_equality.py",
    "tests/reproduce/test_reproduce_quick.py",
    "tests/test_model_contract.py",
    "tests/test_cli_errors.py",
    "tests/test_notebook.py",
)


def pytest_collection_modifyitems(items):
    rank = {path: i for i, path in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(SLOWEST_FIRST)))


class _CompileClock(event.Listener):
    """Wall seconds numba spends compiling, per test: only outermost ``numba:compile`` events
    count (a kernel's callees compile inside its event). Opt in with
    ``ADRSWARM_COMPILE_REPORT=DIR``: each pytest process writes ``DIR/compile-<pid>.json``
    mapping test id to seconds, which tells a cold run's compilation apart from the tests' work."""

    def __init__(self):
        self._local = threading.local()
        self.current: str | None = None
        self.seconds: dict[str, float] = {}

    def on_start(self, event):
        depth = getattr(self._local, "depth", 0)
        if depth == 0:
            self._local.start = time.perf_counter()
        self._local.depth = depth + 1

    def on_end(self, event):
        self._local.depth -= 1
        if self._local.depth == 0 and self.current is not None:
            spent = time.perf_counter() - self._local.start
            self.seconds[self.current] = self.seconds.get(self.current, 0.0) + spent


def pytest_configure(config):
    if os.environ.get("ADRSWARM_COMPILE_REPORT"):
        config._adrswarm_compile_clock = clock = _CompileClock()
        event.register("numba:compile", clock)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    clock = getattr(item.config, "_adrswarm_compile_clock", None)
    if clock is not None:
        clock.current = item.nodeid
    yield
    if clock is not None:
        clock.current = None


def pytest_unconfigure(config):
    clock = getattr(config, "_adrswarm_compile_clock", None)
    if clock is not None:
        out = Path(os.environ["ADRSWARM_COMPILE_REPORT"])
        out.mkdir(parents=True, exist_ok=True)
        (out / f"compile-{os.getpid()}.json").write_text(json.dumps(clock.seconds, indent=0))
