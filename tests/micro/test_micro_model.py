"""The micro-continuous model against exact laws (model.md section 2).

Stochastic tolerances are 5 standard errors derived from the sample size, stated where used.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

import adrswarm
from adrswarm import Scenario, ScenarioError
from adrswarm.micro.plan import captured_fraction
from adrswarm.micro.run import Simulation
from adrswarm.options import MicroOptions
from adrswarm.scenarios import pollination


def scenario(
    *,
    velocity=(0.0, 0.0),
    D=0.01,
    boundary="open",
    size=1.0,
    robots=1000,
    start=None,
    reactions=(),
    statics=(),
    mass=None,
    dt=0.01,
    t_end=0.5,
    cells=10,
    output_every=0.1,
    extra_species=(),
):
    """A 2-D box with mobile A (plus ``extra_species``) and optional stationary species.

    start : (lower, upper) of the region the robots start in (default: the whole box);
    statics : ((name, count), ...) spread uniformly over the whole box.
    """
    lo, hi = start or ((0.0, 0.0), (size, size))
    box = {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [size, size]}
    initial = [
        {"species": "A", "region": {"shape": "rectangle", "lower": list(lo), "upper": list(hi)}, "count": robots}
    ]
    initial += [{"species": name, "region": box, "count": n} for name, n in statics]
    species = [{"name": "A", "motion": "m"}] + [{"name": n, "motion": "m"} for n in extra_species]
    species += [{"name": n} for n, _ in statics]
    names = {n for eq, _ in reactions for side in eq.split("->") for n in side.replace("+", " ").split()}
    species += [{"name": n} for n in sorted(names - {s["name"] for s in species}) if n != "0"]
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [size, size], "boundary": boundary},
            "motions": {"m": {"velocity": list(velocity), "D_act": D}},
            "species": species,
            "reactions": [{"equation": eq, "k": k} for eq, k in reactions],
            "initial": initial,
            "population": {"mass": mass or 1.0 / robots},
            "time": {"dt": dt, "t_end": t_end, "output_every": output_every},
            "output": {"cells": [cells, cells]},
        }
    )


def run_steps(sc, n, seed=1, **options):
    sim = Simulation(sc, MicroOptions(**options), seed)
    start = sim.state.pos.copy()
    sim.advance(n)
    return sim, start


# --------------------------------------------------------------------------- motion
def test_displacement_mean_and_covariance():
    """After n steps of a uniform field, displacement ~ N(v t, 2 D t I)."""
    n_rob, D, dt, n = 20_000, 0.02, 0.01, 50
    sc = scenario(velocity=(0.3, -0.2), D=D, size=100.0, robots=n_rob, start=((48, 48), (50, 50)), cells=50)
    sim, start = run_steps(sc, n)
    disp = sim.state.pos - start
    t = n * dt
    var = 2 * D * t
    # mean: 5 standard errors sqrt(var / N) per axis
    assert np.abs(disp.mean(axis=0) - np.array([0.3, -0.2]) * t).max() < 5 * math.sqrt(var / n_rob)
    cov = np.cov(disp.T)
    # sample variance of a normal has standard error var sqrt(2 / (N - 1)); covariance var / sqrt(N)
    assert np.abs(np.diag(cov) - var).max() < 5 * var * math.sqrt(2 / (n_rob - 1))
    assert abs(cov[0, 1]) < 5 * var / math.sqrt(n_rob)


def test_spatially_varying_field_follows_the_expression():
    """v = (0.5 y, 0): x moves by 0.5 y t on average (y only diffuses)."""
    n_rob, D, dt, n = 20_000, 0.01, 0.01, 40
    sc = scenario(velocity=("0.5 * y", "0"), D=D, size=100.0, robots=n_rob, start=((40, 20), (60, 80)), cells=50)
    sim, start = run_steps(sc, n)
    t = n * dt
    # E[x_t - x_0 | path] = 0.5 dt sum_k y_k, and E[y_k] = y_0 exactly (driftless y)
    resid = sim.state.pos[:, 0] - start[:, 0] - 0.5 * t * start[:, 1]
    assert abs(resid.mean()) < 5 * resid.std() / math.sqrt(n_rob)


@pytest.mark.parametrize("boundary", ["reflecting", "periodic"])
def test_closed_boundaries_keep_every_element_inside(boundary):
    sc = scenario(velocity=(3.0, -2.0), D=0.05, boundary=boundary, robots=3000, t_end=1.0)
    res = adrswarm.simulate(sc, model="micro", seed=3)
    assert np.all(res["count"].sel(species="A").values == 3000)
    assert np.all(res["left"].values == 0)
    np.testing.assert_allclose(res["mass"].sel(species="A"), 3000 * sc.mass, rtol=1e-12)
    sim, _ = run_steps(sc, 100, seed=3)
    assert np.all((sim.state.pos >= 0.0) & (sim.state.pos < 1.0))


def test_open_boundary_counts_who_left():
    sc = scenario(velocity=(2.0, 0.0), D=0.01, robots=2000, t_end=1.0)
    res = adrswarm.simulate(sc, model="micro", seed=4)
    inside = res["count"].sel(species="A").values
    left = res["count_left"].sel(species="A").values
    assert np.all(inside + left == 2000)
    np.testing.assert_allclose(res["left"].sel(species="A").values, left * sc.mass, rtol=1e-15)
    assert inside[0] == 2000 and inside[-1] == 0  # all flew out at 2 length units / time
    np.testing.assert_allclose(res["mass"].sel(species="A"), inside * sc.mass)
    total = res["concentration"].sum(("x", "y")) * sc.grid.cell_volume
    np.testing.assert_allclose(total, res["mass"], rtol=1e-12)


# --------------------------------------------------------------------------- reactions
def test_unimolecular_decay_follows_exp_minus_kt():
    """A -> B (robot) and U -> V (stationary): survival exp(-k t) per element (binomial 5 sigma)."""
    k_a, k_u = 1.5, 0.7
    sc = scenario(
        robots=20_000,
        statics=(("U", 20_000),),
        reactions=(("A -> B", k_a), ("U -> V", k_u)),
        extra_species=("B",),
        t_end=1.0,
        boundary="reflecting",
    )
    res = adrswarm.simulate(sc, model="micro", seed=5)
    t = res["time"].values
    for name, other, k in (("A", "B", k_a), ("U", "V", k_u)):
        frac = res["count"].sel(species=name).values / 20_000
        p = np.exp(-k * t)
        assert np.all(np.abs(frac - p) <= 5 * np.sqrt(p * (1 - p) / 20_000) + 1e-12)
        total = res["count"].sel(species=name).values + res["count"].sel(species=other).values
        assert np.all(total == 20_000)


ENCOUNTER_CASES = [("policy", 3.0, 1.0), ("shortcut", 3.0, 1 - 0.011109), ("shortcut", 2.0, 1 - math.exp(-2))]


@pytest.mark.parametrize("encounter, r_sim, fraction", ENCOUNTER_CASES)
def test_encounters_give_the_mass_action_rate(encounter, r_sim, fraction):
    """A + U -> A + U + W in a periodic box of uniform stationary U: E[W] = f k x_U dt N n.

    f = 1 for the policy, the captured Gaussian fraction for the shortcut (0.865 at 2 sigma).
    W counts reaction events (robots and flowers keep their species); events are nearly
    independent Bernoulli draws, so the count has standard deviation sqrt(E[W]).
    """
    n_rob, n_u, dt, n = 5000, 20_000, 0.01, 50
    mass = 1e-3
    x_u = mass * n_u  # [mass / area] in the unit box
    k = 0.2 / (x_u * dt)  # k x_U dt = 0.2 per robot-step
    sc = scenario(
        D=0.005,
        boundary="periodic",
        robots=n_rob,
        statics=(("U", n_u),),
        mass=mass,
        dt=dt,
        t_end=n * dt,
        reactions=(("A + U -> A + U + W", k),),
    )
    res = adrswarm.simulate(sc, model="micro", seed=6, encounter=encounter, r_sim=r_sim)
    assert res.attrs["captured_gaussian_fraction"] == pytest.approx(fraction, abs=1e-6)
    assert fraction == pytest.approx(captured_fraction(r_sim, 2) if encounter == "shortcut" else 1.0)
    events = int(res["count"].sel(species="W").values[-1])
    expected = fraction * k * x_u * dt * n_rob * n
    assert abs(events - expected) < 5 * math.sqrt(expected)
    assert np.all(res["count"].sel(species="U").values == n_u)


@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_switching_reaction_conserves_elements(encounter):
    """A + U -> B + P: robots switch and flowers turn over; A + B and U + P stay constant."""
    sc = scenario(
        D=0.005,
        boundary="reflecting",
        robots=3000,
        statics=(("U", 20_000),),
        mass=1e-3,
        reactions=(("A + U -> B + P", 1.0), ("B + U -> B + P", 1.0)),
        extra_species=("B",),
    )
    res = adrswarm.simulate(sc, model="micro", seed=7, encounter=encounter)
    c = res["count"]
    assert np.all(c.sel(species="A") + c.sel(species="B") == 3000)
    assert np.all(c.sel(species="U") + c.sel(species="P") == 20_000)
    assert int(c.sel(species="P")[-1]) > 0 and int(c.sel(species="B")[-1]) > 0


def test_bad_encounter_settings_are_refused_before_work():
    sc = scenario(robots=100, statics=(("U", 100),), reactions=(("A + U -> A + U", 1e6),), mass=0.01)
    with pytest.raises(ScenarioError, match=r"reactions\[0\].*c_d dt = .*r_e >="):
        adrswarm.simulate(sc, model="micro", seed=1, encounter="policy")
    with pytest.raises(ScenarioError, match=r"reactions\[0\].*P = k m dt.*reduce time.dt"):
        adrswarm.simulate(sc, model="micro", seed=1, encounter="shortcut")
    with pytest.raises(ScenarioError, match="r_sim"):
        adrswarm.simulate(sc, model="micro", seed=1, r_sim=0.0)
    still = scenario(D=0.0, robots=100, statics=(("U", 100),), reactions=(("A + U -> A + U", 1.0),))
    with pytest.raises(ScenarioError, match="D = 0.*policy"):
        adrswarm.simulate(still, model="micro", seed=1)
    robots = scenario(robots=100, extra_species=("B",), reactions=(("A + B -> B + B", 1e6),), mass=0.01)
    with pytest.raises(ScenarioError, match=r"'A \+ B -> B \+ B'.*two robots at distance 0"):
        adrswarm.simulate(robots, model="micro", seed=1)


def test_a_too_coarse_step_is_an_error_not_a_clip():
    """Many reactants at once push the step's total probability above 1."""
    sc = scenario(
        D=0.005,
        boundary="periodic",
        robots=200,
        statics=(("U", 100_000),),
        mass=1e-3,
        reactions=(("A + U -> A + U + W", 3.0),),
        t_end=0.05,
    )
    with pytest.raises(ScenarioError, match="total reaction probability .* > 1"):
        adrswarm.simulate(sc, model="micro", seed=1, encounter="policy")


