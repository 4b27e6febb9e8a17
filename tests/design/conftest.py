"""Fixtures of the design tests: an in-process Dask client (threads) shared by a module, and
small scenarios with analytic answers."""

from __future__ import annotations

import pytest

from adrswarm import Scenario


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of 2 threads in this process: starts in well under a second."""
    from adrswarm.design.executor import open_client

    with open_client(workers=2, processes=False) as c:
        yield c


def chain_scenario(t_end: float = 0.5, output_times=None) -> Scenario:
    r"""Two first-order chains ``A -> B -> C`` and ``D -> E -> F`` (well-mixed, unit mass).

    With both rates of a chain equal to k, ``B(t) = A0 k t exp(-k t)``: its maximum over k at a
    fixed time T is at ``k = 1/T`` with ``B = A0 / e``.
    """
    region = {"shape": "rectangle", "lower": [0.0], "upper": [1.0]}
    data = {
        "name": "chains",
        "domain": {"lower": [0.0], "upper": [1.0]},
        "species": [{"name": n} for n in "ABCDEF"],
        "reactions": [
            {"equation": "A -> B", "k": 1.0},
            {"equation": "B -> C", "k": 1.0},
            {"equation": "D -> E", "k": 1.0},
            {"equation": "E -> F", "k": 1.0},
        ],
        "initial": [
            {"species": "A", "region": region, "concentration": 1.0},
            {"species": "D", "region": region, "concentration": 1.0},
        ],
        "population": {"mass": 1.0},
        "time": {"dt": 0.01, "t_end": t_end, **({"output_times": output_times} if output_times else {})},
        "output": {"cells": [1]},
    }
    return Scenario.from_dict(data)


@pytest.fixture
def chains():
    return chain_scenario
