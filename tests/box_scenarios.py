"""Small scenarios in the unit box built through the public API (imported by tests and conftest)."""

from __future__ import annotations

import numpy as np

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


def star_polygon(values, centre, n):
    """A simple polygon, star-shaped about centre: n vertices at jittered, increasing angles
    (gaps below pi, so the polygon is simple), radii from ``values`` [2 n] in [0, 1)."""
    angles = 2 * np.pi * (np.arange(n) + 0.4 * values[:n]) / n
    radii = 0.3 + 1.2 * values[n : 2 * n]
    return [(centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)) for a, r in zip(angles, radii)]
