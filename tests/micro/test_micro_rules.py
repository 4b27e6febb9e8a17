"""The micro model's rules where robots compete or sit at a boundary (docs/model.md 2.4): the
conflict rule, the probability check with robot pairs, and the shortcut's search position."""

from __future__ import annotations

import math

import pytest

import adrswarm
from adrswarm import Scenario
from adrswarm.micro.run import CONFLICT_RULE


def _crowd(k_second: float, n_robots: int = 2000, p_first: float = 0.4) -> Scenario:
    """One step of ``n_robots`` robots A around one flower U in 1-D, each within the sensing
    radius r_e = 0.2 (policy: a step function, so every robot has the same probability
    ``p_first = k m dt / V_e`` of choosing the flower). The first chooser turns U into P; every
    later chooser is a conflict and sees P, whose reaction with A has ``k_second``."""
    m, dt, V_e = 1e-3, 0.01, 0.4  # V_e = 2 r_e in 1-D
    k_first = p_first * V_e / (m * dt)
    near = {"shape": "rectangle", "lower": [0.45], "upper": [0.55]}  # 10 output cells, within r_e of U
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0], "upper": [1.0], "boundary": "reflecting"},
            "motions": {"m": {"velocity": [0.0], "D_act": 1e-8}},
            "species": [{"name": "A", "motion": "m"}, {"name": "U"}, {"name": "P"}, {"name": "W"}],
            "reactions": [
                {"equation": "A + U -> A + P", "k": k_first},
                {"equation": "A + P -> A + P + W", "k": k_first * k_second},
            ],
            "initial": [
                {"species": "A", "region": near, "count": n_robots},
                {"species": "U", "region": {"shape": "rectangle", "lower": [0.49], "upper": [0.5]}, "count": 1},
            ],
            "population": {"mass": m},
            "time": {"dt": dt, "t_end": dt},
            "output": {"cells": [100]},
            "options": {"micro": {"encounter": "policy", "r_e": 0.2}},
        }
    )


@pytest.mark.parametrize("seed", [1, 2])
def test_a_conflicting_robot_fires_with_probability_k_new_over_k_chosen(seed):
    # k_new / k_chosen = 0.3: each of the ~800 conflicting robots fires A + P with probability
    # 0.3, independently (its own uniform): W ~ Binomial(conflicts, 0.3); 5 sigma.
    res = adrswarm.simulate(_crowd(0.3), model="micro", seed=seed)
    conflicts = res.attrs["conflicts"]
    w = float(res["count"].sel(species="W").values[-1])  # created products: one per firing
    assert 600 < conflicts < 1000
    mean, sigma = 0.3 * conflicts, math.sqrt(conflicts * 0.3 * 0.7)
    assert abs(w - mean) < 5 * sigma, (w, mean, sigma)


def test_the_conflict_rule_saturates_when_the_new_rate_is_higher():
    # k_new / k_chosen = 2 (p_first = 0.4, so a fresh draw would give A + P 0.8): a conflicting
    # robot can only keep the probability it already drew, so every one of them fires, as
    # documented (CONFLICT_RULE): min(1, k_new / k_chosen).
    res = adrswarm.simulate(_crowd(2.0), model="micro", seed=3)
    conflicts = res.attrs["conflicts"]
    assert conflicts > 500
    assert float(res["count"].sel(species="W").values[-1]) == conflicts
    assert "min(1, k_new / k_chosen)" in CONFLICT_RULE and "saturates" in CONFLICT_RULE


def test_the_shortcut_searches_at_the_drifted_position_even_beyond_an_open_side():
    # Robots in [0.98, 0.99] drift by v dt = 0.025 across the open side x = 1 before they search
    # (the shortcut's q~ = q + v dt): the Gaussian centred at q~ still reaches the flowers inside
    # (documented in docs/model.md 2.4), so each robot i reacts with probability
    # sum_j k m dt phi_sigma(s_j - q~_i) over the flowers within r_sim sigma; the created W count
    # is a sum of independent Bernoulli draws: mean sum p, 5 sigma of sqrt(sum p (1 - p)).
    import numpy as np

    from adrswarm.micro.run import Simulation
    from adrswarm.options import MicroOptions

    dt, D, v, m, k = 0.01, 0.005, 2.5, 1e-3, 50.0
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0], "upper": [1.0], "boundary": "open"},
            "motions": {"m": {"velocity": [v], "D_act": D}},
            "species": [{"name": "A", "motion": "m"}, {"name": "U"}, {"name": "W"}],
            "reactions": [{"equation": "A + U -> A + U + W", "k": k}],
            "initial": [
                {"species": "A", "region": {"shape": "rectangle", "lower": [0.98], "upper": [0.99]}, "count": 4000},
                {"species": "U", "region": {"shape": "rectangle", "lower": [0.99], "upper": [1.0]}, "count": 20},
            ],
            "population": {"mass": m},
            "time": {"dt": dt, "t_end": dt},
            "output": {"cells": [100]},
        }
    )
    sim = Simulation(sc, MicroOptions(encounter="shortcut"), seed=5)
    sigma = math.sqrt(2 * D * dt)
    q = sim.state.pos[:, 0] + v * dt
    assert (q > 1.0).all()  # every robot searches from beyond the open side
    r = sim.state.spos[None, :, 0] - q[:, None]
    w = np.where(np.abs(r) < 3.0 * sigma, np.exp(-(r**2) / (2 * sigma**2)), 0.0)
    p = k * m * dt / math.sqrt(2 * math.pi * sigma**2) * w.sum(axis=1)
    assert p.max() < 1 and p.sum() > 100
    sim.advance(1)
    created = int(sim.bin()[0][2].sum())
    assert abs(created - p.sum()) < 5 * math.sqrt((p * (1 - p)).sum()), (created, p.sum())


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_a_stationary_and_pair_total_above_1_stops_the_run_on_its_first_step(seed):
    # One robot A with a flower U and a robot B within r_e = 0.1, each adding 0.6 (policy, a step
    # function): bottom [0, 0.6), top [0.4, 1), total 1.2 > 1 from the first step on. The run
    # stops at t = 0 whatever u draws (a draw lands in the overlap [0.4, 0.6) with probability
    # only 0.2; five seeds all stopping at once would have probability 0.2^5 if the check
    # needed it), and reports the whole total 1.2.
    m, dt, r_e = 1e-3, 0.01, 0.1
    k = 0.6 * math.pi * r_e**2 / (m * dt)
    cell = {"shape": "rectangle", "lower": [0.5, 0.5], "upper": [0.55, 0.55]}
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": "reflecting"},
            "motions": {"m": {"velocity": [0.0, 0.0], "D_act": 1e-12}},
            "species": [{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}, {"name": "U"}, {"name": "W"}],
            "reactions": [{"equation": "A + U -> A + U + W", "k": k}, {"equation": "A + B -> A + B + W", "k": k}],
            "initial": [{"species": s, "region": cell, "count": 1} for s in ("A", "B", "U")],
            "population": {"mass": m},
            "time": {"dt": dt, "t_end": 100 * dt},
            "output": {"cells": [20, 20]},
            "options": {"micro": {"encounter": "policy", "r_e": r_e}},
        }
    )
    whole = r"at t = 0, robot 0 \(A\) has a total reaction probability of 1\.2 > 1"
    with pytest.raises(adrswarm.ScenarioError, match=whole):
        adrswarm.simulate(sc, model="micro", seed=seed)
