"""The robot kernel's candidate search against brute force: exact, at cell edges and across
periodic sides, in 1, 2 and 3 D.

The kernel finds a robot's cell with a product by 1 / cell size while the cell list was built
with a division; these tests put robots exactly on cell edges (and one ulp either side) and
check that the total step probability equals the sum over *every* stationary element within
the radius, computed directly with minimum-image distances.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from adrswarm import Scenario
from adrswarm.micro import compiled as K
from adrswarm.micro.run import Simulation
from adrswarm.options import MicroOptions


@numba.njit
def _total_probability(s, q, sspc, cells, reactions, box, any_periodic):
    """Total pair probability of species s at q [d] (``exact``: the search visits every pair)."""
    spos, clo, csize, cshape, nb_start, nb_list = cells
    start, reac, coef, r2, g, radius, coef_max = reactions
    lower, upper, kind_lo = box.lower, box.upper, box.kind_lo
    d = q.shape[0]
    x1 = q[1] if d > 1 else 0.0
    x2 = q[2] if d > 2 else 0.0
    _, _, cum = K.encounters(
        s,
        d,
        q[0],
        x1,
        x2,
        0.0,
        0.0,
        -1,
        -1,
        sspc,
        spos,
        clo,
        1.0 / csize,
        cshape,
        nb_start,
        nb_list,
        start,
        reac,
        coef,
        r2,
        g,
        radius,
        coef_max,
        lower,
        upper,
        kind_lo,
        any_periodic,
        True,
    )
    return cum


def _simulation(dim, boundary, n_static=3000, seed=4):
    box = {"shape": "rectangle", "lower": [0.0] * dim, "upper": [1.0] * dim}
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0] * dim, "upper": [1.0] * dim, "boundary": boundary},
            "motions": {"m": {"velocity": [0.0] * dim, "D_act": 0.05 if dim > 1 else 0.002}},
            "species": [{"name": "A", "motion": "m"}, {"name": "U"}, {"name": "W"}],
            "reactions": [{"equation": "A + U -> A + U + W", "k": 1.0}],
            "initial": [
                {"species": "A", "region": box, "count": 10},
                {"species": "U", "region": box, "count": n_static},
            ],
            "population": {"mass": 1e-4},
            "time": {"dt": 0.01, "t_end": 0.01},
            "output": {"cells": [2] * dim},
        }
    )
    return Simulation(sc, MicroOptions(encounter="shortcut"), seed)


def _edge_points(sim, rng, n=60):
    """Robots on cell edges of the cell list, one ulp either side of them, and at random."""
    spos, clo, csize, cshape, _, _ = sim.cells
    d = len(cshape)
    pts = []
    for _ in range(n):
        edge = clo + rng.integers(0, cshape + 1) * csize
        edge = np.clip(edge, 0.0, np.nextafter(1.0, 0.0))
        for shift in (-np.inf, 0.0, np.inf):
            p = edge if shift == 0.0 else np.clip(np.nextafter(edge, shift), 0.0, np.nextafter(1.0, 0.0))
            pts.append(p.copy())
        pts.append(rng.random(d))
    # Elements themselves sit at distance 0 (the largest weight).
    pts.extend(spos[rng.integers(0, len(spos), 5)])
    return np.array(pts)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("boundary", ["reflecting", "periodic"])
def test_candidate_search_equals_brute_force(dim, boundary):
    sim = _simulation(dim, boundary)
    plan, st = sim.plan, sim.state
    reactions, box = plan.reactions, plan.box
    s = 0  # species A
    ab = s * plan.n_species + 1  # (A, U)
    r, g = reactions.radius[s], reactions.g[ab]
    coef = reactions.coef[reactions.start[ab]]  # the one (A, U) reaction
    spos = st.spos
    rng = np.random.default_rng(dim)
    for q in _edge_points(sim, rng):
        diff = spos - q
        if boundary == "periodic":
            diff -= np.round(diff)  # unit box: minimum image
        dist2 = (diff**2).sum(axis=1)
        near = dist2 < r * r
        expected = coef * np.exp(-dist2[near] * g).sum()
        got = _total_probability(s, q, st.sspc, sim.cells, reactions, box, plan.any_periodic)
        # Sums of the same terms in another order: equal to rounding.
        assert got == pytest.approx(expected, rel=1e-12, abs=1e-300), (q, int(near.sum()))
    assert math.isfinite(r) and r > 0