# --------------------------------------------------------------------------- reproducibility
def small_pollination(n_robots=25_000, t_end=0.6):
    # The hive just left of the first row, so robots meet flowers within the short run.
    return pollination(
        "par1",
        n_robots=n_robots,
        flowers_per_plant=2000,
        t_end=t_end,
        hive=((4.0, 7.0), (6.0, 10.0)),
        row_x=(7.0, 11.0, 31.0, 43.0),
        row_cultivars=(2, 1, 2, 1),
    )


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_same_seed_is_bit_identical_on_1_and_2_threads_and_any_chunking():
    sc = small_pollination()
    one = adrswarm.simulate(sc, model="micro", seed=11, threads=1)
    two = adrswarm.simulate(sc, model="micro", seed=11, threads=2, chunk=1000)
    assert int(one["count"].sel(species="P1")[-1]) > 0  # the run exercised pollination
    for var in ("concentration", "count", "left"):
        np.testing.assert_array_equal(one[var].values, two[var].values)
    other = adrswarm.simulate(sc, model="micro", seed=12, threads=2)
    assert not np.array_equal(one["count"].values, other["count"].values)


def test_checkpoint_and_resume_reach_the_uninterrupted_result(tmp_path, monkeypatch, interrupt_after):
    from adrswarm.micro import run as simulator

    original = simulator._Interrupt
    sc = small_pollination(n_robots=3000, t_end=0.3)
    whole = adrswarm.simulate(sc, model="micro", seed=21)
    ckpt = tmp_path / "run.ckpt.npz"

    interrupt_after(2)
    monkeypatch.setattr(simulator, "_ROBOT_STEPS_PER_CALL", 3000 * 20)
    with pytest.raises(simulator.RunInterrupted) as info:
        adrswarm.simulate(sc, model="micro", seed=21, checkpoint=ckpt, checkpoint_every=35)
    partial = info.value.result
    assert 0 < partial.sizes["time"] < whole.sizes["time"]
    np.testing.assert_array_equal(partial["count"].values, whole["count"].values[: partial.sizes["time"]])
    monkeypatch.setattr(simulator, "_Interrupt", original)
    resumed = adrswarm.simulate(sc, model="micro", seed=21, checkpoint=ckpt, checkpoint_every=35, resume=True)
    for var in ("concentration", "count", "left"):
        np.testing.assert_array_equal(resumed[var].values, whole[var].values)
    with pytest.raises(ValueError, match="another seed"):
        adrswarm.simulate(sc, model="micro", seed=22, checkpoint=ckpt, resume=True)


