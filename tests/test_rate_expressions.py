"""Rate constants that depend on position and time: parsing, validation, and every model
against exact solutions (docs/model.md 1.1).

The exact laws: ``A -> 0`` with ``k(x)`` and no motion gives ``c(x, t) = c0 exp(-k(x) t)``;
with ``k(t)``, ``c(t) = c0 exp(-int_0^t k)``. Micro tolerances are binomial standard errors
of the robot counts; macro tolerances the discretisation error of the scheme.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrswarm import ScenarioError, simulate
from adrswarm.expression import Expression, ExpressionError
from adrswarm.micro.run import Simulation
from adrswarm.options.micro import MicroOptions
from box_scenarios import box_scenario


# --------------------------------------------------------------------------- expressions
def test_comparisons_are_steps_of_one_and_zero():
    e = Expression.parse("2.0 * (y < 20)")
    assert e(np.array([[0.0, 10.0], [0.0, 20.0], [0.0, 30.0]])).tolist() == [2.0, 0.0, 0.0]
    chain = Expression.parse("0 < x <= 1")  # a chain holds where every link holds
    assert chain(np.array([[0.0], [0.5], [1.0], [1.5]])).tolist() == [0.0, 1.0, 1.0, 0.0]
    assert Expression.parse("t >= 2")(np.zeros((1, 1)), 2.0).tolist() == [1.0]
    assert Expression.parse("3 > 2").constant == 1.0  # folded
    assert Expression.parse("x < 1").derivative("x").constant == 0.0
    for text in ("x == 1", "x != 1", "x < 1 and y < 1", "x is 1"):
        with pytest.raises(ExpressionError, match="not allowed"):
            Expression.parse(text)


def test_comparison_programs_match_numpy():
    from adrswarm.expression import BlockProgram
    from adrswarm.interpreter import eval_block, eval_program

    exprs = [Expression.parse(s) for s in ("2 * (x < 0.5) + (y >= x)", "(0.2 < x < 0.7) * t", "x > y")]
    pts = np.random.default_rng(0).uniform(0, 1, (50, 2))
    pts[0] = [0.5, 0.5]  # on the step: < and >= must agree with numpy
    prog = BlockProgram.build(exprs)
    regs = np.zeros((prog.n_rows, len(pts)))
    regs[:2] = pts.T
    for k, e in enumerate(exprs):
        eval_block(prog.code, prog.start[k], prog.start[k + 1], prog.consts, 0.3, regs, len(pts))
        ops, args, consts = e.program()
        stack = np.zeros(len(ops) + 1)
        point = np.array([eval_program(ops, args, consts, q, 0.3, stack) for q in pts])
        np.testing.assert_array_equal(regs[3 + k], e(pts, 0.3))
        np.testing.assert_array_equal(point, e(pts, 0.3))


# --------------------------------------------------------------------------- validation
def _decay(k, dim=1, t_end=1.0, dt=0.01, cells=10, **extra):
    """A -> 0 with rate k on the unit box, A stationary robots (D = 0, v = 0)."""
    return box_scenario(
        dim=dim,
        reactions=[("A -> 0", k)],
        motions={"m": {"velocity": [0.0] * dim, "D_act": 0.0}},
        time={"dt": dt, "t_end": t_end, "output_every": t_end / 2},
        output={"cells": [cells] * dim},
        **extra,
    )


@pytest.mark.parametrize(
    "k, message",
    [
        (
            "1 - 2 * x",
            r"reactions\[0\]\.k = '1 - 2 \* x' must be >= 0 everywhere in the domain \[0\.0\] \.\. "
            r"\[1\.0\] during the run \[0, 1\.0\], but is -0\.0078125 at \(x\) = \(0\.50390625\), t = 0",
        ),
        ("1 / x", r"reactions\[0\]\.k = '1 / x' must be finite everywhere .* but is inf at \(x\) = \(0\.0\), t = 0"),
        ("y", r"reactions\[0\]\.k = 'y' uses y, not a coordinate of a 1-D domain"),
        ("sin(", r"reactions\[0\]\.k: cannot parse"),
        (
            "0.5 - t",
            r"reactions\[0\]\.k = '0\.5 - t' must be >= 0 .* but is -0\.00\d+ at \(x\) = \(0\.0\), "
            r"t = 0\.50\d+",
        ),
        ("-1", r"reactions\[0\]\.k = '-1' must be >= 0, got -1"),
    ],
)
def test_bad_rate_expressions_are_refused_naming_the_field(k, message):
    with pytest.raises(ScenarioError, match=message):
        _decay(k)


def test_numbers_stay_numbers_and_expressions_round_trip(tmp_path):
    from adrswarm import load_scenario

    sc = _decay("1 + 2 * x")
    assert sc.network.k_expr[0].text == "1 + 2 * x" and sc.rate_bounds == (3.0,) and sc.network.k[0] == 3.0
    path = tmp_path / "s.toml"
    sc.to_toml(path)
    assert load_scenario(path) == sc and 'k = "1 + 2 * x"' in path.read_text()
    const = _decay(1.5)
    assert const.reactions[0].k == 1.5 and const.network.k_expr == (None,)
    assert _decay("1.5").network.k_expr == (None,)  # an expression that is a number is that number


# --------------------------------------------------------------------------- well-mixed
def test_wellmixed_follows_a_time_schedule_and_refuses_position():
    # k(t) = 2 for t >= 0.5: c = exp(-2 max(0, t - 0.5)); k(t) = 1 + sin(3t): c = exp(-(t + (1 - cos 3t) / 3))
    for k, integral in [
        ("2 * (t >= 0.5)", lambda t: 2 * np.maximum(0.0, t - 0.5)),
        ("1 + sin(3 * t)", lambda t: t + (1 - np.cos(3 * t)) / 3),
    ]:
        r = simulate(_decay(k, dim=2, t_end=1.0), model="wellmixed")
        t = r["time"].values
        np.testing.assert_allclose(r["mass"].sel(species="A").values, np.exp(-integral(t)), rtol=1e-5)
    with pytest.raises(
        ScenarioError,
        match=r"reactions\[0\]\.k = '1 \+ x' depends on position \(x\); the "
        "well-mixed model has no positions",
    ):
        simulate(_decay("1 + x", dim=2), model="wellmixed")


# --------------------------------------------------------------------------- macro
def _cell_mean_decay(k0, k1, t, edges):
    """Exact mean of exp(-(k0 + k1 x) t) over each cell [a, b] of ``edges``."""
    a, b = edges[:-1], edges[1:]
    return (np.exp(-(k0 + k1 * a) * t) - np.exp(-(k0 + k1 * b) * t)) / (k1 * t * (b - a))


@pytest.mark.parametrize("scheme", ["comoving", "flux"])
def test_macro_fv_position_dependent_decay(scheme):
    # k(x) = 1 + 2 x on 10 output cells refined 4 times: each fine cell decays at its centre's k,
    # so the output mean differs from the exact one by the midpoint rule, h^2 / 24 max|f''|
    sc = _decay("1 + 2 * x", cells=10).with_options("macro", fv={"refine": 4, "advection": scheme})
    r = simulate(sc, model="macro")
    h = 0.1 / 4
    for t in r["time"].values[1:]:
        got = r["concentration"].sel(species="A", time=t).values
        exact = _cell_mean_decay(1.0, 2.0, t, np.linspace(0, 1, 11))
        bound = h**2 / 24 * (2 * t) ** 2 * np.exp(-t) + 1e-7
        assert np.max(np.abs(got - exact)) <= bound, (t, np.max(np.abs(got - exact)), bound)


@pytest.mark.parametrize("scheme", ["comoving", "flux"])
def test_macro_fv_time_schedule(scheme):
    # k(t) = 1 + sin(3 t): every cell decays as exp(-(t + (1 - cos 3t) / 3)); RK4 in time, dt = 0.01
    sc = _decay("1 + sin(3 * t)", dim=2, cells=4).with_options("macro", fv={"refine": 1, "advection": scheme})
    r = simulate(sc, model="macro")
    t = r["time"].values
    exact = np.exp(-(t + (1 - np.cos(3 * t)) / 3))
    np.testing.assert_allclose(r["mass"].sel(species="A").values, exact, rtol=1e-6)


def test_macro_fv_moving_robots_meet_a_position_dependent_rate():
    # robots carried at v = 1 through k(x) = 2 (x < 0.5), D = 0: a robot starting at x0 has met the
    # rate for t_in = clip(0.5 - x0, 0, t) seconds, so the A mass is the integral of exp(-2 t_in)
    sc = box_scenario(
        dim=1,
        reactions=[("A -> 0", "2 * (x < 0.5)")],
        motions={"m": {"velocity": [1.0], "D_act": 0.0}},
        domain={"lower": [0.0], "upper": [2.0], "boundary": "open"},
        initial=[
            {"species": "A", "region": {"shape": "rectangle", "lower": [0.0], "upper": [0.5]}, "concentration": 1.0}
        ],
        time={"dt": 0.01, "t_end": 0.5, "output_every": 0.25},
        output={"cells": [40]},
    ).with_options("macro", fv={"refine": 4})
    r = simulate(sc, model="macro")
    for t in r["time"].values:
        x0 = np.linspace(0, 0.5, 200001)
        exact = np.trapezoid(np.exp(-2 * np.clip(0.5 - x0, 0, t)), x0)
        # the front of the rate is resolved to a fine cell (h = 0.0125): its mass share h * 2 t
        got = float(r["mass"].sel(species="A", time=t) + r["left"].sel(species="A", time=t))
        assert abs(got - exact) <= 0.0125 * 2 * t * 0.5 + 1e-9, (t, got, exact)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_macro_sph_rates_at_the_particles(integrator):
    # SPH (method "paper" is this system with Euler): with no motion each particle j decays on
    # its own, dx/dt = -k(x_j, t) x, so after n steps of the integrator its value is the
    # integrator's own growth factor at k(x_j) (position) or a product over the steps (time)
    from adrswarm.macro.sph.run import build_system
    from adrswarm.options.macro import MacroOptions

    dt, n = 0.01, 50
    opts = MacroOptions(method="sph", h=0.05, h0=2.0, integrator=integrator)

    def factor(z):  # one step of the integrator on dx/dt = -k x, z = k dt
        return 1 - z if integrator == "euler" else 1 - z + z**2 / 2 - z**3 / 6 + z**4 / 24

    system = build_system(_decay("1 + 2 * x", dim=1, dt=dt), opts)
    state = system.advance(system.initial_state(), 0.0, n * dt, dt, integrator)
    x0 = system.initial_state()[0][0][:, 0]
    pts = system.world_positions(state, 0)[:, 0]
    np.testing.assert_allclose(state[0][0][:, 0], x0 * factor((1 + 2 * pts) * dt) ** n, rtol=1e-12)

    system = build_system(_decay("2 * (t >= 0.2)", dim=1, dt=dt), opts)
    state = system.advance(system.initial_state(), 0.0, n * dt, dt, integrator)
    # the rate is 0 before t = 0.2 and 2 from it: 30 whole steps at k = 2; RK4's last stage of
    # the step before reads t = 0.2 (weight 1/6 on a zero state change: the factor 1 - 2 dt / 6)
    before = 1.0 if integrator == "euler" else 1 - 2 * dt / 6
    np.testing.assert_allclose(state[0][0][:, 0], x0 * before * factor(2 * dt) ** 30, rtol=1e-12)


# --------------------------------------------------------------------------- micro
def _survivors_test(sc, seed, expected_fn):
    """Run the micro model; compare survivors of each output time with the exact expectation
    given the robots' initial positions (binomial: sum p, variance sum p (1 - p)), 4.5 sd."""
    sim = Simulation(sc, MicroOptions(), seed=seed)
    x0 = sim.state.pos.copy()
    done = 0
    for t in sc.output_times()[1:]:
        steps = int(round(t / sc.time.dt)) - done
        sim.advance(steps)
        done += steps
        p = expected_fn(x0, t)
        alive = int(np.count_nonzero((sim.state.status == 0) & (sim.state.spc == 0)))
        mean, sd = p.sum(), math.sqrt(np.sum(p * (1 - p)))
        assert abs(alive - mean) <= 4.5 * sd, (t, alive, mean, sd)


