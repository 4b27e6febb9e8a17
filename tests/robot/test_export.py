"""The C export: what it contains and includes, its command line, refusals, and the pieces the
equality tests do not reach (the generator against the micro model's, the conflict rule)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numba
import numpy as np
import pytest
from click.testing import CliRunner
from test_equality import EXAMPLES
from twin import policy_scenario

from adrswarm.cli import main
from adrswarm.micro.random import next_normal, next_uniform, seed_key, step_key, stream_start
from adrswarm.policy import Runtime, from_scenario, load_policy
from adrswarm.robot import ExportError, generator, program_of
from adrswarm.robot.codegen import HEADER, SOURCE, c_expression, generate_c
from adrswarm.robot.harness import fly
from adrswarm.robot.native import compile_policy
from adrswarm.scenario import load_scenario
from adrswarm.scenarios import builtin, builtin_path


@pytest.fixture(scope="module")
def rows_policy():
    return from_scenario(load_scenario(EXAMPLES / "pollination-rows.toml"))


def test_the_export_includes_only_stdint_and_math_and_has_no_mutable_state(rows_policy, tmp_path):
    files = generate_c(rows_policy)
    text = files[HEADER] + files[SOURCE]
    assert sorted(set(re.findall(r"#include <([^>]+)>", text))) == ["math.h", "stdint.h"]
    assert not re.search(r"\b(malloc|calloc|realloc|free|printf|static\s+(?!const)\w+\s+\w+\s*[\[=;])", text)
    # every file-scope object is const: a table, never state
    for line in files[SOURCE].splitlines():
        if re.match(r"^(static\s+)?(const\s+)?[A-Za-z_][\w\s\*]*\b\w+\s*(\[[^\]]*\])?\s*=", line):
            assert "const" in line, line
    # the rate expression is C from its tree, never text to interpret
    from adrswarm.expression import Expression

    k = c_expression(Expression.parse("10.0 * (y < 12)").tree)
    assert k == "(0x1.4000000000000p+3 * ((x[1] < 0x1.8000000000000p+3) ? 1.0 : 0.0))" and k in files[SOURCE]
    native = compile_policy(rows_policy, tmp_path)
    symbols = subprocess.run(["nm", str(native.path)], capture_output=True, text=True).stdout
    assert not re.search(r"^\S+ [bB] adrs_", symbols, re.M)  # nothing in .bss


def test_expressions_become_c_in_the_tree_order():
    from adrswarm.expression import Expression

    tree = Expression.parse("-0.5 * (x - 5) + sign(y) * abs(t) ** 2 / atan2(y, x) + (0 < z <= 1)").tree
    text = c_expression(tree)
    assert "pow(fabs(t), 0x1.0000000000000p+1)" in text and "atan2(x[1], x[0])" in text and "adrs_sign(x[1])" in text


def test_the_generator_is_the_micro_models(tmp_path):
    @numba.njit
    def draws(key, step, i, n):
        st = stream_start(step_key(key, step), i)
        out = np.empty(n)
        out[0], st = next_uniform(st)
        for k in range(1, n):
            out[k], st = next_normal(st)
        return out

    native = compile_policy(from_scenario(builtin("pollination")), tmp_path)
    for seed, step, robot in ((0, 0, 0), (1, 17, 4), (2**64 - 1, 3099, 9999)):
        want = draws(seed_key(seed), step, robot, 5000)  # 5000 normals: some from the wedges and tail
        st_c = native.stream(seed, step, robot)
        st_p = generator.stream(seed, step, robot)
        got_c, st_c = native.uniform(st_c)
        got_p, st_p = generator.next_uniform(st_p)
        c, p = [got_c], [got_p]
        for _ in range(4999):
            z, st_c = native.normal(st_c)
            c.append(z)
            z, st_p = generator.next_normal(st_p)
            p.append(z)
        assert np.array_equal(want, c) and np.array_equal(want, p)


def test_retarget_is_the_same_in_c_and_python(tmp_path):
    policy = from_scenario(load_scenario(EXAMPLES / "pollination-rows.toml"))
    native, python = compile_policy(policy, tmp_path), Runtime(policy)
    program = python.program
    rng = np.random.default_rng(5)
    fired = 0
    for task in range(program.n_tasks):
        for c in program.tasks[task].encounters:
            for kind_now in [-1, *range(len(program.kinds))]:
                for _ in range(5):
                    x = (rng.uniform(0, 50), rng.uniform(0, 18), 0.0)
                    args = (task, c.reaction, kind_now, x, int(rng.integers(0, 3100)), float(rng.uniform()))
                    dec = native.retarget(*args)
                    assert dec == python.retarget(*args)
                    fired += dec.reaction >= 0
    assert fired > 0


def test_policy_export_command(tmp_path):
    runner = CliRunner()
    policy = tmp_path / "p.json"
    assert runner.invoke(main, ["policy", "pollination", "--out", str(policy)]).exit_code == 0
    res = runner.invoke(main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "c" / HEADER).exists() and (tmp_path / "c" / SOURCE).exists()
    assert generate_c(load_policy(policy))[SOURCE] == (tmp_path / "c" / SOURCE).read_text()
    again = runner.invoke(main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c")])
    assert again.exit_code == 1 and "--overwrite" in again.output
    assert (
        runner.invoke(
            main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c"), "--overwrite"]
        ).exit_code
        == 0
    )
    (tmp_path / "file").write_text("")
    res = runner.invoke(main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "file")])
    assert res.exit_code != 0 and "file" in res.output
    res = runner.invoke(main, ["policy", "export", str(tmp_path / "missing.json"), "--to", "c", str(tmp_path / "d")])
    assert res.exit_code == 1 and "not found" in res.output


def test_the_export_refuses_what_a_robot_cannot_run(tmp_path):
    runner = CliRunner()
    policy = tmp_path / "r.json"
    assert runner.invoke(main, ["policy", str(EXAMPLES / "recruitment.toml"), "--out", str(policy)]).exit_code == 0
    res = runner.invoke(main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c")])
    # a robot senses with one r_e (the micro model's policy mode too): the default radii differ per task
    assert res.exit_code == 1 and "sensing radii" in res.output and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()
    # with one r_e, its robot-robot reaction C + S -> C + R is exported as the message round
    args = ["policy", str(EXAMPLES / "recruitment.toml"), "--r-e", "0.05", "--out", str(policy), "--overwrite"]
    assert runner.invoke(main, args).exit_code == 0
    res = runner.invoke(main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output
    assert "#define ADRS_PAIRS 1" in (tmp_path / "c" / HEADER).read_text()
    # the shortcut encounter mode: the harness refuses to fly it
    sc = load_scenario(builtin_path("pollination"))
    policy, flown = policy_scenario(sc, n_robots=100)
    assert sc.options.micro.encounter == "shortcut"
    with pytest.raises(ExportError, match="shortcut"):
        fly(compile_policy(policy, tmp_path / "s"), sc, seed=1)
    assert program_of(policy).n_tasks == 4


@pytest.mark.parametrize("interpolation", ["linear", "constant"])
def test_tables_become_constant_c_tables(interpolation, tmp_path):
    """A velocity and a rate read from fields given as data: the C's lookup equals the tables
    module's own (the one the models read), and the Python runtime's, at points inside and outside."""
    from adrswarm.interpreter import packed_at_xyzt
    from adrswarm.tables import Table, pack

    rng = np.random.default_rng(3)
    gust = Table(
        axes=("x", "t"),
        coords=(np.array([0.0, 10.0, 25.0, 50.0]), np.linspace(0.0, 6.2, 7)),
        values=rng.uniform(7.0, 9.0, (4, 7)),
        interpolation=interpolation,
    )
    patch = Table(
        axes=("x", "y"),
        coords=(np.linspace(0.0, 50.0, 11), np.array([0.0, 6.0, 12.0, 18.0])),
        values=rng.uniform(0.0, 10.0, (11, 4)),
        interpolation=interpolation,
    )
    base = from_scenario(builtin("pollination"))
    tasks = [t.model_copy(update={"velocity": ("gust + 0.1", "0.5 * patch")}) for t in base.tasks]
    encounters = [e.model_copy(update={"k_expression": "patch", "decision_expression": None}) for e in base.encounters]
    policy = base.model_copy(update={"tasks": tasks, "encounters": encounters})
    tables = {"gust": gust, "patch": patch}
    with pytest.raises(ExportError, match="unknown name .patch."):
        program_of(policy)
    program = program_of(policy, tables=tables)
    native, python = compile_policy(program, tmp_path), Runtime(program)
    assert "static const double adrs_table_0[" in (tmp_path / SOURCE).read_text()
    g, p = pack(gust), pack(patch)
    for _ in range(300):
        x = (rng.uniform(-5, 55), rng.uniform(-2, 20), 0.0)
        n = int(rng.integers(0, 3500))
        cmd = native.command(0, x, n)
        t = n * program.dt
        want = (packed_at_xyzt(g, 0, x[0], x[1], 0.0, t) + 0.1, 0.5 * packed_at_xyzt(p, 0, x[0], x[1], 0.0, t), 0.0)
        assert cmd.velocity == want and python.command(0, x, n) == cmd
        sensed = [int(k) for k in rng.integers(4, 8, size=3)]
        u = float(rng.uniform(0, 0.2))
        assert native.step(1, x, x, n, sensed, u) == python.step(1, x, x, n, sensed, u)


def test_policy_export_reads_tables_from_its_scenario(tmp_path):
    from test_equality import tabulated_pollination

    scenario = tabulated_pollination(tmp_path)
    runner = CliRunner()
    policy = tmp_path / "p.json"
    assert runner.invoke(main, ["policy", str(scenario), "--out", str(policy)]).exit_code == 0
    res = runner.invoke(main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c")])
    assert res.exit_code == 1 and "unknown name" in res.output
    res = runner.invoke(
        main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "c"), "--scenario", str(scenario)]
    )
    assert res.exit_code == 0, res.output
    assert "adrs_table(adrs_table_" in (tmp_path / "c" / SOURCE).read_text()
    res = runner.invoke(
        main, ["policy", "export", str(policy), "--to", "c", str(tmp_path / "d"), "--scenario", "pollination"]
    )
    assert res.exit_code == 1 and "is not the scenario" in res.output


@pytest.mark.parametrize("example", ["pollination", "recruitment"])
def test_the_firmware_loop_of_the_docs_compiles_against_the_export(example, tmp_path):
    """docs/robots.md's firmware loop, with the robot's own functions stubbed, builds against a
    real export (so the documented calls and types are the generated ones), with and without
    the message round, and runs; the stubbed radio hears one robot and echoes the own claim."""
    from adrswarm.robot.native import CFLAGS, compiler

    doc = (Path(__file__).resolve().parents[2] / "docs" / "robots.md").read_text()
    loop = re.search(r"```c\n(.*?)```", doc, re.S).group(1)
    stubs = """
