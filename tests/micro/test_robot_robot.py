"""Reactions between two robots (adrswarm.micro.interactions) against exact laws.

* Given the robots' positions, the pairs an actor may choose carry exactly the probabilities of
  docs/model.md 2.6 (checked against a brute-force periodic k-d tree): the pairs chosen in a run
  match the sum of those probabilities within a Poisson bound (choices of different robots are
  independent given the positions, each a Bernoulli draw, so the variance is at most the mean).
* In a well-mixed periodic box the rate is mass action, ``k x_A x_B`` per unit volume (``k x_A^2``
  for A + A), times the shortcut's captured fraction; the tolerance adds the spread of the
  probabilities over uniform positions (exact variance of the pair weights, taken as fully
  correlated over steps, an upper bound).
* Results are bit-identical on 1 and 2 threads, and the one-draw rule keeps each robot in at
  most one reaction per step (robot counts conserved by ``S + C -> C + C``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from adrswarm import Scenario, simulate
from adrswarm.micro.run import Simulation
from adrswarm.options import MicroOptions
from adrswarm.scenario import ScenarioError

BOX = {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [1.0, 1.0]}


def _box_scenario(equation, k, n_a, n_b, *, D=0.01, dt=0.01, t_end=0.5, mass=1e-3, boundary="periodic"):
    species = [{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}, {"name": "W"}]
    initial = [{"species": "A", "region": BOX, "count": n_a}]
    if n_b:
        initial.append({"species": "B", "region": BOX, "count": n_b})
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": boundary},
            "motions": {"m": {"velocity": [0.0, 0.0], "D_act": D}},
            "species": species,
            "reactions": [{"equation": equation, "k": k}],
            "initial": initial,
            "population": {"mass": mass},
            "time": {"dt": dt, "t_end": t_end},
            "output": {"cells": [2, 2]},
        }
    )


def _pair_weights(pos_a, pos_b, radius, g, same):
    """Sum over ordered pairs (a, b != a) within radius (minimum image on the unit torus) of
    exp(-g r^2) (1 for g = 0)."""
    tree = cKDTree(pos_b, boxsize=1.0)
    dist = tree.sparse_distance_matrix(cKDTree(pos_a, boxsize=1.0), radius, output_type="coo_matrix")
    keep = dist.row != dist.col if same else np.ones(dist.nnz, dtype=bool)
    r = dist.data[keep]
    if same:  # coincident pairs (distance 0) are not stored by sparse_distance_matrix
        assert len(np.unique(np.round(pos_a, 15), axis=0)) == len(pos_a)
    return float(np.sum(np.exp(-g * r**2))) if g > 0 else float(keep.sum())


def _run_steps(sim, n_steps, same):
    """Advance step by step; return (chosen pairs, sum of their probabilities at the positions
    the search used)."""
    plan, pp = sim.plan, sim.plan.pairs.arrays
    key = 0 if same else 1
    coef = float(pp.coef[0])
    r2, g = float(pp.r2[key]), float(pp.g[key])
    chosen, expected = 0, 0.0
    for _ in range(n_steps):
        before = sim.bin()[0][2].sum() + sim.state.conflicts
        sim.advance(1)
        st = sim.state
        a = st.pos[st.spc == 0]
        b = a if same else st.pos[st.spc == 1]
        expected += coef * _pair_weights(a, b, math.sqrt(r2), g, same)
        chosen += int(sim.bin()[0][2].sum() + st.conflicts - before)
    assert plan.pairs is not None
    return chosen, expected


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
@pytest.mark.parametrize("equation", ["A + B -> A + B + W", "A + A -> A + A + W"])
def test_pairs_chosen_with_exact_probabilities_and_mass_action(encounter, equation):
    same = equation.startswith("A + A")
    n_a, n_b = (12000, 0) if same else (10000, 10000)
    k, m, dt, n_steps = 1.25, 1e-3, 0.01, 25
    # The shortcut's radius is 3 s = 3 sqrt(2) sigma: a smaller D keeps its pairs as few as the policy's.
    D = 0.0025 if encounter == "shortcut" else 0.01
    sc = _box_scenario(equation, k, n_a, n_b, D=D, dt=dt, t_end=n_steps * dt, mass=m)
    options = MicroOptions(encounter=encounter, r_e=0.02)
    sim = Simulation(sc, options, seed=11)
    chosen, expected = _run_steps(sim, n_steps, same)
    # Given the positions: a sum of independent Bernoulli draws, variance <= mean.
    assert abs(chosen - expected) <= 4.0 * math.sqrt(expected), (chosen, expected)

    # Mass action: events per step k x_A x_B V / m = k m N_A N_B / V (N_A (N_A - 1) for A + A:
    # ordered pairs of distinct robots), times the shortcut's captured fraction.
    pairs = n_a * (n_a - 1) if same else n_a * n_b
    pp = sim.plan.pairs.arrays
    key = 0 if same else 1
    if encounter == "policy":
        mean_w, mean_w2 = math.pi * pp.r2[key], math.pi * pp.r2[key]  # uniform on the unit torus
    else:
        s2 = 1.0 / (2.0 * pp.g[key])
        mean_w = 2.0 * math.pi * s2 * (1.0 - math.exp(-pp.r2[key] / (2.0 * s2)))
        mean_w2 = math.pi * s2 * (1.0 - math.exp(-pp.r2[key] / s2))
        assert mean_w * pp.coef[0] == pytest.approx(k * m * dt * sim.plan.captured, rel=1e-12)
    law = n_steps * pairs * pp.coef[0] * mean_w
    if encounter == "policy":
        assert law == pytest.approx(n_steps * k * m * pairs * dt, rel=1e-12)
    # Weights of ordered pairs are uncorrelated on the torus (each pair of A + A counts twice).
    spread = n_steps * pp.coef[0] * math.sqrt((2.0 if same else 1.0) * pairs * mean_w2)
    assert abs(chosen - law) <= 4.0 * (math.sqrt(law) + spread), (chosen, law, spread)


def _recruitment(n_s=16000, n_c=8000, k=2.0, boundary="periodic", t_end=0.2):
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "boundary": boundary},
            "motions": {"m": {"velocity": [0.1, 0.0], "D_act": 0.01}},
            "species": [{"name": "S", "motion": "m"}, {"name": "C", "motion": "m"}],
            "reactions": [{"equation": "S + C -> C + C", "k": k}],
            "initial": [
                {"species": "S", "region": BOX, "count": n_s},
                {
                    "species": "C",
                    "region": {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [0.5, 1.0]},
                    "count": n_c,
                },
            ],
            "population": {"mass": 1.0 / (n_s + n_c)},
            "time": {"dt": 0.01, "t_end": t_end, "output_every": t_end / 2},
            "output": {"cells": [4, 4]},
        }
    )


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_results_do_not_depend_on_threads(encounter):
    sc = _recruitment()
    runs = [simulate(sc, model="micro", seed=3, encounter=encounter, threads=t, chunk=1000) for t in (1, 2)]
    assert runs[0].attrs["conflicts"] == runs[1].attrs["conflicts"]
    np.testing.assert_array_equal(runs[0]["concentration"].values, runs[1]["concentration"].values)
    count = runs[0]["count"].values
    assert count[-1, 1] > count[0, 1]  # recruits were made
    np.testing.assert_array_equal(count.sum(axis=1), 24000)  # each recruit is one robot changing task


def test_plan_outcomes_and_errors():
    sim = Simulation(_recruitment(n_s=10, n_c=10, k=0.01), MicroOptions(encounter="policy"), seed=1)
    pp = sim.plan.pairs.arrays
    assert sim.plan.outcome.new_mobile[0] == 1 and sim.plan.outcome.new_partner[0] == 1  # S -> C, C stays C
    assert sim.plan.pairs.listed.tolist() == [False, True] and pp.radius[0] > 0 and pp.radius[1] == 0
    with pytest.raises(ScenarioError, match=r"c_d dt = k m dt / V_e = .* > 1.*use r_e >="):
        Simulation(_recruitment(n_s=10, n_c=10, k=1e6), MicroOptions(encounter="policy"), seed=1)
    with pytest.raises(ScenarioError, match=r"P = k m dt / \(2 pi s\^2\)"):
        Simulation(_recruitment(n_s=10, n_c=10, k=1e6), MicroOptions(encounter="shortcut"), seed=1)
    consumed = _box_scenario("A + B -> A", 1.0, 5, 5)
    plan = Simulation(consumed, MicroOptions(), seed=1).plan
    assert plan.outcome.new_mobile[0] == 0 and plan.outcome.new_partner[0] == -1


def test_macro_models_solve_the_logistic_recruitment():
    """S + C -> C + C well mixed: C(t) = N / (1 + (N / C0 - 1) exp(-k x t)) with N = S + C the
    mass, x = 1 its concentration; N and C0 are each method's own initial masses (SPH's particles
    sample the uniform field's mass to about 2 %, the concentrations exactly)."""
    sc = _recruitment().replace(
        initial=[
            {"species": "S", "region": BOX, "concentration": 0.8},
            {"species": "C", "region": BOX, "concentration": 0.2},
        ],
        population={"n_robots": 1000},
        time={"dt": 0.01, "t_end": 1.0, "output_every": 0.5},
        motions={"m": {"velocity": [0.0, 0.0], "D_act": 0.01}},
    )
    t = sc.output_times()
    for opts in ({"method": "fv"}, {"method": "sph", "integrator": "rk4"}):
        r = simulate(sc, model="macro", **opts)
        mass = r["mass"].values
        n, c0 = mass[0].sum(), mass[0, 1]
        logistic = n / (1.0 + (n / c0 - 1.0) * np.exp(-2.0 * 1.0 * t))  # k = 2, S + C = 1 everywhere
        np.testing.assert_allclose(mass[:, 1], logistic, rtol=1e-6)


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_micro_and_macro_agree_on_recruitment(encounter):
    """Carriers start in the left half and drift right through searchers: the carriers made by
    t agree with the FV macro model within 4 Poisson standard errors of the micro count (each
    recruitment is a rare event of one pair in one step), the shortcut's under-reaction by its
    captured fraction taken out."""
    sc = _recruitment(n_s=24000, n_c=12000, k=1.0, t_end=0.6).replace(output={"cells": [8, 8]})
    micro = simulate(sc, model="micro", seed=5, encounter=encounter)
    macro = simulate(sc, model="macro")
    n_robots = 36000
    made_micro = micro["count"].values[:, 1] - 12000
    made_macro = (macro["mass"].values[:, 1] - macro["mass"].values[0, 1]) * n_robots
    captured = micro.attrs["captured_gaussian_fraction"]
    assert made_micro[-1] > 1000
    np.testing.assert_array_less(np.abs(made_micro / captured - made_macro), 4.0 * np.sqrt(made_macro) + 1e-9)


