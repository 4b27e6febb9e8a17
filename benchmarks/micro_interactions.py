"""Cost of reactions between two robots in the micro model (docs/model.md 2.6).

A periodic 2-D box of searchers S and carriers C (half each, ``D = 0.01``, ``dt = 0.01``) at a
density that puts on average one carrier within a sensing radius ``sigma`` of each searcher, with
the recruitment ``S + C -> C + C`` (per-pair step probability 1e-3). For each N and encounter
mode the table gives ns per robot-step (wall and process CPU) of the run with the reaction and of
the same swarm without it (no reactions: motion only), and their ratio. The two runs alternate
in rounds and the fastest round of each is kept, so other jobs on the machine bias both alike.
``cells`` is the share of the robot cell list's rebuild (the counting sort alone, timed on the
same positions) in the step with the reaction.

Usage: ``python benchmarks/micro_interactions.py [--quick] [--threads T] [--json out.json]``
(``--quick``: N = 1e5 only).
"""

from __future__ import annotations

import argparse
import json
import math
import time

from adrswarm.atomic import write_text
from micro import best_ns_per_robot_step  # benchmarks/micro.py: the same interleaved timing

DENSITY = 1.0 / (math.pi * 2e-4)  # carriers per unit area: one within sigma = sqrt(2 D dt) of a searcher
PAIR_PROBABILITY = 1e-3


def scenario(n_robots: int, recruit: bool):
    from adrswarm import Scenario

    side = math.sqrt(n_robots / 2 / DENSITY)
    box = {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [side, side]}
    mass = 1.0 / n_robots
    sigma2 = 2 * 0.01 * 0.01
    k = PAIR_PROBABILITY * math.pi * sigma2 / (mass * 0.01)  # c_d dt = k m dt / V_e
    return Scenario.from_dict(
        {
            "domain": {"lower": [0.0, 0.0], "upper": [side, side], "boundary": "periodic"},
            "motions": {"m": {"velocity": [0.0, 0.0], "D_act": 0.01}},
            "species": [{"name": "S", "motion": "m"}, {"name": "C", "motion": "m"}],
            "reactions": [{"equation": "S + C -> C + C", "k": k}] if recruit else [],
            "initial": [
                {"species": "S", "region": box, "count": n_robots // 2},
                {"species": "C", "region": box, "count": n_robots - n_robots // 2},
            ],
            "population": {"mass": mass},
            "time": {"dt": 0.01, "t_end": 1000.0},
            "output": {"cells": [8, 8]},
        }
    )


def measure(n_robots: int, encounter: str, threads: int, rounds: int, steps: int) -> dict:
    from adrswarm._jit import set_threads
    from adrswarm.micro import compiled
    from adrswarm.micro.run import Simulation
    from adrswarm.options import MicroOptions

    set_threads(threads)
    options = MicroOptions(encounter=encounter, threads=threads)
    sims = {name: Simulation(scenario(n_robots, name == "with"), options, seed=1) for name in ("with", "without")}
    for sim in sims.values():
        sim.advance(1)  # compiled outside the timing
    best = best_ns_per_robot_step(sims, n_robots, steps, rounds)
    sim, st = sims["with"], sims["with"].state
    _, cells = sim.pairs
    cell_ns = math.inf
    for _ in range(rounds):
        wall0 = time.perf_counter()
        for _ in range(steps):
            compiled.build_robot_cells(st.pos, st.spc, st.status, cells)
        cell_ns = min(cell_ns, (time.perf_counter() - wall0) / (n_robots * steps) * 1e9)
    out = {
        "n_robots": n_robots,
        "encounter": encounter,
        "threads": threads,
        "steps": steps,
        "rounds": rounds,
        "with": best["with"],
        "without": best["without"],
        "cells_wall_ns": cell_ns,
        "conflicts": int(st.conflicts),
        "carriers": int((st.spc == 1).sum()),
    }
    for k in ("wall", "cpu"):
        out[f"{k}_ratio"] = best["with"][f"{k}_ns"] / best["without"][f"{k}_ns"]
    out["cells_share"] = cell_ns / best["with"]["wall_ns"]
    return out


def main(argv=None) -> list[dict]:
    import numba

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 1e5 only")
    parser.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)
    sizes = [100_000] if args.quick else [100_000, 1_000_000]
    rows = []
    print(
        f"{'N':>9} {'encounter':>9} {'with ns':>8} {'without ns':>10} {'ratio':>6} {'cpu ratio':>9} "
        f"{'cells':>6}  (ns per robot-step, wall; {args.threads} threads)"
    )
    for n in sizes:
        for encounter in ("policy", "shortcut"):
            r = measure(n, encounter, args.threads, rounds=3, steps=max(5, 2_000_000 // n))
            rows.append(r)
            print(
                f"{n:>9} {encounter:>9} {r['with']['wall_ns']:>8.1f} {r['without']['wall_ns']:>10.1f} "
                f"{r['wall_ratio']:>6.2f} {r['cpu_ratio']:>9.2f} {r['cells_share']:>6.1%}",
                flush=True,
            )
    if args.json:
        write_text(args.json, json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
