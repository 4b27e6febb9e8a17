"""Shared fixtures: small scenarios built through the public API."""

from __future__ import annotations

import pytest

from box_scenarios import box_scenario


@pytest.fixture
def make_box():
    return box_scenario


#: the files that take longest on a cold numba cache, started first so that ``pytest -n``
#: (``--dist loadfile``: one file per worker at a time) does not end on one of them alone
SLOWEST_FIRST = (
    "tests/reproduce/test_reproduce_quick.py",
    "tests/test_model_contract.py",
    "tests/test_cli_errors.py",
    "tests/test_notebook.py",
)


def pytest_collection_modifyitems(items):
    rank = {path: i for i, path in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(SLOWEST_FIRST)))