def test_micro_position_dependent_decay():
    # p per step = 1 - exp(-k(x) dt) exactly, so a robot at x survives to t with exp(-k(x) t)
    sc = _decay("1 + 2 * x", dim=2, population={"n_robots": 20000})
    _survivors_test(sc, 3, lambda x0, t: np.exp(-(1 + 2 * x0[:, 0]) * t))


def test_micro_time_schedule():
    # k(t) = 3 (t >= 0.5): k is read at each step's middle, so the switch at a step boundary is
    # exact: survival exp(-3 max(0, t - 0.5))
    sc = _decay("3 * (t >= 0.5)", dim=2, population={"n_robots": 20000})
    _survivors_test(sc, 4, lambda x0, t: np.full(len(x0), math.exp(-3 * max(0.0, t - 0.5))))


# --------------------------------------------------------------------------- pollination in two rows
def test_pollination_rows_micro_and_macro_agree():
    # examples/pollination-rows.toml cut to 4 s (both cultivars' first patches and the second
    # U1 patch) and 3000 robots. Row 3 (y > 12) is never pollinated in either model; the masses
    # of P1, P2 and W agree within 4 standard errors of the micro counts (Poisson: sqrt(count))
    # plus the macro model's discretisation at its default refine 8 (within 0.35 % of the
    # converged PDE on pollination, docs/accuracy.md) and the shortcut's truncation (r_sim = 4:
    # 0.03 % fewer reactions).
    from pathlib import Path

    from adrswarm import load_scenario

    full = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "pollination-rows.toml")
    # 3000 robots of the full run's element mass (so every encounter probability is the same)
    initial = [ic.model_dump() for ic in full.initial]
    initial[0]["concentration"] *= 0.3
    sc = full.replace(
        population={"mass": full.mass},
        initial=initial,
        time={"dt": 0.002, "t_end": 4.0, "output_times": [0.0, 4.0]},
    ).with_options("micro", r_sim=4.0)
    assert int(sc.initial_counts()[0].sum()) == 3000
    micro = simulate(sc, model="micro", seed=2)
    macro = simulate(sc, model="macro")
    row3 = micro["y"] > 12
    for r in (micro, macro):
        assert float(r["concentration"].sel(species=["P1", "P2"], time=4.0).where(row3).sum()) == 0.0
    m = sc.mass
    captured = micro.attrs["captured_gaussian_fraction"]
    for sp in ("P1", "P2", "W"):
        n_micro = float(micro["mass"].sel(species=sp, time=4.0)) / m
        n_macro = float(macro["mass"].sel(species=sp, time=4.0)) / m
        assert n_micro > 500, (sp, n_micro)
        bound = 4 * math.sqrt(n_micro) + (0.0035 + (1 - captured)) * n_macro
        assert abs(n_micro - n_macro) <= bound, (sp, n_micro, n_macro, bound)


