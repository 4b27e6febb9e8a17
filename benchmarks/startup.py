"""Cold and warm start of ``adrswarm run pollination --model macro`` (the README's first command;
``--model micro`` times ``adrswarm run pollination --model micro --seed 1 -p t_end=0.5`` instead).

Each start is a fresh Python process running the command line. Cold: ``NUMBA_CACHE_DIR`` points
to a new, empty directory, so every kernel is compiled (the script checks it: the cold run must
report compilations and the warm run none). Warm: the same command again with that directory.
Each run is split into

* import: the interpreter, adrswarm, its CLI and the modules the run uses;
* compile: the time numba spent compiling (top-level ``numba:compile`` events, which numba sends
  only after its caches missed);
* work: the rest of the model run (the command's own ``wall_time_s`` minus compile);
* other: the remainder (scenario, saving the Result, exit).

Wall seconds and CPU seconds (this process and its threads) are printed, and cold as a ratio to
warm measured in the same invocation; then the compile CPU of the cold run per kernel
(exclusive of the kernels it calls, which numba compiles on the way) and how many signatures
each was compiled for, the costliest first. ``--src DIR`` runs another source tree (for example an
export of an older commit) with ``PYTHONPATH``; ``--repeat N`` takes the minimum over N rounds.

    python benchmarks/startup.py [--model macro|micro] [--src DIR] [--repeat N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_DRIVER = r"""
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
from numba.core import event

compiles = []  # (wall, cpu) of each top-level compilation
depth = [0, 0.0, 0.0]
stack = []  # [name, cpu at start, cpu of nested compilations] of each compilation under way
per_kernel = {}  # module.function -> [compilations, exclusive CPU seconds]

def _name(e):
    f = getattr(e.data.get("dispatcher"), "py_func", None)
    return f"{f.__module__}.{f.__qualname__}" if f is not None else "?"

class Compiles(event.Listener):
    def on_start(self, e):
        if depth[0] == 0:
            depth[1], depth[2] = time.perf_counter(), time.process_time()
        depth[0] += 1
        stack.append([_name(e), time.process_time(), 0.0])

    def on_end(self, e):
        depth[0] -= 1
        name, c0, nested = stack.pop()
        total = time.process_time() - c0
        entry = per_kernel.setdefault(name, [0, 0.0])
        entry[0] += 1
        entry[1] += total - nested
        if stack:
            stack[-1][2] += total
        if depth[0] == 0:
            compiles.append((time.perf_counter() - depth[1], time.process_time() - depth[2]))

event.register("numba:compile", Compiles())
from adrswarm.cli import main
import adrswarm.simulate, adrswarm.result, adrswarm.scenarios
if sys.argv[3] == "macro":  # argv: OUT --model MODEL ...
    import adrswarm.macro.run, adrswarm.macro.fv.run
else:
    import adrswarm.micro.run
t1, c1 = time.perf_counter(), time.process_time()
out = sys.argv[1]
try:
    main(["run", "pollination", "--out", out, "--overwrite", "-q"] + sys.argv[2:])
except SystemExit as exc:
    if exc.code not in (0, None):
        raise
t2, c2 = time.perf_counter(), time.process_time()
record = json.load(open(out + ".json"))
print(json.dumps({
    "import_wall": t1 - t0, "import_cpu": c1 - c0,
    "command_wall": t2 - t1, "command_cpu": c2 - c1,
    "run_wall": record["wall_time_s"],
    "compile_wall": sum(w for w, _ in compiles), "compile_cpu": sum(c for _, c in compiles),
    "n_compiled": len(compiles), "per_kernel": per_kernel,
}))
"""


#: The command line after ``adrswarm run pollination --out F --overwrite -q``, per model.
COMMANDS = {"macro": ["--model", "macro"], "micro": ["--model", "micro", "--seed", "1", "-p", "t_end=0.5"]}


def run_once(cache_dir: Path, out: Path, src: Path | None, model: str) -> dict:
    """One fresh process of the command; its phases, whole wall time and CPU time [s]."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    before = os.times()
    start = time.perf_counter()
    command = [sys.executable, "-c", _DRIVER, str(out), *COMMANDS[model]]
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = os.times()
    if done.returncode != 0:
        raise SystemExit(f"the run failed:\n{done.stderr}")
    phases = json.loads(done.stdout.strip().splitlines()[-1])
    phases["total_wall"] = wall
    user = after.children_user - before.children_user
    phases["total_cpu"] = user + after.children_system - before.children_system
    phases["work_wall"] = phases["run_wall"] - phases["compile_wall"]
    phases["other_wall"] = phases["command_wall"] - phases["run_wall"]
    return phases


def one_round(src: Path | None, model: str) -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory(prefix="adrswarm-startup-") as tmp:
        cache, out = Path(tmp) / "numba-cache", Path(tmp) / "run.nc"
        cold = run_once(cache, out, src, model)
        warm = run_once(cache, out, src, model)
    if cold["n_compiled"] == 0:
        raise SystemExit("the cold run compiled nothing: NUMBA_CACHE_DIR did not force a recompile")
    if warm["n_compiled"] != 0:
        raise SystemExit(f"the warm run compiled {warm['n_compiled']} functions: the on-disk cache missed")
    return cold, warm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=sorted(COMMANDS), default="macro")
    parser.add_argument("--src", type=Path, default=None, help="source tree to run (default: the installed adrswarm)")
    parser.add_argument("--repeat", type=int, default=1, help="rounds; the minimum of each figure is reported")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    rounds = [one_round(args.src, args.model) for _ in range(args.repeat)]
    per_kernel = rounds[0][0].pop("per_kernel")
    for r in rounds:
        r[0].pop("per_kernel", None), r[1].pop("per_kernel", None)
    cold = {k: min(r[0][k] for r in rounds) for k in rounds[0][0]}
    warm = {k: min(r[1][k] for r in rounds) for k in rounds[0][1]}
    print(
        f"adrswarm run pollination {' '.join(COMMANDS[args.model])}: cold (new NUMBA_CACHE_DIR) and warm start, "
        f"min of {args.repeat} round(s), src {args.src or 'installed'}"
    )
    print(f"{'':22}{'cold':>10}{'warm':>10}{'cold/warm':>11}")
    rows = [
        ("total wall [s]", "total_wall"),
        ("total CPU [s]", "total_cpu"),
        ("  import [s]", "import_wall"),
        ("  compile [s]", "compile_wall"),
        ("  compile CPU [s]", "compile_cpu"),
        ("  work [s]", "work_wall"),
        ("  other [s]", "other_wall"),
    ]
    for label, key in rows:
        ratio = cold[key] / warm[key] if warm[key] > 0 else float("nan")
        print(f"{label:22}{cold[key]:10.2f}{warm[key]:10.2f}{ratio:11.2f}")
    print(f"{'functions compiled':22}{cold['n_compiled']:10d}{warm['n_compiled']:10d}")
    print("compile CPU per kernel, cold run (first round; exclusive of the kernels it calls):")
    for name, (n, cpu) in sorted(per_kernel.items(), key=lambda kv: -kv[1][1])[:25]:
        print(f"  {cpu:7.2f} s  {n:3d} signature(s)  {name}")
    if args.json is not None:
        record = {"model": args.model, "cold": cold, "warm": warm, "rounds": args.repeat, "per_kernel": per_kernel}
        args.json.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
