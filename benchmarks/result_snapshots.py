"""Save or check Results of every model and macro method, to prove a refactor changed nothing.

    python benchmarks/result_snapshots.py save DIR     # on the tree before the change
    python benchmarks/result_snapshots.py check DIR    # on the tree after it
    python benchmarks/result_snapshots.py save DIR micro   # only the cases whose name starts so

``check`` runs the same cases and compares them with the saved files: micro counts, masses and
fields must be identical (same seed, same random streams), macro and well-mixed fields equal to
rounding (relative 1e-12 of each variable's largest value). It prints one line per case and exits
1 on any difference. Only the public API is used, so the script runs on any version of the tree.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import adrswarm

ROOT = Path(__file__).resolve().parent.parent


def _pollination(t_end: float, **time):
    return adrswarm.scenarios.pollination(params="par1", n_robots=4000).replace(
        time={"dt": 0.002, "t_end": t_end, "output_every": 0.5, **time}
    )


def _foraging(t_end: float):
    return adrswarm.load_scenario(ROOT / "examples" / "foraging.toml").replace(
        time={"dt": 0.01, "t_end": t_end, "output_every": 1.0}
    )


def _return_flight(t_end: float):
    return adrswarm.load_scenario(ROOT / "examples" / "pollination-return.toml").replace(
        time={"dt": 0.002, "t_end": t_end, "output_every": 0.5}
    )


def _example(name: str, t_end: float, n_robots: int | None = None, **time):
    sc = adrswarm.load_scenario(ROOT / "examples" / f"{name}.toml")
    sc = sc.replace(time={"dt": sc.time.dt, "t_end": t_end, "output_every": t_end / 4, **time})
    return sc if n_robots is None else sc.replace(population={"n_robots": n_robots})


def cases():
    """``{name: (scenario, model, seed, options)}``: small runs covering every model and method."""
    poll = _pollination(1.5)
    wind = poll.replace(motions={"flight": {"velocity": ["8.2", "0.3 * sin(x / 5)"]}})
    forage = _foraging(4.0)
    return {
        "micro_shortcut": (poll, "micro", 3, {"encounter": "shortcut"}),
        "micro_policy": (poll, "micro", 3, {"encounter": "policy"}),
        "micro_foraging": (forage, "micro", 5, {}),
        # more robots than the parallel threshold (chunks in parallel when threads > 1)
        "micro_parallel": (_pollination(0.5).replace(population={"n_robots": 40000}), "micro", 13, {}),
        "micro_parallel_recruitment": (_example("recruitment", 0.4, 40000), "micro", 15, {}),
        # robot pairs, reflecting sides, non-uniform velocities
        "micro_recruitment_shortcut": (_example("recruitment", 1.0, 4000), "micro", 7, {"encounter": "shortcut"}),
        "micro_recruitment_policy": (_example("recruitment", 1.0, 4000), "micro", 7, {"encounter": "policy"}),
        # rate expressions; spontaneous failures (two unimolecular reactions per species)
        "micro_rows": (_example("pollination-rows", 1.0, 4000), "micro", 9, {}),
        "micro_failures": (_example("pollination-failures", 1.0, 4000), "micro", 11, {}),
        "macro_paper": (_pollination(1.0), "macro", None, {"method": "paper"}),
        "macro_sph_rk2": (_pollination(1.0), "macro", None, {"method": "sph", "integrator": "rk2", "dt": 0.004}),
        "macro_fv_comoving": (poll, "macro", None, {"method": "fv"}),
        "macro_fv_flux_wind": (wind, "macro", None, {"method": "fv", "fv": {"refine": 2, "advection": "flux"}}),
        "macro_fv_flux_foraging": (forage, "macro", None, {"method": "fv", "fv": {"refine": 2, "advection": "flux"}}),
        "macro_fv_comoving_wind": (wind, "macro", None, {"method": "fv", "fv": {"refine": 4}}),
        "macro_fv_comoving_foraging": (forage, "macro", None, {"method": "fv", "fv": {"refine": 2}}),
        "macro_fv_comoving_return": (_return_flight(1.5), "macro", None, {"method": "fv", "fv": {"refine": 4}}),
        "wellmixed": (poll, "wellmixed", None, {}),
        "wellmixed_foraging": (forage, "wellmixed", None, {}),
    }


def _differences(name, model, new, old) -> list[str]:
    out = []
    for var in ("concentration", "mass", "count"):
        if var not in old:
            continue
        if var not in new:
            out.append(f"{var} missing")
            continue
        a, b = np.asarray(new[var].values), np.asarray(old[var].values)
        if a.shape != b.shape:
            out.append(f"{var} shape {a.shape} != {b.shape}")
            continue
        if model == "micro":
            if not np.array_equal(a, b):
                out.append(f"{var} differs in {int(np.sum(a != b))} entries")
        else:
            scale = float(np.max(np.abs(b), initial=0.0)) or 1.0
            err = float(np.max(np.abs(a - b), initial=0.0)) / scale
            if err > 1e-12:
                out.append(f"{var} differs by {err:.3g} of its largest value")
    return out


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3) or argv[0] not in ("save", "check"):
        print(__doc__)
        return 2
    mode, folder = argv[0], Path(argv[1])
    folder.mkdir(parents=True, exist_ok=True)
    failed = 0
    prefix = argv[2] if len(argv) == 3 else ""
    for name, (scenario, model, seed, options) in cases().items():
        if not name.startswith(prefix):
            continue
        path = folder / f"{name}.nc"
        if mode == "check" and not path.exists():
            print(f"{name:24s} no snapshot saved (a case newer than the saved set): skipped")
            continue
        start = time.perf_counter()
        ds = adrswarm.simulate(scenario, model=model, seed=seed, **options)
        wall = time.perf_counter() - start
        if mode == "save":
            adrswarm.save_result(ds, path, overwrite=True)
            print(f"{name:24s} saved ({wall:.1f} s)")
            continue
        problems = _differences(name, model, ds, adrswarm.load_result(path))
        failed += bool(problems)
        print(f"{name:24s} {'identical' if not problems else 'DIFFERENT: ' + '; '.join(problems)} ({wall:.1f} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