@pytest.mark.slow
def test_pollination_par1_conserves_robot_mass_and_flowers_per_cell():
    """Par 1, 1e4 robots, the whole flight: robot mass 6 (inside + left) and U_k + P_k per cell."""
    sc = pollination("par1", n_robots=10_000, output_every=0.5)
    res = adrswarm.simulate(sc, model="micro", seed=2011)
    robots = ["B0", "B1", "B2", "B3"]
    inside = res["mass"].sel(species=robots).sum("species").values
    left = res["left"].sel(species=robots).sum("species").values
    np.testing.assert_allclose(inside + left, 6.0, rtol=1e-12)
    conc = res["concentration"]
    for k in ("1", "2"):
        flowers = (conc.sel(species=f"U{k}") + conc.sel(species=f"P{k}")).values
        np.testing.assert_allclose(flowers, np.broadcast_to(flowers[0], flowers.shape), rtol=1e-12)
    assert float(res["mass"].sel(species="P1")[-1]) > 0 and float(res["mass"].sel(species="P2")[-1]) > 0
    assert res.attrs["captured_gaussian_fraction"] == pytest.approx(1 - 0.011109, abs=1e-6)


@pytest.mark.parametrize("dim", [1, 3])
@pytest.mark.parametrize("encounter", ["policy", "shortcut"])
def test_mass_action_rate_in_1d_and_3d(dim, encounter):
    """As in 2-D: E[W] = f k x_U dt N n, f the chi_d fraction within r_sim (shortcut) or 1."""
    n_rob, n_u, dt, n, mass = 2000, 5000, 0.01, 40, 1e-3
    D = 0.002 if dim == 1 else 0.125  # a few reactants within sigma in either dimension
    box = {"shape": "rectangle", "lower": [0.0] * dim, "upper": [1.0] * dim}
    x_u = mass * n_u
    k = 0.2 / (x_u * dt)
    sc = Scenario.from_dict(
        {
            "domain": {"lower": [0.0] * dim, "upper": [1.0] * dim, "boundary": "periodic"},
            "motions": {"m": {"velocity": [0.1] * dim, "D_act": D}},
            "species": [{"name": "A", "motion": "m"}, {"name": "U"}, {"name": "W"}],
            "reactions": [{"equation": "A + U -> A + U + W", "k": k}],
            "initial": [{"species": "A", "region": box, "count": n_rob}, {"species": "U", "region": box, "count": n_u}],
            "population": {"mass": mass},
            "time": {"dt": dt, "t_end": n * dt},
            "output": {"cells": [4] * dim},
        }
    )
    res = adrswarm.simulate(sc, model="micro", seed=8, encounter=encounter)
    fraction = captured_fraction(3.0, dim) if encounter == "shortcut" else 1.0
    expected = fraction * 0.2 * n_rob * n
    events = int(res["count"].sel(species="W").values[-1])
    assert abs(events - expected) < 5 * math.sqrt(expected)  # Poisson count, 5 sigma