#include <stdio.h>
uint64_t run_seed = 1;
int32_t my_index = 0;
void drive(const double velocity[3], double D_act, double dt) { (void)velocity; (void)D_act; (void)dt; }
void localise(double x[3]) { (void)x; }
int32_t sense(const double x[3], double r_e, int32_t *kinds, int32_t room) {
    (void)x; (void)r_e; (void)room; kinds[0] = ADRS_N_TASKS; return 1;
}
void act_on(int32_t object, int32_t reaction, int32_t new_kind) { (void)object; (void)reaction; (void)new_kind; }
void report_coarse_step(void) {}
void wait_for_next_step(void) {}
static adrs_claim sent;
static int32_t n_sent = 0, n_claims = 0;
void send_pose(int32_t id, int32_t task, const double x[3]) { (void)id; (void)task; (void)x; n_sent = 0; }
int32_t hear_poses(const double x[3], double r_e, int32_t *ids, int32_t *tasks, int32_t room) {
    (void)x; (void)r_e; (void)room; ids[0] = 1; tasks[0] = 0; return 1;
}
void send_claim(const adrs_claim *claim) { sent = *claim; n_sent = 1; n_claims++; }
int32_t hear_claims(adrs_claim *claims, int32_t room) { (void)room; claims[0] = sent; return n_sent; }
int main(void) {
    double x[3] = {5.0, 8.0, 0.0};
    fly(x, ADRS_N_TASKS - 1, 20000);
    printf("%d\\n", (int)n_claims);
    return 0;
}
"""
    export = tmp_path / "export"
    path = builtin_path("pollination") if example == "pollination" else EXAMPLES / f"{example}.toml"
    compile_policy(from_scenario(load_scenario(path), r_e=0.05 if example == "recruitment" else None), export)
    source = tmp_path / "firmware.c"
    source.write_text(loop + stubs)
    flags = [f for f in CFLAGS if f not in ("-fPIC", "-O2")] + ["-O0"]  # every call is linked, none dropped
    done = subprocess.run(
        [compiler(), *flags, "-I", str(export), "-o", str(tmp_path / "fw"), str(source), str(export / SOURCE), "-lm"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    done = subprocess.run([str(tmp_path / "fw")], capture_output=True, text=True)
    assert done.returncode == 0
    # recruitment's carrier (its last task) hears a searcher every step: it claims it now and then
    assert (int(done.stdout) > 0) == (example == "recruitment")


def test_the_ros_node_of_the_docs_uses_the_runtime_as_it_is():
    """docs/robots.md's ROS 2 node parses, and the runtime calls it makes exist with its arguments."""
    import ast
    import inspect

    doc = (Path(__file__).resolve().parents[2] / "docs" / "robots.md").read_text()
    node = ast.parse(re.search(r"```python\n(.*?)```", doc, re.S).group(1))
    calls = {
        (c.func.attr, len(c.args), tuple(k.arg for k in c.keywords))
        for c in ast.walk(node)
        if isinstance(c, ast.Call)
        and isinstance(c.func, ast.Attribute)
        and isinstance(c.func.value, ast.Attribute)
        and getattr(c.func.value, "attr", "") == "rt"
    }
    assert calls == {("command", 3, ()), ("step", 6, ("heard",)), ("resolve", 6, ())}
    for name, n, keywords in calls:  # the call binds to the method's signature
        inspect.signature(getattr(Runtime, name)).bind(None, *range(n), **dict.fromkeys(keywords))
    assert callable(generator.stream) and callable(generator.next_uniform)
