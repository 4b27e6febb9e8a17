"""Speed and memory of the micro model on the pollination scenario (Par 1, 1e4 flowers per plant).

Prints a table and writes JSON (``--json``). Figures:

* ns per robot-step at N = 1e3 .. 1e6 on 1 thread and on all cores, for a swarm flying over a
  row of plants (every robot searches for flowers: the costly case) and over the gap between
  rows; ``flight`` weights them as a flight does (canopies cover 4 ft of every 12 ft).
  Motion, encounters and binning at every output time (0.1 s) are included; setup is not.
  ``wall`` is elapsed time, ``cpu`` the process CPU time (robust when other jobs share the machine).
* the JIT warm-up: the first run in a fresh process with an empty numba cache (compilation) and
  with the cache filled (a second process must not recompile);
* peak memory per robot: the growth of the peak RSS from 1e6 to 1e7 robots, over 9e6;
* a 1e7-robot run of 100 steps (all cores), and ns per normal draw, ziggurat against Box-Muller
  over the same counter-based generator;
* velocity fields: ns per robot-step of the swarm between rows under a constant velocity, a
  spatially varying one and the foraging rotation (``FIELDS``), each also as a ratio to the
  constant one measured in the same run (rounds interleaved, the fastest round of each kept, so
  other jobs on the machine bias all alike); and the first run of a field scenario in a fresh
  process after a constant one (the kernel is compiled once for every field: no recompilation).
* robot tracks: a whole ``simulate`` run with ``track = MAX_TRACK`` (10 000 robots) against the
  same run untracked, outputs every 5 steps (the tracks are gathered at every output), as wall
  and CPU seconds and their ratio (rounds interleaved, the fastest of each kept).

* ``--against REV [REV ...]``: only the Par 1 flight (row and gap) at 1e5 and 1e6 robots on 1
  and 2 threads, this tree and each REV (a git worktree of that commit, made under the system's
  temporary folder if missing) side by side: one child process per tree holds its compiled
  Simulation, and the parent runs their rounds in turn, keeping each one's fastest round, so
  the load of other jobs biases every tree alike. Printed as ns per robot-step and as the
  ratio to this tree.

Usage: ``python benchmarks/micro.py [--quick] [--fields] [--tracks] [--against REV ...] [--json out.json]``
(``--fields``: only the JIT warm-up and the velocity fields, at 1e6 robots unless ``--quick``;
``--tracks``: only the tracks, at 1e5 robots, 1e6 without ``--quick``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

STEPS = 250  # 0.5 s of flight at dt = 0.002
ROW_HIVE = ((4.0, 7.0), (6.0, 10.0))  # robots start just before the first row (x = 5..9)
GAP_HIVE = ((10.0, 7.0), (12.0, 10.0))  # robots fly between rows 1 and 2 for 0.5 s
FIELDS = {
    "constant": ["8.2", "0.0"],
    "sin": ["8.2", "0.8*sin(0.5*x)"],
    "rotation": ["-0.4 * (y - 5)", "0.4 * (x - 5)"],  # the foraging example's search motion
}


def scenario(n_robots: int, hive, t_end: float):
    from adrswarm.scenarios import pollination

    return pollination("par1", n_robots=n_robots, flowers_per_plant=10_000, hive=hive, t_end=t_end, output_every=0.1)


def time_run(n_robots: int, threads: int, hive, steps: int = STEPS, encounter: str = "shortcut") -> dict:
    """Run ``steps`` steps (binning every 50) and return wall and CPU ns per robot-step."""
    from adrswarm._jit import get_threads, set_threads
    from adrswarm.micro.run import Simulation
    from adrswarm.options import MicroOptions

    before = get_threads()
    set_threads(threads)
    try:
        sc = scenario(n_robots, hive, steps * 0.002)
        sim = Simulation(sc, MicroOptions(encounter=encounter, threads=threads), seed=1)
        sim.advance(1)  # first call of this process's kernels outside the timing
        wall0, cpu0 = time.perf_counter(), time.process_time()
        done = 1
        while done < steps:
            n = min(50, steps - done)
            sim.advance(n)
            sim.bin()
            done += n
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    finally:
        set_threads(before)
    work = n_robots * (steps - 1)
    return {"wall_ns": wall / work * 1e9, "cpu_ns": cpu / work * 1e9}


def best_ns_per_robot_step(sims: dict, n_robots: int, steps: int, rounds: int) -> dict:
    """The fastest of ``rounds`` interleaved rounds of ``steps`` steps of each Simulation in
    ``sims`` (name -> Simulation, already compiled): name -> {"wall_ns", "cpu_ns"} per robot-step."""
    best = {name: {"wall_ns": math.inf, "cpu_ns": math.inf} for name in sims}
    for _ in range(rounds):
        for name, sim in sims.items():
            wall0, cpu0 = time.perf_counter(), time.process_time()
            sim.advance(steps)
            wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
            best[name]["wall_ns"] = min(best[name]["wall_ns"], wall / (n_robots * steps) * 1e9)
            best[name]["cpu_ns"] = min(best[name]["cpu_ns"], cpu / (n_robots * steps) * 1e9)
    return best


def time_fields(n_robots: int, threads: int, rounds: int = 5, steps: int = 10) -> dict:
    """CPU and wall ns per robot-step under each of ``FIELDS`` (the swarm between rows, shortcut
    encounters, no binning), the fastest of ``rounds`` interleaved rounds of ``steps`` steps,
    and each field's ratio to the constant velocity."""
    from adrswarm._jit import get_threads, set_threads
    from adrswarm.micro.run import Simulation
    from adrswarm.options import MicroOptions

    before = get_threads()
    set_threads(threads)
    try:
        base = scenario(n_robots, GAP_HIVE, (rounds * steps + 1) * 0.002)
        motion = base.motions["flight"].model_dump()
        sims = {}
        for name, velocity in FIELDS.items():
            sc = base.replace(motions={"flight": {**motion, "velocity": velocity}})
            sims[name] = Simulation(sc, MicroOptions(encounter="shortcut", threads=threads), seed=1)
            sims[name].advance(1)  # compiled outside the timing
        best = best_ns_per_robot_step(sims, n_robots, steps, rounds)
    finally:
        set_threads(before)
    for name in FIELDS:
        for k in ("wall", "cpu"):
            best[name][f"{k}_ratio"] = best[name][f"{k}_ns"] / best["constant"][f"{k}_ns"]
    return best


