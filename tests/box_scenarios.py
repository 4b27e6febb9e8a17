"""Small scenarios in the unit box built through the public API (imported by tests and conftest)."""

from __future__ import annotations

from adrswarm import Scenario


def box_scenario(dim: int = 2, reactions=(), species=None, initial=None, **extra) -> Scenario:
    """A small scenario in the unit box: one mobile species A unless told otherwise."""
    species = species or [{"name": "A", "motion": "m"}]
    data = {
        "name": "box",
        "domain": {"lower": [0.0] * dim, "upper": [1.0] * dim},
        "motions": {"m": {"velocity": [0.0] * dim, "D_act": 0.01}},
        "species": species,
        "reactions": [{"equation": eq, "k": k} for eq, k in reactions],
        "initial": initial
        or [
            {
                "species": "A",
                "region": {"shape": "rectangle", "lower": [0.0] * dim, "upper": [1.0] * dim},
                "concentration": 1.0,
            }
        ],
        "population": {"n_robots": 100},
        "time": {"dt": 0.01, "t_end": 1.0, "output_every": 0.1},
        "output": {"cells": [10] * dim},
    }
    data.update(extra)
    return Scenario.from_dict(data)
