"""Obstacles: the micro step's cost among walls, and the accuracy and cost table of issue 23.

Figures (``python benchmarks/obstacles.py [--quick] [--json out.json]``):

* **micro cost**: ns per robot-step of the pollination swarm (Par 1, flying between rows) among
  10 octagons (8 edges each) in two layouts (``LAYOUTS``), against the same swarm without them,
  rounds interleaved and the fastest of each kept (``best_ns_per_robot_step`` of ``micro.py``),
  so other jobs on the machine bias all alike; the ratios are the figures (the issue asks <= 1.5).
* **accuracy and cost** (:func:`accuracy_table`): on ``examples/pollination-barn.toml`` (P1, P2,
  W at the end) and ``examples/foraging-arena.toml`` (every species' mass at the end), the FV
  model at the examples' ``refine`` against a finer one (the converged PDE, ``--refine-ref``),
  the robots per region (the output cells' masses summed over quarters of the field), a micro
  ensemble (``--seeds`` runs of ``--robots`` robots: mean and standard error over seeds) against
  the FV model, and each flight's wall time against the same flight without obstacles.
* **FV cost** (``--fv-cost REFINE``, :func:`fv_cost`): the barn's FV flight in CPU seconds on
  the active box and on every cell, against the flights without obstacles (flux and default).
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
    "orchard": [
        (13.0, 8.5),
        (15.0, 3.0),
        (13.0, 15.0),
        (25.0, 3.0),
        (25.0, 9.0),
        (25.0, 15.0),
        (37.0, 3.0),
        (37.0, 9.0),
        (37.0, 15.0),
        (48.0, 9.0),
    ],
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


def _masses(r, names):
    return np.array([float(r["mass"].sel(species=n).values[-1]) for n in names])


def _quarters(r, mobile):
    """Robot concentration summed per quarter of the field (2 x 2 blocks of output cells) at the
    end [4]; ``mobile``: the robot species' names."""
    names = list(r["species"].values.astype(str))
    field = r["concentration"].values[-1][[names.index(n) for n in mobile]].sum(axis=0)
    ny, nx = field.shape
    return np.array(
        [
            field[: ny // 2, : nx // 2].sum(),
            field[: ny // 2, nx // 2 :].sum(),
            field[ny // 2 :, : nx // 2].sum(),
            field[ny // 2 :, nx // 2 :].sum(),
        ]
    )


def _fv(s, refine, **fv):
    """An FV run of ``s`` at ``refine`` and its wall seconds."""
    import adrswarm

    t0 = time.perf_counter()
    r = adrswarm.simulate(s.with_options("macro", fv={"refine": refine, **fv}), model="macro", method="fv")
    return r, time.perf_counter() - t0


def accuracy_table(name: str, names, levels, seeds: int, robots: int, log=print) -> dict:
    """One example's rows of the table (see the module docstring): the FV model at each refine
    of ``levels`` (the last is the converged reference), with and without the obstacles (the
    flux scheme both), the micro ensemble against the reference, and the costs."""
    import adrswarm
    from adrswarm.scenario import load_scenario

    s = load_scenario(HERE.parent / "examples" / f"{name}.toml")
    s = s.replace(population={"n_robots": robots})
    free = s.replace(obstacles=[], outline=None, map=None)
    refine = int(s.options.macro.fv.refine)
    conv, conv_free, seconds, seconds_free = [], [], [], []
    for level in levels:
        r, t = _fv(s, level)
        rf, tf = _fv(free, level, advection="flux")
        conv.append((_masses(r, names), _quarters(r, s.mobile_species)))
        conv_free.append(_masses(rf, names))
        seconds.append(t)
        seconds_free.append(tf)
        log(f"  {name}: refine {level}: {t:.1f} s with obstacles, {tf:.1f} s without (flux)", flush=True)
    t0 = time.perf_counter()
    adrswarm.simulate(free, model="macro", method="fv")
    t_default_free = time.perf_counter() - t0
    m_ref, q_ref = conv[-1]
    runs, t_micro, t_micro_free = [], 0.0, 0.0
    for seed in range(seeds):
        t0 = time.perf_counter()
        runs.append(adrswarm.simulate(s, model="micro", seed=seed))
        t_micro += time.perf_counter() - t0
        t0 = time.perf_counter()
        adrswarm.simulate(free, model="micro", seed=seed)
        t_micro_free += time.perf_counter() - t0
        log(f"  {name}: micro seed {seed} done", flush=True)
    m_micro = np.array([_masses(r, names) for r in runs])
    mean = m_micro.mean(axis=0)
    se = m_micro.std(axis=0, ddof=1) / np.sqrt(seeds) if seeds > 1 else 0 * mean
    q_micro = np.mean([_quarters(r, s.mobile_species) for r in runs], axis=0)

    def rel(a, b):
        return list(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))

    at = levels.index(refine) if refine in levels else 0
    return {
        "example": name,
        "species": list(names),
        "levels": list(levels),
        "refine": refine,
        "fv": [list(m) for m, _ in conv],
        "fv_free": [list(m) for m in conv_free],
        "fv_vs_converged": [rel(m, m_ref) for m, _ in conv],
        "fv_free_vs_converged": [rel(m, conv_free[-1]) for m in conv_free],
        "regions_fv_vs_converged": [list(np.abs(q - q_ref) / max(q_ref.sum(), 1e-300)) for _, q in conv],
        "regions_micro_vs_converged": list(np.abs(q_micro - q_ref) / max(q_ref.sum(), 1e-300)),
        "micro_mean": list(mean),
        "micro_se": list(se),
        "micro_vs_fv": rel(mean, m_ref),
        "micro_vs_fv_allowed": list(0.01 + 3 * np.asarray(se) / np.maximum(np.abs(m_ref), 1e-300)),
        "fv_seconds": seconds,
        "fv_free_seconds": seconds_free,
        "fv_cost_ratio": [a / b for a, b in zip(seconds, seconds_free)],
        "fv_default_free_seconds": t_default_free,
        "fv_cost_ratio_default": seconds[at] / t_default_free,
        "micro_seconds": t_micro / seeds,
        "micro_cost_ratio": t_micro / t_micro_free,
    }


def fv_cost(refine: int, log=print) -> dict:
    """CPU seconds of the barn's FV flight at ``refine`` (1 thread, in this process, each kernel
    compiled first): among the obstacles on the active box (the default) and on every cell
    (``threshold = 0``), and without the obstacles by the flux scheme and by the default one;
    P1, P2, W at the end of each."""
    import adrswarm
    from adrswarm.scenario import load_scenario

    s = load_scenario(HERE.parent / "examples" / "pollination-barn.toml")
    free = s.replace(obstacles=[], outline=None, map=None)
    cases = {
        "obstacles, active box": (s, {}),
        "obstacles, every cell": (s, {"threshold": 0.0}),
        "free, flux": (free, {"advection": "flux"}),
        "free, default": (free, {}),
    }
    short = {"dt": 0.002, "t_end": 0.05, "output_every": 0.05}
    out = {}
    for name, (sc, fv) in cases.items():
        sc = sc.with_options("macro", fv={"refine": refine, **fv})
        adrswarm.simulate(sc.replace(time=short), model="macro", method="fv")  # compiled outside the timing
        t0 = time.process_time()
        r = adrswarm.simulate(sc, model="macro", method="fv")
        out[name] = {"cpu_seconds": time.process_time() - t0, "P1 P2 W": list(_masses(r, ("P1", "P2", "W")))}
    ref = out["free, default"]["cpu_seconds"]
    for name, row in out.items():
        row["x_free_default"] = row["cpu_seconds"] / ref
        log(
            f"  refine {refine} {name:22s} cpu {row['cpu_seconds']:7.2f} s  "
            f"{row['x_free_default']:6.2f}x the free default  P1 P2 W {' '.join(f'{m:.6g}' for m in row['P1 P2 W'])}"
        )
    return out


def _print_accuracy(row: dict) -> None:
    levels = row["levels"]
    print(
        f"{row['example']}: micro {row['micro_seconds']:.1f} s per run ({row['micro_cost_ratio']:.2f}x without "
        f"obstacles); FV at the example's refine {row['refine']}: {row['fv_cost_ratio_default']:.2f}x the default "
        "flight without obstacles"
    )
    print("  FV refine:            " + "".join(f"{lv:>10d}" for lv in levels))
    print("  seconds (obstacles):  " + "".join(f"{t:10.1f}" for t in row["fv_seconds"]))
    print("  x same flight, free:  " + "".join(f"{t:10.2f}" for t in row["fv_cost_ratio"]))
    for i, n in enumerate(row["species"]):
        print(f"  {n:3s} FV               " + "".join(f"{m[i]:10.4g}" for m in row["fv"]))
        print("      vs finest        " + "".join(f"{e[i]:10.2%}" for e in row["fv_vs_converged"]))
        print("      free, vs finest  " + "".join(f"{e[i]:10.2%}" for e in row["fv_free_vs_converged"]))
    print(
        "  robots per quarter, worst vs finest: " + "".join(f"{max(e):10.2%}" for e in row["regions_fv_vs_converged"])
    )
    print(f"  micro ensemble against the finest FV ({len(row['species'])} species):")
    print(f"  {'species':8s} {'FV':>10s} {'micro':>10s} {'+-SE':>8s} {'mic-FV':>8s} {'allowed':>8s}")
    for i, n in enumerate(row["species"]):
        print(
            f"  {n:8s} {row['fv'][-1][i]:10.4g} {row['micro_mean'][i]:10.4g} {row['micro_se'][i]:8.2g} "
            f"{row['micro_vs_fv'][i]:8.2%} {row['micro_vs_fv_allowed'][i]:8.2%}"
        )
    print(
        "  robots per quarter, micro vs finest FV: " + ", ".join(f"{e:.2%}" for e in row["regions_micro_vs_converged"])
    )


def _cost(args, report) -> None:
    n = 100_000 if args.quick else 1_000_000
    report["micro_cost"] = cost = micro_cost(n, rounds=args.rounds or (3 if args.quick else 5), steps=50)
    print(f"micro step, {n:.0e} robots (pollination swarm between rows), 1 thread, fastest of interleaved rounds:")
    print(f"  without obstacles {cost['free']['cpu_ns']:6.1f} ns per robot-step (cpu)")
    for name in LAYOUTS:
        c = cost[name]
        print(
            f"  10 octagons, {name:8s} {c['cpu_ns']:6.1f} ns   ratio {c['cpu_ratio']:.2f} (wall {c['wall_ratio']:.2f})"
        )
    print("  (the issue asks <= 1.5 with 10 polygons of 8 edges)")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1e5 robots, fewer rounds")
    parser.add_argument("--rounds", type=int, help="interleaved timing rounds (default 5, 3 with --quick)")
    parser.add_argument("--json", help="write the figures to this file")
    parser.add_argument("--accuracy", action="store_true", help="also the accuracy and cost table (long)")
    parser.add_argument("--levels", type=int, nargs="+", help="FV refine levels, the last the reference")
    parser.add_argument("--only", choices=["pollination-barn", "foraging-arena"], help="one example only")
    parser.add_argument("--no-cost", action="store_true", help="skip the micro step cost")
    parser.add_argument("--seeds", type=int, default=4, help="micro runs per example")
    parser.add_argument("--robots", type=int, default=30_000, help="robots per micro run")
    parser.add_argument("--fv-cost", type=int, metavar="REFINE", help="only the barn's FV flight cost at REFINE (CPU)")
    args = parser.parse_args(argv)
    report = {"load_average": os.getloadavg()}
    t0 = time.perf_counter()
    if args.fv_cost:
        report["fv_cost"] = fv_cost(args.fv_cost)
        args.no_cost = True
    if not args.no_cost:
        _cost(args, report)
    if args.accuracy:
        report["accuracy"] = []
        for name, names in (("pollination-barn", ("P1", "P2", "W")), ("foraging-arena", ("S", "C", "I", "D"))):
            if args.only and name != args.only:
                continue
            levels = args.levels or ([1, 2, 4, 8] if name == "pollination-barn" else [1, 2, 4])
            row = accuracy_table(name, names, levels, args.seeds, args.robots)
            _print_accuracy(row)
            report["accuracy"].append(row)
    report["seconds"] = time.perf_counter() - t0
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
