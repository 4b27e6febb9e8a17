"""Code size and cost of one decision of the exported C policy (docs/robots.md).

For each policy (the built-in pollination, the position-dependent rows, foraging's spatial
velocity fields, recruitment's robot-robot reaction with r_e = 0.05) it exports the C, compiles
it with the system ``cc`` and prints:

* the code size of ``adrs_policy.o`` (text + data bytes, ``size``) at ``-O2`` and ``-Os``;
* the cost of one decision, ``adrs_step``, in ns: a C loop over 4096 prepared robot-steps
  (positions in the domain, a task at random, one step in ten sensing 1-3 objects and, with
  robot-robot reactions, one in four hearing 1-3 robots of random tasks), best of ``--rounds``
  rounds of ``--decisions`` calls; and of a twin's draws (one uniform and d normals);
* with robot-robot reactions, the cost of the message round's second phase, ``adrs_resolve``
  of a robot named in a cluster of 3 claims (one robot claimed by two, whose claimer is itself
  claimed), in ns;
* as the baseline measured in the same run, the micro model's cost of a whole robot-step
  (move, sense, decide) in policy mode, ns per robot-step, and the ratio decision / micro step.

Usage: ``python benchmarks/policy_runtime.py [--decisions 2000000] [--rounds 5]``
"""

from __future__ import annotations

import argparse
import re
import subprocess
import tempfile
import time
from pathlib import Path

from adrswarm.micro.run import Simulation
from adrswarm.policy import apply_policy, from_scenario
from adrswarm.robot.codegen import SOURCE, export_c
from adrswarm.robot.native import CFLAGS, compiler
from adrswarm.robot.program import program_of
from adrswarm.scenario import Scenario, load_scenario
from adrswarm.scenarios import builtin_path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = {
    "pollination": builtin_path("pollination"),
    "pollination-rows": ROOT / "examples" / "pollination-rows.toml",
    "foraging": ROOT / "examples" / "foraging.toml",
    "recruitment": ROOT / "examples" / "recruitment.toml",
}
R_E = {"recruitment": 0.05}  # one sensing radius (its tasks' own sigma differ)

BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "adrs_policy.h"
#define M 4096
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char **argv) {
    long n = argc > 2 ? atol(argv[1]) : 1000000, rounds = argc > 2 ? atol(argv[2]) : 5, i, r;
    double lo[3] = {LO0, LO1, 0.0}, hi[3] = {HI0, HI1, 0.0};
    static double x0[M][3], x1[M][3], u[M];
    static int32_t task[M], sensed[M][3], n_sensed[M], heard[M][3], n_heard[M];
    uint64_t s = adrs_stream(7, 0, 0);
    double best = 1e30, best_draw = 1e30, best_resolve = 1e30, sink = 0.0;
    adrs_decision d;
    adrs_claim claims[3] = {{2, 5, 0}, {5, 9, 0}, {7, 9, 0}};
    uint8_t state[3];
    for (i = 0; i < M; i++) {
        int a, j;
        for (a = 0; a < 3; a++) x0[i][a] = x1[i][a] = lo[a] + (hi[a] - lo[a]) * adrs_uniform(&s);
        task[i] = (int32_t)(adrs_uniform(&s) * ADRS_N_TASKS);
        u[i] = adrs_uniform(&s);
        n_sensed[i] = adrs_uniform(&s) < 0.1 ? 1 + (int32_t)(3 * adrs_uniform(&s)) : 0;
        for (j = 0; j < 3; j++)
            sensed[i][j] = ADRS_N_TASKS + (int32_t)(adrs_uniform(&s) * (ADRS_N_KINDS - ADRS_N_TASKS));
        n_heard[i] = ADRS_PAIRS && adrs_uniform(&s) < 0.25 ? 1 + (int32_t)(3 * adrs_uniform(&s)) : 0;
        for (j = 0; j < 3; j++) heard[i][j] = (int32_t)(adrs_uniform(&s) * ADRS_N_TASKS);
    }
    for (i = 0; i < 3; i++) claims[i].reaction = PAIR_R; /* the policy's first robot-robot reaction */
    for (r = 0; r < rounds; r++) {
        double t0 = now(), t1;
        for (i = 0; i < n; i++) {
            long k = i & (M - 1);
            adrs_step(task[k], x0[k], x1[k], i, sensed[k], n_sensed[k], heard[k], n_heard[k], u[k], &d);
            sink += d.command.velocity[0] + d.task;
        }
        t1 = now();
        if (t1 - t0 < best) best = t1 - t0;
        t0 = now();
        for (i = 0; i < n; i++) {
            uint64_t st = adrs_stream(7, i, 3);
            int a;
            sink += adrs_uniform(&st);
            for (a = 0; a < ADRS_DIM; a++) sink += adrs_normal(&st);
        }
        t1 = now();
        if (t1 - t0 < best_draw) best_draw = t1 - t0;
        t0 = now();
        for (i = 0; ADRS_PAIRS && i < n; i++) {
            d.partner = -1;
            d.task = 0;
            adrs_resolve(9, (int32_t)(i % ADRS_N_TASKS), x0[i & (M - 1)], i, claims, 3, state, &d);
            sink += d.task;
        }
        t1 = now();
        if (t1 - t0 < best_resolve) best_resolve = t1 - t0;
    }
    printf("%.3f %.3f %.3f %g\n", 1e9 * best / n, 1e9 * best_draw / n, 1e9 * best_resolve / n, sink);
    return 0;
}
"""


def code_size(directory: Path, opt: str) -> int:
    obj = directory / f"policy{opt}.o"
    flags = [f for f in CFLAGS if not f.startswith("-O") and f != "-fPIC"]
    subprocess.run([compiler(), *flags, opt, "-c", str(directory / SOURCE), "-o", str(obj)], check=True)
    out = subprocess.run(["size", str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()[1]
    text, data, _bss = (int(v) for v in out.split()[:3])
    return text + data


def decision_ns(directory: Path, scenario: Scenario, n: int, rounds: int, pair: int) -> tuple[float, float, float]:
    """ns per adrs_step, per twin's draws and per adrs_resolve (0 without robot-robot reactions);
    pair: the reaction code of a robot-robot reaction (any, when there is none)."""
    lo, hi = scenario.domain.lower, scenario.domain.upper
    source = BENCH_C.replace("PAIR_R", str(pair))
    for name, value in (
        ("LO0", lo[0]),
        ("LO1", lo[1] if len(lo) > 1 else 0.0),
        ("HI0", hi[0]),
        ("HI1", hi[1] if len(hi) > 1 else 0.0),
    ):
        source = re.sub(rf"\b{name}\b", repr(float(value)), source)
    (directory / "bench.c").write_text(source)
    exe = directory / "bench"
    flags = [f for f in CFLAGS if f not in ("-pedantic", "-fPIC")]
    subprocess.run(
        [
            compiler(),
            *flags,
            "-I",
            str(directory),
            "-o",
            str(exe),
            str(directory / "bench.c"),
            str(directory / SOURCE),
            "-lm",
        ],
        check=True,
    )
    out = subprocess.run([str(exe), str(n), str(rounds)], capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1]), float(out[2])


def micro_ns(scenario: Scenario, rounds: int, steps: int = 200) -> float:
    """ns per robot-step of the micro model flying the policy (policy mode), best of rounds."""
    best = float("inf")
    for r in range(rounds + 1):  # the first round compiles
        sim = Simulation(scenario, scenario.options.micro, seed=r)
        sim.advance(1)
        t0 = time.perf_counter()
        sim.advance(steps)
        if r:
            best = min(best, (time.perf_counter() - t0) / (steps * len(sim.state.pos)))
    return 1e9 * best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=2_000_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    print(
        f"{'policy':18s} {'-O2 bytes':>9s} {'-Os bytes':>9s} {'decision ns':>11s} {'draws ns':>8s} "
        f"{'resolve ns':>10s} {'micro step ns':>13s} {'decision/micro':>14s}",
        flush=True,
    )
    for name, path in POLICIES.items():
        scenario = load_scenario(path)
        policy = from_scenario(scenario, r_e=R_E.get(name))
        with tempfile.TemporaryDirectory() as tmp:
            directory = Path(tmp)
            export_c(policy, directory)
            o2, os_ = code_size(directory, "-O2"), code_size(directory, "-Os")
            pair = next((c.reaction for t in program_of(policy).tasks for c in t.pairs), 0)
            ns, draws, resolve = decision_ns(directory, scenario, args.decisions, args.rounds, pair)
        micro = micro_ns(apply_policy(scenario, policy), args.rounds)
        print(
            f"{name:18s} {o2:9d} {os_:9d} {ns:11.1f} {draws:8.1f} {resolve:10.1f} {micro:13.1f} {ns / micro:14.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
