"""Cost and accuracy of both models on the foraging example (``examples/foraging.toml``).

The macro model there runs the finite-volume flux scheme (the velocity fields vary in space).
Prints, for refine 2, 4 and 8 and diffusion "split" (exact heat kernel, the "auto" choice here)
and "coupled" (inside the explicit step): the solver's wall time (best of ``--repeats``, JIT
warmed up), its step, and the largest relative L1 error of each species' field over the output
times against refine 8 split; then the micro model's wall time for the example's 2e4 robots.
refine 8 coupled takes minutes: only with ``--full``.

Usage: ``python benchmarks/foraging.py [--full] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "foraging.toml"


def _timed(call, repeats: int):
    best, out = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = call()
        best = min(best, time.perf_counter() - start)
    return best, out


def _field_error(result, reference) -> dict[str, float]:
    diff = np.abs(result["concentration"] - reference["concentration"]).sum(("y", "x"))
    scale = np.abs(reference["concentration"]).sum(("y", "x"))
    rel = (diff / scale.where(scale > 0)).max("time")
    return {str(s): float(rel.sel(species=s)) for s in result["species"].values}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="also refine 8 with coupled diffusion (minutes)")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    import adrswarm

    sc = adrswarm.load_scenario(EXAMPLE)
    short = sc.replace(time={"dt": sc.time.dt, "t_end": 0.1, "output_every": 0.1})
    for mode in ("split", "coupled"):  # compile outside the timings
        adrswarm.simulate(short, model="macro", fv={"refine": 2, "diffusion": mode})
    adrswarm.simulate(short, model="micro", seed=0, progress=False)

    cases = [(r, m) for r in (2, 4, 8) for m in ("split", "coupled") if args.full or (r, m) != (8, "coupled")]
    runs = {}
    for refine, mode in cases:
        fv = {"refine": refine, "diffusion": mode}
        wall, res = _timed(lambda fv=fv: adrswarm.simulate(sc, model="macro", fv=fv), args.repeats)
        runs[refine, mode] = (wall, res)
        print(f"macro refine {refine} {mode:>7}: {wall:7.2f} s, dt = {res.attrs['fv_dt_max']:.5f} s", flush=True)
    reference = runs[8, "split"][1]
    print("\nworst relative L1 of each field over the output times, against refine 8 split:")
    for (refine, mode), (_, res) in runs.items():
        if (refine, mode) == (8, "split"):
            continue
        errors = _field_error(res, reference)
        print(f"  refine {refine} {mode:>7}: " + ", ".join(f"{s} {e:.2e}" for s, e in errors.items()))
    wall, _ = _timed(lambda: adrswarm.simulate(sc, model="micro", seed=1, progress=False), args.repeats)
    print(f"\nmicro, {sc.population.n_robots} robots, {sc.time.n_steps} steps: {wall:.2f} s")


if __name__ == "__main__":
    main()