def test_resources_count_the_robot_cell_list():
    from adrswarm.resources import BYTES_PER_PAIR_ROBOT, estimate

    sc = _recruitment(n_s=300, n_c=200)
    est = estimate(sc, "micro", MicroOptions())
    assert est.memory["robot cell list"] == 500 * BYTES_PER_PAIR_ROBOT
    sim = Simulation(sc, MicroOptions(), seed=1)
    pair_bytes = sum(a.nbytes for a in sim.pairs[1] if isinstance(a, np.ndarray) and a.shape[0] in (500,))
    assert pair_bytes <= est.memory["robot cell list"]
    sc_without = _box_scenario("A + W -> A", 1.0, 10, 10)
    assert "robot cell list" not in estimate(sc_without, "micro", MicroOptions()).memory


def test_a_resumed_state_continues_the_same_run():
    """Pair scratch is rebuilt every step, so a Simulation rebuilt from a saved state (what a
    checkpoint resume does) continues bit for bit."""
    import copy

    sc = _recruitment(n_s=2000, n_c=1000)
    straight = Simulation(sc, MicroOptions(), seed=9)
    straight.advance(20)
    first = Simulation(sc, MicroOptions(), seed=9)
    first.advance(10)
    second = Simulation(sc, MicroOptions(), seed=9, state=copy.deepcopy(first.state))
    second.advance(10)
    np.testing.assert_array_equal(second.state.pos, straight.state.pos)
    np.testing.assert_array_equal(second.state.spc, straight.state.spc)
    assert second.state.conflicts == straight.state.conflicts
    assert (straight.state.spc == 1).sum() > 1000


def test_a_robot_pair_with_a_variable_rate_is_refused_before_work():
    """The pair kernel reads a constant k: an expression there is refused, naming the reaction."""
    from adrswarm import simulate
    from adrswarm.scenario import ScenarioError
    from box_scenarios import box_scenario

    sc = box_scenario(
        species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}], reactions=[("A + B -> B + B", "1 + x")]
    )
    with pytest.raises(ScenarioError, match=r"reactions\[0\].*between two robots.*only constant k"):
        simulate(sc, model="micro", seed=1)
