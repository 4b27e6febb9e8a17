"""Obstacles: the micro step's cost among walls, and the accuracy and cost table of issue 23.

Figures (``python benchmarks/obstacles.py [--quick] [--json out.json]``):

* **micro cost**: ns per robot-step of the pollination swarm (Par 1, flying between rows) among
  10 octagons (8 edges each) in two layouts (``LAYOUTS``), against the same swarm without them,
  rounds interleaved and the fastest of each kept (``best_ns_per_robot_step`` of ``micro.py``),
  so other jobs on the machine bias all alike; the ratios are the figures (the issue asks <= 1.5).
* **accuracy and cost** (see :func:`accuracy_table`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

#: Two layouts of 10 regular octagons (radius 0.5 ft, 8 edges each) for the swarm of micro.py's
#: GAP_HIVE, which flies from x = 10..12 to 14..16 (y = 7..10) in the 0.5 s timed:
#: "orchard": spread over the gaps between the rows of plants (2 in the swarm's path: a third
#: of its width meets one and is held against it by the drift); "wall": a column of them right
#: across its path (the worst case: four fifths of the swarm pressed against walls every step).
LAYOUTS = {
    "orchard": [(13.0, 8.5), (15.0, 3.0), (13.0, 15.0), (25.0, 3.0), (25.0, 9.0), (25.0, 15.0), (37.0, 3.0),
                (37.0, 9.0), (37.0, 15.0), (48.0, 9.0)],
    "wall": [(x, y) for x in (13.0, 15.0) for y in (6.5, 7.75, 9.0, 10.25, 11.5)],
}


def octagon(c, r=0.5):
    t = 2 * np.pi * (np.arange(8) + 0.5) / 8
    return [[float(c[0] + r * np.cos(u)), float(c[1] + r * np.sin(u))] for u in t]


def micro_cost(n_robots: int, rounds: int, steps: int, threads: int = 1) -> dict:
    """ns per robot-step without obstacles and with each of ``LAYOUTS``, and their ratios."""
    from adrswarm._jit import get_threads, set_threads
    from adrswarm.micro.run import Simulation
    from adrswarm.options import MicroOptions
    from micro import GAP_HIVE, best_ns_per_robot_step, scenario

    before = get_threads()
    set_threads(threads)
    try:
        base = scenario(n_robots, GAP_HIVE, (rounds * steps + 1) * 0.002)
        sims = {"free": Simulation(base, MicroOptions(encounter="shortcut", threads=threads), seed=1)}
        for name, centres in LAYOUTS.items():
            sc = base.replace(obstacles=[{"shape": "polygon", "vertices": octagon(c)} for c in centres])
            sims[name] = Simulation(sc, MicroOptions(encounter="shortcut", threads=threads), seed=1)
        for sim in sims.values():
            sim.advance(1)  # compiled outside the timing
        best = best_ns_per_robot_step(sims, n_robots, steps, rounds)
    finally:
        set_threads(before)
    for name in LAYOUTS:
        for k in ("wall", "cpu"):
            best[name][f"{k}_ratio"] = best[name][f"{k}_ns"] / best["free"][f"{k}_ns"]
    return best


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1e5 robots, fewer rounds")
    parser.add_argument("--rounds", type=int, help="interleaved timing rounds (default 5, 3 with --quick)")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)
    report = {"load_average": os.getloadavg()}
    t0 = time.perf_counter()
    n = 100_000 if args.quick else 1_000_000
    report["micro_cost"] = cost = micro_cost(n, rounds=args.rounds or (3 if args.quick else 5), steps=50)
    print(f"micro step, {n:.0e} robots (pollination swarm between rows), 1 thread, fastest of interleaved rounds:")
    print(f"  without obstacles {cost['free']['cpu_ns']:6.1f} ns per robot-step (cpu)")
    for name in LAYOUTS:
        c = cost[name]
        print(f"  10 octagons, {name:8s} {c['cpu_ns']:6.1f} ns   ratio {c['cpu_ratio']:.2f} "
              f"(wall {c['wall_ratio']:.2f})")
    print("  (the issue asks <= 1.5 with 10 polygons of 8 edges)")
    report["seconds"] = time.perf_counter() - t0
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
