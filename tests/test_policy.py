"""The broadcast control policy (model.md 2.4, 5.3): formulas, constraints, JSON, apply_policy, CLI."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from adrswarm import scenarios
from adrswarm.cli import main
from adrswarm.policy import (
    PolicyError,
    RobotConstraints,
    apply_policy,
    ball_volume,
    from_scenario,
    load_policy,
    policy_problems,
    save_policy,
)


def test_ball_volume_in_1_2_3_d():
    assert ball_volume(0.5, 1) == pytest.approx(1.0)
    assert ball_volume(2.0, 2) == pytest.approx(math.pi * 4.0)
    assert ball_volume(3.0, 3) == pytest.approx(4.0 / 3.0 * math.pi * 27.0)


def test_pollination_policy_matches_eq6_by_hand():
    sc = scenarios.pollination(params="par1")
    pol = from_scenario(sc)
    dt, D, k, m = 0.002, 0.01681, 10.0, 6e-4
    sigma = math.sqrt(2 * D * dt)
    V_e = math.pi * sigma**2  # 2-D ball of radius r_e = sigma (the default)
    assert sc.mass == pytest.approx(m, rel=1e-12)
    assert len(pol.encounters) == 16 and not pol.switches
    for e in pol.encounters:
        assert e.r_e == pytest.approx(sigma, rel=1e-12)
        assert e.V_e == pytest.approx(V_e, rel=1e-12)
        assert e.decision_probability == pytest.approx(k * m * dt / V_e, rel=1e-12)
        assert e.c_d == pytest.approx(k * m / V_e, rel=1e-12)
    for t in pol.tasks:
        assert t.D_act == pytest.approx(D) and t.D_inh == 0.0
        assert t.heading == pytest.approx((1.0, 0.0))
        # Table I's Par 1 sits exactly on the 16.4 ft/s limit: v + 2 sigma/dt = 8.2 + 8.2.
        assert t.flight_speed == pytest.approx(16.4, rel=1e-12)


def test_explicit_sensing_radius_and_3d_volume(make_box):
    sc = make_box(
        dim=3,
        species=[{"name": "A", "motion": "m"}, {"name": "F"}, {"name": "B", "motion": "m"}],
        reactions=[("A + F -> B + F", 2.0)],
        initial=[
            {
                "species": "A",
                "region": {"shape": "rectangle", "lower": [0, 0, 0], "upper": [1, 1, 1]},
                "concentration": 1.0,
            },
            {
                "species": "F",
                "region": {"shape": "rectangle", "lower": [0, 0, 0], "upper": [1, 1, 1]},
                "concentration": 1.0,
            },
        ],
    )
    pol = from_scenario(sc, constraints=RobotConstraints(), r_e=0.2)
    (e,) = pol.encounters
    assert (e.robot, e.partner, e.partner_mobile) == ("A", "F", False)
    assert e.decision_probability == pytest.approx(2.0 * sc.mass * 0.01 / (4 / 3 * math.pi * 0.2**3), rel=1e-12)


def test_spontaneous_switch_probability(make_box):
    sc = make_box(
        species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}],
        reactions=[("A -> B", 3.0), ("A -> 0", 1.0)],
    )
    pol = from_scenario(sc, constraints=RobotConstraints())
    probs = {s.equation: s.probability for s in pol.switches}
    # Two spontaneous reactions: the task leaves with 1 - exp(-K dt), K = 4, and takes each
    # with its share k_r / K (model.md 2.3), not 1 - exp(-k_r dt) each.
    total = 1 - math.exp(-4.0 * 0.01)
    assert probs["A -> B"] == pytest.approx(total * 3.0 / 4.0, rel=1e-12)
    assert probs["A -> 0"] == pytest.approx(total * 1.0 / 4.0, rel=1e-12)
    assert pol.task("A").switch_probability == pytest.approx(total, rel=1e-12)
    assert probs["A -> B"] + probs["A -> 0"] == pytest.approx(pol.task("A").switch_probability, rel=1e-12)
    assert pol.task("B").switch_probability == 0.0
    # exactly what the micro model runs (its per-step probabilities, same formula)
    from adrswarm.micro.plan import make_plan

    uni = make_plan(sc, sc.options.micro).uni
    micro = dict(zip(uni.uni_reac.tolist(), uni.uni_p.tolist()))
    assert micro == {0: probs["A -> B"], 1: probs["A -> 0"]}
    # apply_policy inverts it task by task: the rate constants come back
    flown = apply_policy(sc, pol)
    assert [r.k for r in flown.reactions] == pytest.approx([3.0, 1.0], rel=1e-12)


def test_d_act_is_d_minus_inherent_noise_and_negative_is_refused():
    sc = scenarios.pollination(params="par2")  # D = 0.04303
    pol = from_scenario(sc, constraints=RobotConstraints(D_inh=0.01))
    assert pol.task("B0").D_act == pytest.approx(0.04303 - 0.01)
    with pytest.raises(PolicyError) as exc:
        from_scenario(sc, constraints=RobotConstraints(D_inh=0.05))
    assert "D_act = D - D_inh would be negative" in str(exc.value)
    # the four robot tasks share the problem word for word: one line names them all
    assert exc.value.problems[0].startswith("task B0 and 3 more (B1, B2, B3): D = 0.04303")
    assert len(exc.value.problems) == 1


def test_every_violation_is_reported_with_its_reason():
    sc = scenarios.pollination(v=9.0)  # 9 + 8.2 = 17.2 ft/s > 16.4
    limits = RobotConstraints(max_flight_speed=16.4, r_e_max=0.005)  # sigma = 0.0082 ft
    problems = policy_problems(sc, limits)
    speed = [p for p in problems if "exceeds max_flight_speed" in p]
    radius = [p for p in problems if "above the sensor's r_e_max" in p]
    # one line each, naming every task (4) and every encounter (16) it concerns
    assert len(speed) == 1 and "17.2" in speed[0] and speed[0].startswith("task B0 and 3 more (B1, B2, B3): ")
    assert len(radius) == 1 and "and 15 more (reactions 1-15)" in radius[0]
    with pytest.raises(PolicyError) as exc:
        from_scenario(sc, constraints=limits)
    assert exc.value.problems == problems


def test_decision_probability_above_one_is_refused_not_clipped():
    sc = scenarios.pollination(k=200.0)  # c_d dt = 200 * 6e-4 * 0.002 / (pi sigma^2) = 1.14
    with pytest.raises(PolicyError) as exc:
        from_scenario(sc)
    assert "c_d dt = k m dt / V_e = 1.13" in str(exc.value)
    assert "raise r_e to at least" in str(exc.value)
    assert from_scenario(sc, r_e=0.05).encounters[0].decision_probability < 1


def test_crowded_canopies_are_refused_when_a_step_could_exceed_probability_one():
    # 1000 robots and 1000 flowers per plant: m = 6e-3, so c_d dt = 0.568 at r_e = sigma and two
    # flowers within r_e already exceed 1. In the canopy (x = 0.375) lambda = x pi sigma^2 / m =
    # 0.0132 flowers are expected within r_e, P(N >= 2) = 8.6e-5 per step, times 1000 robots x 3100
    # steps: 268 refused steps at most (the micro model does refuse such a run).
    sc = scenarios.pollination(n_robots=1000, flowers_per_plant=1000)
    problems = policy_problems(sc)
    assert len(problems) == 1 and "2 partners (P1, P2, U1, U2) within r_e = 0.0082" in problems[0]
    assert problems[0].startswith("task B0 and 3 more (B1, B2, B3): ")
    assert "up to 268 steps of the run would be refused" in problems[0]
    assert policy_problems(sc, r_e=2 * 0.0082) == []  # c_d dt = 0.142: 8 flowers needed, never seen


def test_constraints_from_scenario_metadata():
    sc = scenarios.pollination(v=9.0)
    assert RobotConstraints.from_metadata(sc.metadata).max_flight_speed == 16.4
    with pytest.raises(PolicyError):
        from_scenario(sc)  # the built-in states its robots' top speed
    assert from_scenario(sc, constraints=RobotConstraints()).task("B0").flight_speed == pytest.approx(17.2)


def test_json_round_trip_and_refusal_to_overwrite(tmp_path):
    pol = from_scenario(scenarios.pollination())
    path = save_policy(pol, tmp_path / "p.json")
    assert load_policy(path) == pol
    with pytest.raises(FileExistsError):
        save_policy(pol, path)
    data = json.loads(path.read_text())
    data["surprise"] = 1
    path.write_text(json.dumps(data))
    with pytest.raises(PolicyError, match="surprise"):
        load_policy(path)


def _edited(tmp_path, change):
    saved = save_policy(from_scenario(scenarios.pollination()), tmp_path / "p.json", overwrite=True)
    data = json.loads(saved.read_text())
    change(data)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(data))
    return path


def _put(path, value):
    def change(data):
        *parents, leaf = path
        target = data
        for key in parents:
            target = target[key]
        target[leaf] = value

    return change


@pytest.mark.parametrize(
    "change, message",
    [
        # the scenario's one message format (adrswarm.scenario.format_validation_error)
        (_put(["dt"], 0), "dt must be > 0, got 0"),
        (_put(["dt"], float("nan")), "dt must be a finite number, got nan"),
        (_put(["tasks", 0, "D"], -1.0), "tasks[0].D must be >= 0, got -1.0"),
        (_put(["encounters", 0, "r_e"], float("inf")), "encounters[0].r_e must be a finite number, got inf"),
        (_put(["switches"], "none"), "switches must be a list, got 'none'"),
        (lambda data: data.pop("mass"), "mass is required"),
    ],
    ids=["dt-zero", "dt-nan", "D-negative", "r_e-inf", "switches-type", "mass-missing"],
)
def test_a_broken_policy_file_is_refused_with_located_lines(tmp_path, change, message):
    with pytest.raises(PolicyError) as info:
        load_policy(_edited(tmp_path, change))
    assert message in str(info.value)


@pytest.mark.parametrize("content, message", [("[1, 2]", "a JSON object, got a list"), ('"policy"', "got a str")])
def test_a_policy_file_that_is_not_an_object_is_refused(tmp_path, content, message):
    path = tmp_path / "p.json"
    path.write_text(content)
    with pytest.raises(PolicyError, match=message):
        load_policy(path)
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(PolicyError, match="not UTF-8"):
        load_policy(path)


def test_an_edited_policy_is_rechecked_against_its_own_constraints(tmp_path):
    sc = scenarios.pollination()
    fast = load_policy(_edited(tmp_path, _put(["tasks", 0, "velocity"], [1e6, 0.0])))
    assert fast.constraints.max_flight_speed == 16.4
    with pytest.raises(PolicyError, match="own constraints: task B0: flight speed .* exceeds max_flight_speed"):
        apply_policy(sc, fast)
    # Without a stated limit the same velocity is the user's choice.
    free = fast.model_copy(update={"constraints": RobotConstraints()})
    assert apply_policy(sc, free).motion_of("B0").velocity == (1e6, 0.0)


def test_apply_policy_reproduces_the_policy_for_another_population():
    sc = scenarios.pollination(k=4.0)
    pol = from_scenario(sc)
    same = apply_policy(sc, pol)
    assert same.options.micro.encounter == "policy"
    assert same.options.micro.r_e == pytest.approx(pol.encounters[0].r_e)
    assert [r.k for r in same.reactions] == pytest.approx([4.0] * 16, rel=1e-12)
    # Twice the robots: each robot carries half the mass, so the same per-step decision needs k * 2.
    other = apply_policy(scenarios.pollination(n_robots=20_000, k=1.0, v=5.0), pol)
    assert [r.k for r in other.reactions] == pytest.approx([8.0] * 16, rel=1e-12)
    assert other.motions["flight"].velocity == (8.2, 0.0)
    again = from_scenario(other)
    for a, b in zip(again.encounters, pol.encounters):
        assert a.decision_probability == pytest.approx(b.decision_probability, rel=1e-12)


def test_apply_policy_splits_a_shared_motion_and_rejects_mismatches(make_box):
    sc = make_box(
        species=[{"name": "A", "motion": "m"}, {"name": "B", "motion": "m"}],
        reactions=[("A -> B", 3.0)],
    )
    pol = from_scenario(sc, constraints=RobotConstraints())
    tasks = [t if t.species == "A" else t.model_copy(update={"velocity": (0.5, 0.0)}) for t in pol.tasks]
    out = apply_policy(sc, pol.model_copy(update={"tasks": tasks}))
    assert out.motion_of("A").velocity == (0.0, 0.0)
    assert out.motion_of("B").velocity == (0.5, 0.0)
    assert out.reactions[0].k == pytest.approx(3.0, rel=1e-12)
    with pytest.raises(PolicyError) as exc:
        apply_policy(scenarios.pollination(), pol)
    text = str(exc.value)
    assert "scenario task 'B0' has no entry" in text and "is not a reaction of the scenario" in text


def test_policy_command_writes_json_and_refuses_an_unflyable_design(tmp_path):
    runner = CliRunner()
    out = tmp_path / "policy.json"
    res = runner.invoke(main, ["policy", "pollination", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert load_policy(out).encounters[0].decision_probability == pytest.approx(0.0568, rel=1e-3)
    bad = runner.invoke(main, ["policy", "pollination", "-p", "v=9.0", "--out", str(tmp_path / "bad.json")])
    assert bad.exit_code == 1
    assert "exceeds max_flight_speed = 16.4" in bad.output
    assert not (tmp_path / "bad.json").exists()
    looser = runner.invoke(
        main, ["policy", "pollination", "-p", "v=9.0", "--max-flight-speed", "20", "--out", str(tmp_path / "ok.json")]
    )
    assert looser.exit_code == 0, looser.output


@pytest.mark.slow
def test_micro_run_from_a_policy_file_reproduces_the_macro_prediction(tmp_path):
    from adrswarm import simulate
    from adrswarm.design import ensemble, objectives

    # 1000 robots and 1000 flowers per plant keep the flower-to-robot mass ratio of the paper, so
    # the macro prediction is the paper's; r_e = 2 sigma keeps every step's total probability < 1.
    # By t = 3 s the swarm has crossed the first two rows (cultivar-2 flowers get pollinated).
    sc = scenarios.pollination(n_robots=1000, flowers_per_plant=1000, t_end=3.0, output_times=[0.0, 3.0])
    sigma = math.sqrt(2 * 0.01681 * 0.002)
    path = save_policy(from_scenario(sc, r_e=2 * sigma), tmp_path / "policy.json")
    run = apply_policy(sc, load_policy(path))
    assert run.options.micro.encounter == "policy"
    objective = objectives.eta_poll(3.0)
    # One worker process: it compiles the micro kernels once (numba's disk cache serves the rest).
    ens = ensemble(run, [objective], n=4, seed=5, model="micro", cache=False, workers=1)
    macro = objective(simulate(sc, model="macro"))
    mean = float(ens["eta_poll_at_3_mean"])
    se = float(ens["eta_poll_at_3_std"]) / math.sqrt(4)
    print(f"eta_poll at 3 s: micro (policy file, 4 seeds) {mean:.5f} +- {se:.5f}, macro {macro:.5f}")
    # Tolerance: 5 standard errors of the 4-member mean, plus 5 % for the difference between the
    # models that no sample size removes (measured: 3 % at 6.2 s with 1e4 robots, 5 % here).
    assert abs(mean - macro) <= 5 * se + 0.05 * macro, (mean, se, macro)
