"""Time a sweep of 15 model runs (pollination, k = 1..15) on 1 and on 2 Dask workers.

    python benchmarks/sweep.py                 # macro model, 1 and 2 workers
    python benchmarks/sweep.py --model wellmixed --workers 1 2 4

Each sweep runs with the cache off, in a fresh LocalCluster of worker processes; the wall time
includes starting the cluster. Prints one JSON line per sweep and a table.
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    from adrswarm.design import objectives, sweep

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="macro", choices=["macro", "micro", "wellmixed"])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--points", type=int, default=15, help="k = 1..POINTS")
    args = parser.parse_args()
    ks = [float(k) for k in range(1, args.points + 1)]
    rows = []
    for n in args.workers:
        start = time.perf_counter()
        ds = sweep("pollination", {"k": ks}, [objectives.ratio(6.2)], model=args.model, cache=False, workers=n)
        wall = time.perf_counter() - start
        run_times = ds["run_time"].values
        row = {
            "model": args.model,
            "workers": n,
            "runs": len(ks),
            "wall_s": round(wall, 3),
            "sum_run_s": round(float(run_times.sum()), 3),
            "mean_run_s": round(float(run_times.mean()), 3),
            "peak_k": float(ks[int(ds["ratio_at_6.2"].argmax())]),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    print(f"\n{'model':>9} {'workers':>7} {'runs':>4} {'wall [s]':>9} {'sum of runs [s]':>15} {'per run [s]':>11}")
    for r in rows:
        print(
            f"{r['model']:>9} {r['workers']:>7} {r['runs']:>4} {r['wall_s']:>9.2f} "
            f"{r['sum_run_s']:>15.2f} {r['mean_run_s']:>11.2f}"
        )


if __name__ == "__main__":
    main()