def time_tracks(n_robots: int, rounds: int = 3, steps: int = 100) -> dict:
    """Wall and CPU s of a ``simulate`` run of ``steps`` steps (outputs every 5) with and without
    ``track = MAX_TRACK``, the fastest of ``rounds`` interleaved rounds, and tracked / untracked."""
    from adrswarm.options.micro import MAX_TRACK
    from adrswarm.simulate import simulate

    sc = scenario(n_robots, ROW_HIVE, steps * 0.002).replace(
        time={"dt": 0.002, "t_end": steps * 0.002, "output_every": 5 * 0.002}
    )
    track = min(MAX_TRACK, n_robots)
    cases = {"untracked": {}, "tracked": {"track": track}}
    for options in cases.values():
        simulate(sc.replace(time={"dt": 0.002, "t_end": 0.002}), model="micro", seed=1, **options)  # compile
    best = {name: {"wall_s": math.inf, "cpu_s": math.inf} for name in cases}
    for _ in range(rounds):
        for name, options in cases.items():
            wall0, cpu0 = time.perf_counter(), time.process_time()
            r = simulate(sc, model="micro", seed=1, **options)
            best[name]["wall_s"] = min(best[name]["wall_s"], time.perf_counter() - wall0)
            best[name]["cpu_s"] = min(best[name]["cpu_s"], time.process_time() - cpu0)
    # One gather of the tracks on its own, against one step of the same swarm (fastest of 20 each).
    from adrswarm.micro.run import Simulation
    from adrswarm.micro.tracks import chosen_robots, snapshot
    from adrswarm.options import MicroOptions

    sim = Simulation(sc, MicroOptions(), seed=1)
    sim.advance(1)
    ids = chosen_robots(n_robots, track, 1)
    gather, step = math.inf, math.inf
    for _ in range(20):
        t0 = time.perf_counter()
        snapshot(sim.state.pos, sim.state.spc, sim.state.status, ids)
        t1 = time.perf_counter()
        sim.advance(1)
        gather, step = min(gather, t1 - t0), min(step, time.perf_counter() - t1)
    return {
        "n": n_robots,
        "track": track,
        "outputs": int(r.sizes["time"]),
        "steps": steps,
        **best,
        "wall_ratio": best["tracked"]["wall_s"] / best["untracked"]["wall_s"],
        "cpu_ratio": best["tracked"]["cpu_s"] / best["untracked"]["cpu_s"],
        "gather_ms": gather * 1e3,
        "step_ms": step * 1e3,
        "gather_per_step": gather / step,
    }