def test_sigterm_stops_like_ctrl_c_with_the_partial_result_and_a_checkpoint(tmp_path, monkeypatch):
    import os
    import signal

    from adrswarm.micro import run as simulator

    sc = small_pollination(n_robots=3000, t_end=0.3)
    whole = adrswarm.simulate(sc, model="micro", seed=21)
    ckpt = tmp_path / "run.ckpt.npz"
    advance = simulator.Simulation.advance
    calls = []

    def advance_then_terminate(self, n_steps):
        advance(self, n_steps)
        calls.append(n_steps)
        if len(calls) == 3:  # what a batch scheduler sends, while the run's handler is installed
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(simulator.Simulation, "advance", advance_then_terminate)
    monkeypatch.setattr(simulator, "_ROBOT_STEPS_PER_CALL", 3000 * 20)
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(simulator.RunInterrupted) as info:
        adrswarm.simulate(sc, model="micro", seed=21, checkpoint=ckpt)
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is put back
    partial = info.value.result
    assert partial.attrs["complete"] == 0 and 0 < partial.sizes["time"] < whole.sizes["time"]
    np.testing.assert_array_equal(partial["count"].values, whole["count"].values[: partial.sizes["time"]])
    assert ckpt.exists()
    monkeypatch.setattr(simulator.Simulation, "advance", advance)
    resumed = adrswarm.simulate(sc, model="micro", seed=21, checkpoint=ckpt, resume=True)
    np.testing.assert_array_equal(resumed["count"].values, whole["count"].values)