# --------------------------------------------------------------------------- policy
def test_policy_carries_the_expression_and_its_probabilities():
    from adrswarm import scenarios
    from adrswarm.policy import PolicyError, RobotConstraints, apply_policy, from_scenario

    base = scenarios.pollination(params="par1")
    data = base.to_dict()
    for r in data["reactions"]:
        r["k"] = "10.0 * (y < 12)"
    sc = base.from_dict(data)
    pol = from_scenario(sc)
    e = pol.encounters[0]
    dt, m = sc.time.dt, sc.mass
    assert e.k == 10.0 and e.k_expression == "10.0 * (y < 12)"
    # the decision probability where the robot is: k(y) m dt / V_e; its largest value is checked
    p = Expression.parse(e.decision_expression)
    pts = [[20.0, 3.0], [20.0, 15.0]]
    np.testing.assert_allclose(p(np.array(pts)), [10.0 * m * dt / e.V_e, 0.0], rtol=1e-12)
    assert e.decision_probability == pytest.approx(10.0 * m * dt / e.V_e, rel=1e-12)
    # the policy flown reproduces k(y) itself
    flown = apply_policy(sc, pol)
    assert {r.k for r in flown.reactions} == {"10.0 * (y < 12)"}
    # constraints read the largest k: 200 in rows 1-2 is refused as a constant 200 would be
    for r in data["reactions"]:
        r["k"] = "200.0 * (y < 12)"
    with pytest.raises(PolicyError, match=r"c_d dt = k m dt / V_e = 1\.13\d* > 1 at its largest \(k = 200"):
        from_scenario(base.from_dict(data))
    # switches: 1 - exp(-k(t) dt) per step, largest value reported
    box = box_scenario(species=[{"name": "A", "motion": "m"}], reactions=[("A -> 0", "3 * (t >= 0.5)")])
    (s,) = from_scenario(box, constraints=RobotConstraints()).switches
    assert s.k == 3.0 and s.probability == pytest.approx(1 - math.exp(-0.03), rel=1e-12)
    q = Expression.parse(s.probability_expression)
    assert q(np.zeros((1, 2)), 0.2)[0] == 0.0 and q(np.zeros((1, 2)), 0.7)[0] == pytest.approx(s.probability)
