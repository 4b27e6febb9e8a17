"""Speed of the macro (SPH) model on the paper's pollination setup (model.md 5.5).

Prints a table and a JSON line with:
- JIT warm-up: imports + build + first step in a fresh process with an empty numba cache
  directory, then in a second process (which must load the cache: 0 functions compiled);
- the time per explicit Euler step at dt = 0.002 s (53 x 35 + 101 x 37 particles) over the
  paper's Fig. 5 window (201 iterations from t = 1.6 s), best and median of repeated blocks,
  wall clock and CPU time of this process (the machine is shared);
- the whole 6.2 s flight through ``adrswarm.simulate`` with Euler (the paper) and with RK4 at
  dt = 0.02 and 0.05 s, and how far each one's final masses are from RK4 at dt = 0.005 s.

Run: ``python benchmarks/macro.py [--repeats N] [--steps N] [--quick]`` (one thread).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

WARMUP = r"""
import time
t0 = time.perf_counter()
from adrswarm.scenarios import pollination
from adrswarm.macro.sph import run as solver
from adrswarm.numerics import TABLEAUX
sc = pollination("par1")
system = solver.build_system(sc, sc.options.macro)
state = system.step(0.0, system.initial_state(), 0.002, TABLEAUX["euler"])
system.sample(state, sc.grid.centers())
print(time.perf_counter() - t0)
"""


def warmup(cache_dir: str) -> tuple[float, int]:
    """Seconds for imports + build + first step in a fresh process with numba's cache in
    cache_dir, and how many functions that process compiled (numba's "data saved" lines)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, NUMBA_DEBUG_CACHE="1")
    out = subprocess.run([sys.executable, "-c", WARMUP], capture_output=True, text=True, check=True, env=env)
    compiled = sum("data saved" in line for line in (out.stdout + out.stderr).splitlines())
    return float(out.stdout.strip().splitlines()[-1]), compiled


def per_step(steps: int, repeats: int) -> dict:
    """Time per Euler step over the paper's Fig. 5 window: ``steps`` (default 201) iterations
    from t = 1.6 s, repeated from the same state."""
    from adrswarm.macro.sph import run as solver
    from adrswarm.numerics import TABLEAUX
    from adrswarm.scenarios import pollination

    sc = pollination("par1")
    system = solver.build_system(sc, sc.options.macro)
    tab = TABLEAUX["euler"]
    start, t0, dt = system.initial_state(), 0.0, 0.002
    for _ in range(800):  # to t = 1.6 s: the robots are among the first flowers
        start = system.step(t0, start, dt, tab)
        t0 += dt
    wall, cpu = [], []
    for _ in range(repeats):
        state, t = start, t0
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            state = system.step(t, state, dt, tab)
            t += dt
        wall.append((time.perf_counter() - w0) / steps)
        cpu.append((time.process_time() - c0) / steps)
    return {
        "particles": [s.n for s in system.sets],
        "steps": steps,
        "wall_best_ms": 1e3 * min(wall),
        "wall_median_ms": 1e3 * float(np.median(wall)),
        "cpu_best_ms": 1e3 * min(cpu),
        "cpu_median_ms": 1e3 * float(np.median(cpu)),
    }


def flight(**options) -> tuple[dict, object]:
    import adrswarm
    from adrswarm.scenarios import pollination

    sc = pollination("par1", output_every=0.1)
    w0, c0 = time.perf_counter(), time.process_time()
    res = adrswarm.simulate(sc, model="macro", **options)
    return {
        "wall_s": time.perf_counter() - w0,
        "cpu_s": time.process_time() - c0,
        "steps": int(res.attrs["n_steps"]),
        "stepping_s": float(res.attrs["stepping_time_s"]),
    }, res


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=201, help="Euler steps per timed block (Fig. 5: 201)")
    parser.add_argument("--quick", action="store_true", help="skip the fine-step RK4 reference")
    args = parser.parse_args(argv)
    import numba

    numba.set_num_threads(1)
    report = {"threads": numba.get_num_threads()}
    with tempfile.TemporaryDirectory() as cache:
        # A fresh cache directory: the first process compiles everything, the second loads it.
        report["warmup_first_process_s"], report["compiled_first_process"] = warmup(cache)
        report["warmup_second_process_s"], report["compiled_second_process"] = warmup(cache)
    report["euler_step"] = per_step(args.steps, args.repeats)
    report["flight_euler"], euler = flight(method="paper")
    report["flight_rk4_dt0.02"], rk4 = flight(method="sph", integrator="rk4", dt=0.02)
    report["flight_rk4_dt0.05"], rk4_coarse = flight(method="sph", integrator="rk4", dt=0.05)
    species = ["B3", "P1", "P2", "W"]
    final = {s: float(rk4["mass"].sel(species=s)[-1]) for s in species}
    if not args.quick:
        _, ref = flight(method="sph", integrator="rk4", dt=0.005)
        for name, res in (("euler", euler), ("rk4_dt0.02", rk4), ("rk4_dt0.05", rk4_coarse)):
            report[f"max_rel_mass_error_{name}"] = max(
                abs(float(res["mass"].sel(species=s)[-1]) / float(ref["mass"].sel(species=s)[-1]) - 1) for s in species
            )
    report["final_masses_euler"] = {s: float(euler["mass"].sel(species=s)[-1]) for s in euler["species"].values}
    report["final_masses_rk4_dt0.02"] = final

    step = report["euler_step"]
    print(f"macro SPH benchmark (pollination par1, particles {step['particles']}, threads {report['threads']})")
    print(
        f"  JIT warm-up, 1st process   {report['warmup_first_process_s']:8.3f} s "
        f"(empty cache: {report['compiled_first_process']} functions compiled)"
    )
    print(
        f"  JIT warm-up, 2nd process   {report['warmup_second_process_s']:8.3f} s "
        f"({report['compiled_second_process']} compiled: cache loaded)"
    )
    print(
        f"  Euler step (dt = 0.002 s)  {step['wall_best_ms']:8.3f} ms best, {step['wall_median_ms']:.3f} ms median "
        f"(CPU {step['cpu_best_ms']:.3f} / {step['cpu_median_ms']:.3f} ms)   target <= 1 ms"
    )
    flights = (
        ("flight_euler", "flight 6.2 s, Euler 0.002"),
        ("flight_rk4_dt0.02", "flight 6.2 s, RK4 0.02"),
        ("flight_rk4_dt0.05", "flight 6.2 s, RK4 0.05"),
    )
    for key, label in flights:
        f = report[key]
        print(
            f"  {label:<26} {f['wall_s']:8.3f} s wall ({f['cpu_s']:.3f} s CPU, {f['steps']} steps, "
            f"stepping {f['stepping_s']:.3f} s)   target <= 2 s"
        )
    for name in ("euler", "rk4_dt0.02", "rk4_dt0.05"):
        if f"max_rel_mass_error_{name}" in report:
            print(
                f"  max rel. error of final B3/P1/P2/W masses vs RK4 dt=0.005, {name}: "
                f"{report[f'max_rel_mass_error_{name}']:.2e}"
            )
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