@pytest.mark.parametrize(
    "time, bad",
    [
        ({"dt": 0.002, "t_end": 0.3, "output_every": 0.1011}, "0.1011"),  # every output off the step grid
        ({"dt": 0.002, "t_end": 0.3, "output_times": [0.0, 0.1, 0.1011]}, "0.1011"),
    ],
)
def test_output_times_off_the_step_grid_are_refused_before_any_work(time, bad):
    # (t_end itself must already be a whole number of steps: the scenario refuses it)
    sc = pollination("par1", n_robots=10_000, flowers_per_plant=10).replace(time=time)
    problems = adrswarm.micro.run.check(sc, MicroOptions())
    assert len(problems) == 1 and f"output time {bad} is not a multiple of time.dt = 0.002" in problems[0]
    below = math.floor(float(bad) / 0.002) * 0.002
    assert f"use {below:.10g} or {below + 0.002:.10g}" in problems[0]
    with pytest.raises(ScenarioError, match="not a multiple of time.dt"):
        adrswarm.simulate(sc, model="micro", seed=1)
    # whole numbers of steps, as floating point gives them (0.1 / 0.002 = 50.000000000000007), pass
    assert (
        adrswarm.micro.run.check(sc.replace(time={"dt": 0.002, "t_end": 0.3, "output_every": 0.1}), MicroOptions())
        == []
    )


@pytest.mark.parametrize("r_sim", [1e-300, 0.5, 0.0])
def test_a_shortcut_radius_that_cannot_resolve_the_gaussian_is_refused(r_sim):
    # r_sim = 1e-300 used to remove every encounter silently (B1 = 0 against 4.97)
    sc = pollination("par1", n_robots=100, flowers_per_plant=10)
    with pytest.raises(ScenarioError, match=r"options.micro.r_sim must be >= 1, got"):
        sc.replace(options={"micro": {"r_sim": r_sim}})
    with pytest.raises(ValueError, match="greater than or equal to 1"):
        MicroOptions(r_sim=r_sim)
    assert MicroOptions(r_sim=1.0).r_sim == 1.0