def sampler_speed(n: int = 20_000_000) -> dict:
    """ns per N(0,1) draw: ziggurat vs Box-Muller, both over the counter-based splitmix stream."""
    from adrswarm._jit import jit
    from adrswarm.micro.random import next_normal, next_uniform, step_key, stream_start

    @jit(cache=False)
    def ziggurat(n, key):
        total = 0.0
        k = step_key(key, 7)
        for i in range(n // 2):
            st = stream_start(k, i)
            z, st = next_normal(st)
            total += z
            z, st = next_normal(st)
            total += z
        return total

    @jit(cache=False)
    def box_muller(n, key):
        total = 0.0
        k = step_key(key, 7)
        for i in range(n // 2):
            st = stream_start(k, i)
            u1, st = next_uniform(st)
            u2, st = next_uniform(st)
            rad = math.sqrt(-2.0 * math.log(1.0 - u1))
            total += rad * math.cos(2.0 * math.pi * u2) + rad * math.sin(2.0 * math.pi * u2)
        return total

    key = np.uint64(3)
    ziggurat(10, key)
    box_muller(10, key)
    out = {}
    for name, call in (("ziggurat", lambda: ziggurat(n, key)), ("box_muller", lambda: box_muller(n, key))):
        t0 = time.process_time()
        call()
        out[name] = (time.process_time() - t0) / n * 1e9
    return out


def _child(code: str, env: dict | None = None) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON line last."""
    full = dict(os.environ, **(env or {}))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=full, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


_WARMUP = """
import json, time
t0 = time.perf_counter()
import adrswarm
from adrswarm.scenarios import pollination
sc = pollination("par1", n_robots=1000, flowers_per_plant=1000, t_end=0.01, output_every=0.01)
t1 = time.perf_counter()
adrswarm.simulate(sc, model="micro", seed=1)
t2 = time.perf_counter()
adrswarm.simulate(sc, model="micro", seed=1)
t3 = time.perf_counter()
wind = sc.replace(motions={"flight": {**sc.motions["flight"].model_dump(), "velocity": ["8.2", "0.8*sin(0.5*x)"]}})
adrswarm.simulate(wind, model="micro", seed=1)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_run_s": t2 - t1, "second_run_s": t3 - t2, "field_run_s": t4 - t3}))
"""

_MEMORY = """
import json, resource, sys, time
sys.path.insert(0, {here!r})
from micro import scenario, GAP_HIVE
from adrswarm.options import MicroOptions
from adrswarm.micro.run import Simulation
n = {n}
sc = scenario(n, GAP_HIVE, 0.2)
t0 = time.perf_counter()
sim = Simulation(sc, MicroOptions(), seed=1)
t1 = time.perf_counter()
for _ in range(2):
    sim.advance(50)
    sim.bin()
t2 = time.perf_counter()
print(json.dumps({{"n": n, "maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "setup_s": t1 - t0, "run_100_steps_s": t2 - t1}}))
"""


# One tree's side of --against: builds the Simulations, then for each line "name steps" on stdin
# runs those steps and prints their wall and CPU seconds. Imports cover older trees' layouts.
_SIDE = """
import json, sys
sys.path.insert(0, {here!r})
import time
from micro import scenario, ROW_HIVE, GAP_HIVE
try:
    from adrswarm.micro.run import Simulation
except ImportError:
    from adrswarm.micro.simulator import Simulation
try:
    from adrswarm.options import MicroOptions
except ImportError:
    from adrswarm.micro.options import MicroOptions
from adrswarm._jit import set_threads
n, threads = {n}, {threads}
set_threads(threads)
sims = {{}}
for name, hive in (("row", ROW_HIVE), ("gap", GAP_HIVE)):
    sims[name] = Simulation(scenario(n, hive, 0.5), MicroOptions(threads=threads), seed=1)
    sims[name].advance(1)  # compiled (or loaded) outside the timing
print("ready", flush=True)
for line in sys.stdin:
    name, steps = line.split()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    sims[name].advance(int(steps))
    print(json.dumps({{"wall": time.perf_counter() - wall0, "cpu": time.process_time() - cpu0}}), flush=True)
"""


def _worktree(rev: str) -> str:
    """The src folder of a git worktree of ``rev`` (made once, under the temporary folder); a
    folder holding a checkout is taken as it is."""
    if os.path.isdir(os.path.join(rev, "src", "adrswarm")):
        return os.path.join(os.path.abspath(rev), "src")
    root = subprocess.run(
        ["git", "rev-parse", "--show-toplevel"],
        capture_output=True,
        text=True,
        check=True,
        cwd=os.path.dirname(os.path.abspath(__file__)),
    ).stdout.strip()
    full = subprocess.run(["git", "rev-parse", rev], capture_output=True, text=True, check=True, cwd=root).stdout
    path = os.path.join(tempfile.gettempdir(), f"adrswarm-{full.strip()[:12]}")
    if not os.path.isdir(path):
        subprocess.run(["git", "worktree", "add", "--detach", path, rev], capture_output=True, check=True, cwd=root)
    return os.path.join(path, "src")


def time_against(
    revs: list[str], sizes=(100_000, 1_000_000), thread_counts=(1, 2), rounds: int = 5, steps: int = 20
) -> list[dict]:
    """ns per robot-step of this tree and of each rev, measured side by side (see the docstring)."""
    here = os.path.dirname(os.path.abspath(__file__))
    trees = {"this": os.path.join(os.path.dirname(here), "src")}
    trees.update({os.path.basename(rev.rstrip("/")): _worktree(rev) for rev in revs})
    rows = []
    for n in sizes:
        for threads in thread_counts:
            sides = {}
            for name, src in trees.items():
                env = dict(os.environ, PYTHONPATH=src, NUMBA_NUM_THREADS=str(max(thread_counts)))
                sides[name] = subprocess.Popen(
                    [sys.executable, "-c", _SIDE.format(here=here, n=n, threads=threads)],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    text=True,
                    env=env,
                )
            for proc in sides.values():
                while proc.stdout.readline().strip() != "ready":
                    if proc.poll() is not None:
                        raise RuntimeError("a side of --against failed to start")
            best = {(tree, hive, k): math.inf for tree in sides for hive in ("row", "gap") for k in ("wall", "cpu")}
            for _ in range(rounds):
                for tree, proc in sides.items():
                    for hive in ("row", "gap"):
                        proc.stdin.write(f"{hive} {steps}\n")
                        proc.stdin.flush()
                        got = json.loads(proc.stdout.readline())
                        for k in ("wall", "cpu"):
                            best[tree, hive, k] = min(best[tree, hive, k], got[k] / (n * steps) * 1e9)
            for proc in sides.values():
                proc.stdin.close()
                proc.wait()
            done = []
            for tree in sides:
                row = {k: best[tree, "row", k] for k in ("wall", "cpu")}
                gap = {k: best[tree, "gap", k] for k in ("wall", "cpu")}
                flight = {k: (row[k] + 2 * gap[k]) / 3 for k in row}
                done.append({"tree": tree, "n": n, "threads": threads, "row": row, "gap": gap, "flight": flight})
            _print_against(done, header=not rows)  # as each (N, threads) finishes
            rows += done
    return rows


def _print_against(rows: list[dict], header: bool = True) -> None:
    mine = {(r["n"], r["threads"]): r for r in rows if r["tree"] == "this"}
    if header:
        print("tree          N  threads  flight wall ns (x this)  row wall  gap wall  flight cpu ns (x this)")
    for r in rows:
        ref = mine[r["n"], r["threads"]]
        print(
            f"{r['tree'][:10]:10s} {r['n']:>9,} {r['threads']:>3}  {r['flight']['wall']:8.1f} "
            f"({r['flight']['wall'] / ref['flight']['wall']:.3f})  {r['row']['wall']:8.1f}  {r['gap']['wall']:8.1f}"
            f"  {r['flight']['cpu']:8.1f} ({r['flight']['cpu'] / ref['flight']['cpu']:.3f})",
            flush=True,
        )


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N up to 1e5 and no 1e7 run")
    parser.add_argument("--fields", action="store_true", help="only the JIT warm-up and the velocity fields")
    parser.add_argument("--tracks", action="store_true", help="only the cost of robot tracks")
    parser.add_argument("--against", nargs="+", metavar="REV", help="only this tree against these git revisions")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of --against (the fastest is kept)")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)
    if args.against:
        sizes = (100_000,) if args.quick else (100_000, 1_000_000)
        report = {"load_average": os.getloadavg(), "against": time_against(args.against, sizes, rounds=args.rounds)}
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(report, fh, indent=2)
        return report
    if args.tracks:
        report = {"load_average": os.getloadavg(), "tracks": time_tracks(100_000 if args.quick else 1_000_000)}
        _print_tracks(report["tracks"])
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(report, fh, indent=2)
        return report
    import numba

    cores = numba.config.NUMBA_NUM_THREADS
    sizes = [] if args.fields else [1_000, 10_000, 100_000] + ([] if args.quick else [1_000_000])
    report = {"cores": cores, "steps": STEPS, "load_average": os.getloadavg(), "speed": []}

    here = os.path.dirname(os.path.abspath(__file__))
    with tempfile.TemporaryDirectory() as cache:
        cold = _child(_WARMUP, {"NUMBA_CACHE_DIR": cache})
        warm = _child(_WARMUP, {"NUMBA_CACHE_DIR": cache})
    report["jit"] = {
        "cold_first_run_s": cold["first_run_s"],
        "cached_first_run_s": warm["first_run_s"],
        "compiled_second_run_s": warm["second_run_s"],
        "cold_field_after_s": cold["field_run_s"],
        "cached_field_after_s": warm["field_run_s"],
    }

    field_n = 100_000 if args.quick else 1_000_000
    report["fields"] = {"n": field_n, "threads": cores, "timing": time_fields(field_n, cores)}
    for name, f in report["fields"]["timing"].items():
        print(
            f"fields N={field_n:,} threads={cores}: {name:9s} {f['cpu_ns']:6.1f} ns cpu ({f['cpu_ratio']:.2f}x), "
            f"{f['wall_ns']:6.1f} ns wall ({f['wall_ratio']:.2f}x)",
            flush=True,
        )

    for n in sizes:
        for threads in sorted({1, cores}):
            row = time_run(n, threads, ROW_HIVE)
            gap = time_run(n, threads, GAP_HIVE)
            flight = {k: (row[k] + 2 * gap[k]) / 3 for k in row}
            report["speed"].append({"n": n, "threads": threads, "row": row, "gap": gap, "flight": flight})
            print(
                f"N={n:>9,} threads={threads}: row {row['wall_ns']:7.1f} ns wall ({row['cpu_ns']:6.1f} cpu), "
                f"gap {gap['wall_ns']:7.1f} ({gap['cpu_ns']:6.1f}), flight {flight['wall_ns']:7.1f} "
                f"({flight['cpu_ns']:6.1f})",
                flush=True,
            )

    report["tracks"] = time_tracks(100_000 if args.quick else 1_000_000)
    report["sampler_ns"] = sampler_speed()
    if not (args.quick or args.fields):
        small = _child(_MEMORY.format(here=here, n=1_000_000))
        big = _child(_MEMORY.format(here=here, n=10_000_000))
        per_robot = (big["maxrss_kb"] - small["maxrss_kb"]) * 1024 / 9e6
        report["memory"] = {
            "maxrss_1e6_kb": small["maxrss_kb"],
            "maxrss_1e7_kb": big["maxrss_kb"],
            "bytes_per_robot": per_robot,
            "run_1e7_100_steps_s": big["run_100_steps_s"],
            "setup_1e7_s": big["setup_s"],
        }

    _print_table(report)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


def _print_table(r: dict) -> None:
    print(
        f"\nmicro model, pollination Par 1, 1e4 flowers/plant, {r['steps']} steps; "
        f"{r['cores']} cores, load average {r['load_average'][0]:.1f}"
    )
    print("ns per robot-step (wall / cpu):")
    print(f"{'N':>10} {'threads':>7} {'over a row':>17} {'between rows':>17} {'flight mean':>17}")
    for s in r["speed"]:
        cells = [f"{s[k]['wall_ns']:7.1f} / {s[k]['cpu_ns']:6.1f}" for k in ("row", "gap", "flight")]
        print(f"{s['n']:>10,} {s['threads']:>7} " + " ".join(f"{c:>17}" for c in cells))
    j = r["jit"]
    print(
        f"JIT warm-up: first run {j['cold_first_run_s']:.1f} s with an empty cache, "
        f"{j['cached_first_run_s']:.2f} s in a second process (cache), {j['compiled_second_run_s']:.3f} s after"
    )
    print(
        f"  field scenario after a constant one in the same process: {j['cold_field_after_s']:.3f} s "
        f"(empty cache), {j['cached_field_after_s']:.3f} s (cache)"
    )
    f = r["fields"]
    print(
        f"velocity fields, swarm between rows, N={f['n']:,}, {f['threads']} threads (fastest of 5 interleaved "
        f"rounds), ns per robot-step cpu / wall and ratio to the constant velocity:"
    )
    for name, v in f["timing"].items():
        print(
            f"  {name:9s} {' '.join(FIELDS[name]):32s} {v['cpu_ns']:6.1f} / {v['wall_ns']:6.1f}  "
            f"{v['cpu_ratio']:.2f}x / {v['wall_ratio']:.2f}x"
        )
    _print_tracks(r["tracks"])
    z = r["sampler_ns"]
    print(f"normal sampler: ziggurat {z['ziggurat']:.2f} ns, Box-Muller {z['box_muller']:.2f} ns per draw (1 thread)")
    if "memory" in r:
        m = r["memory"]
        print(
            f"peak memory: {m['bytes_per_robot']:.1f} bytes per robot (RSS 1e6: {m['maxrss_1e6_kb'] / 1024:.0f} MB, "
            f"1e7: {m['maxrss_1e7_kb'] / 1024:.0f} MB); 1e7 robots x 100 steps: {m['run_1e7_100_steps_s']:.1f} s "
            f"(setup {m['setup_1e7_s']:.1f} s)"
        )


def _print_tracks(t: dict) -> None:
    print(
        f"robot tracks: N={t['n']:,}, {t['steps']} steps, {t['outputs']} outputs: untracked "
        f"{t['untracked']['wall_s']:.3f} s wall / {t['untracked']['cpu_s']:.3f} s cpu, track={t['track']:,} "
        f"{t['tracked']['wall_s']:.3f} / {t['tracked']['cpu_s']:.3f} s: {t['wall_ratio']:.3f}x wall, "
        f"{t['cpu_ratio']:.3f}x cpu; one gather of the tracks {t['gather_ms']:.2f} ms = "
        f"{t['gather_per_step']:.4f} of one step ({t['step_ms']:.1f} ms)"
    )


if __name__ == "__main__":
    main()
