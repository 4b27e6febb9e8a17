"""Time a sweep of 15 model runs (pollination, k = 1..15, objective ratio@6.2) on Dask, against a
single in-process run measured in the same run.

    python benchmarks/sweep.py                          # macro model; threads x2, processes x1, x2
    python benchmarks/sweep.py --config threads:2 --repeat 5
    python benchmarks/sweep.py --model wellmixed --config threads:1 threads:2 processes:2
    python benchmarks/sweep.py --scenario examples/pollination-wind.toml --vary "reactions[0].k" \
        --config threads:2                              # a general-motion sweep

Baselines (median of --repeat runs after one warm-up, in this process, numba threads as each
task of a 2-worker cluster gets them, i.e. cores // 2): one flight with the scenario's default
outputs (every 0.1 s) and one with only the outputs the objective reads (what a study runs).

Each sweep runs with the cache off, in a fresh LocalCluster (``threads:N``: N worker threads in
this process, the default of ``adrswarm.design``; ``processes:N``: N worker processes over TLS),
and its wall time includes starting and closing the cluster; ``threads:N:reuse`` runs in one
cluster started beforehand (its start is timed apart). Every figure is the median over
--repeat sweeps and is also given as a ratio to the trimmed baseline. Prints one JSON line per
configuration and a table.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import statistics
import time


def _median_time(func, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    from adrswarm import simulate
    from adrswarm._jit import get_threads, set_threads
    from adrswarm.design import objectives, sweep
    from adrswarm.design.evaluate import outputs_read
    from adrswarm.design.executor import open_client

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="macro", choices=["macro", "micro", "wellmixed"])
    parser.add_argument(
        "--config", nargs="+", default=["threads:2", "processes:1", "processes:2"], help="KIND:WORKERS[:reuse]"
    )
    parser.add_argument("--points", type=int, default=15, help="k = 1..POINTS")
    parser.add_argument("--scenario", default="pollination", help="a built-in name or a TOML path")
    parser.add_argument("--vary", default="k", help="the variable swept over 1..POINTS")
    parser.add_argument("--repeat", type=int, default=3, help="sweeps (and baseline runs) per figure")
    args = parser.parse_args()
    ks = [float(k) for k in range(1, args.points + 1)]
    objective = objectives.ratio(6.2)

    threads_before = get_threads()
    set_threads(max(1, (os.cpu_count() or 1) // 2))
    from adrswarm.design.variables import ScenarioTemplate

    full = ScenarioTemplate.from_arg(args.scenario).build({args.vary: 3.0})
    trimmed = outputs_read(full, [objective])
    simulate(full, model=args.model)  # warm-up: numba kernels loaded from their cache
    base_full = _median_time(lambda: simulate(full, model=args.model), args.repeat)
    base = _median_time(lambda: simulate(trimmed, model=args.model), args.repeat)
    set_threads(threads_before)
    head = {
        "model": args.model,
        "single_run_default_outputs_s": round(base_full, 4),
        "single_run_outputs_read_s": round(base, 4),
        "outputs": [len(full.output_times()), len(trimmed.output_times())],
        "numba_threads": max(1, (os.cpu_count() or 1) // 2),
    }
    print(json.dumps(head), flush=True)

    rows = []
    for config in args.config:
        kind, n, *flag = config.split(":")
        n, processes, reuse = int(n), kind == "processes", flag == ["reuse"]
        start_close = _median_time(functools.partial(_start_and_close, open_client, n, processes), 1)
        walls, per_run, sums = [], [], []
        with open_client(workers=n, processes=processes) if reuse else contextlib.nullcontext() as shared:
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                ds = sweep(
                    args.scenario,
                    {args.vary: ks},
                    [objective],
                    model=args.model,
                    cache=False,
                    client=shared,
                    workers=n,
                    processes=processes,
                )
                walls.append(time.perf_counter() - t0)
                per_run.append(float(ds["run_time"].median()))
                sums.append(float(ds["run_time"].sum()))
        wall, run = statistics.median(walls), statistics.median(per_run)
        row = {
            "config": config,
            "runs": len(ks),
            "wall_s": round(wall, 3),
            "wall_over_single_run": round(wall / base, 2),
            "per_run_s": round(run, 4),
            "per_run_over_single_run": round(run / base, 2),
            "sum_of_runs_s": round(statistics.median(sums), 3),
            "cluster_start_and_close_s": round(start_close, 3),
            "walls_s": [round(w, 3) for w in walls],
            "peak_k": float(ks[int(ds["ratio_at_6.2"].values.argmax())]),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)

    print(
        f"\nsingle in-process {args.model} run: {base_full:.3f} s with {head['outputs'][0]} outputs, "
        f"{base:.3f} s with the {head['outputs'][1]} the objective reads (the baseline of the ratios)"
    )
    print(
        f"{'config':>17} {'runs':>4} {'wall [s]':>9} {'wall/run':>8} {'per run [s]':>11} {'per run/run':>11} "
        f"{'cluster [s]':>11}"
    )
    for r in rows:
        print(
            f"{r['config']:>17} {r['runs']:>4} {r['wall_s']:>9.2f} {r['wall_over_single_run']:>8.1f} "
            f"{r['per_run_s']:>11.3f} {r['per_run_over_single_run']:>11.2f} {r['cluster_start_and_close_s']:>11.2f}"
        )


def _start_and_close(open_client, n: int, processes: bool) -> None:
    with open_client(workers=n, processes=processes):
        pass


if __name__ == "__main__":
    main()
