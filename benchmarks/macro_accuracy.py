r"""Convergence study of the macro model on the pollination scenario (issue 7).

Runs the pollination scenario (Par 1 to t = 5 s, Par 2 to t = 12 s) with every macro
configuration at successively finer resolutions, estimates the converged masses of B1, B2, B3,
P1, P2 and W by Richardson extrapolation of the finest three finite-volume levels (refinement
ratio 2), and prints each configuration's relative errors against them, the observed order of
each family and the wall time (also CPU time: the machine is shared, and CPU time is what one
thread costs). Every run uses one numba thread.

Usage::

    python benchmarks/macro_accuracy.py                    # the study (several minutes)
    python benchmarks/macro_accuracy.py --quick            # coarse levels only, for a smoke test
    python benchmarks/macro_accuracy.py --plot docs/accuracy.png --json benchmarks/results/macro_accuracy.json

Results are cached per configuration in the JSON file (``--json``), so an interrupted study
resumes; ``--fresh`` ignores the cache.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from adrswarm import simulate
from adrswarm._jit import set_threads
from adrswarm.options import FiniteVolumeOptions
from adrswarm.scenarios import pollination

SPECIES = ("B1", "B2", "B3", "P1", "P2", "W")
CASES = {"par1": 5.0, "par2": 12.0}
REFERENCE_FAMILY = "fv"
DEFAULT_FV = FiniteVolumeOptions()


def configurations(quick: bool, sph_fine: bool) -> list[dict]:
    """Every configuration: family, level (resolution label), and macro options."""
    # The paper's configuration is the coarsest level of the SPH family (h = 1 ft, Euler, dt 2 ms).
    out = [{"family": "sph", "level": 1.0, "label": "SPH paper (h=1, Euler)", "options": {"method": "paper"}}]
    for h in [0.5] + ([0.25] if sph_fine else []):
        out.append({"family": "sph", "level": h, "label": f"SPH h={h:g}", "options": {"method": "sph", "h": h}})
    fv_levels = [2, 4, 8] if quick else [2, 4, 8, 16, 32]
    for r in fv_levels:
        out.append(
            {
                "family": "fv",
                "level": r,
                "label": f"FV refine={r} courant=1 rk4",
                "options": {"method": "fv", "fv": {"refine": r, "courant": 1.0, "reaction_integrator": "rk4"}},
            }
        )
    for r in [4, 8] if quick else [4, 6, 8, 16]:
        out.append(
            {
                "family": "fv-c2",
                "level": r,
                "label": f"FV refine={r} courant=2 rk4",
                "options": {"method": "fv", "fv": {"refine": r, "courant": 2.0, "reaction_integrator": "rk4"}},
            }
        )
    for r in [4, 8] if quick else [4, 8, 16]:
        out.append(
            {
                "family": "fv-rk2",
                "level": r,
                "label": f"FV refine={r} courant=1 rk2",
                "options": {"method": "fv", "fv": {"refine": r, "courant": 1.0, "reaction_integrator": "rk2"}},
            }
        )
    for r in [2] if quick else [2, 4]:  # the fixed-grid scheme for general fields, for comparison
        out.append(
            {
                "family": "fv-flux",
                "level": r,
                "label": f"FV flux refine={r} rk4",
                "options": {"method": "fv", "fv": {"refine": r, "advection": "flux"}},
            }
        )
    return out


def is_default(options: dict) -> bool:
    """Whether macro ``options`` run the finite-volume defaults (courant None is 2 when co-moving)."""
    if options.get("method") != "fv":
        return False
    settings = FiniteVolumeOptions(**options.get("fv", {})).model_dump()
    defaults = DEFAULT_FV.model_dump()
    for d in (settings, defaults):
        d["courant"] = 2.0 if d["courant"] is None else d["courant"]
    return settings == defaults


def key_of(case: str, config: dict) -> str:
    return f"{case}|{json.dumps(config['options'], sort_keys=True)}"


def timed_run(scenario, options: dict, repeat: int) -> tuple[dict, float, float]:
    """Final masses, best wall time [s] and best CPU time [s] over ``repeat`` runs."""
    walls, cpus, masses = [], [], None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        ds = simulate(scenario, model="macro", **options)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        final = ds["mass"].isel(time=-1)
        masses = {s: float(final.sel(species=s)) for s in SPECIES}
        if walls[-1] > 3.0:  # slow runs are measured once: the noise is small against them
            break
    return masses, min(walls), min(cpus)


def richardson(values: list[float], ratio: float = 2.0, nominal: float = 2.0) -> tuple[float, float, bool]:
    """Extrapolated value, observed order and whether that order was measured (else nominal).

    values : a quantity at three or more levels, coarse to fine, each ``ratio`` times finer; the
    finest three give ``p = log_ratio((q1 - q2) / (q2 - q3))`` and ``q3 + (q3 - q2) / (ratio^p - 1)``.
    A non-monotone triple has no observed order: the nominal one is used and flagged.
    """
    q1, q2, q3 = values[-3:]
    d1, d2 = q2 - q1, q3 - q2
    if d2 == 0.0:
        return q3, math.inf, True
    if d1 / d2 > 1.0:
        p = math.log(d1 / d2, ratio)
        return q3 + d2 / (ratio**p - 1.0), p, True
    return q3 + d2 / (ratio**nominal - 1.0), nominal, False


def study(args) -> dict:
    path = Path(args.json)
    cache = {} if args.fresh or not path.exists() else json.loads(path.read_text()).get("cache", {})
    configs = configurations(args.quick, args.sph_fine)
    warm = pollination("par1", t_end=0.2)
    for options in ({"method": "paper"}, {"method": "sph", "h": 0.5}, {"method": "fv", "fv": {"refine": 2}}):
        simulate(warm, model="macro", **options)  # compile before timing
    for case, t_end in CASES.items():
        scenario = pollination(case, t_end=t_end)
        for config in configs:
            key = key_of(case, config)
            if key in cache:
                continue
            masses, wall, cpu = timed_run(scenario, config["options"], args.repeat)
            cache[key] = {"masses": masses, "wall_s": wall, "cpu_s": cpu}
            print(f"{case:5s} {config['label']:32s} wall {wall:8.3f} s  cpu {cpu:8.3f} s", flush=True)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"cache": cache}, indent=1))
    report = {"cases": {}, "cache": cache}
    for case in CASES:
        rows = [dict(c, **cache[key_of(case, c)], case=case) for c in configs]
        families: dict[str, list[dict]] = {}
        for row in rows:
            families.setdefault(row["family"], []).append(row)
        reference, orders = {}, {}
        for family, members in families.items():
            members.sort(key=lambda r: r["level"] if family.startswith("fv") else -r["level"])
            if len(members) < 3:
                continue
            orders[family] = {}
            for s in SPECIES:
                value, p, measured = richardson([m["masses"][s] for m in members])
                orders[family][s] = {"order": p, "measured": measured, "extrapolated": value}
        for s in SPECIES:
            reference[s] = orders[REFERENCE_FAMILY][s]["extrapolated"]
        for row in rows:
            row["rel_error"] = {s: (row["masses"][s] - reference[s]) / abs(reference[s]) for s in SPECIES}
            row["design_error"] = max(abs(row["rel_error"][s]) for s in ("P1", "P2", "W"))
        report["cases"][case] = {"t_end": CASES[case], "reference": reference, "orders": orders, "runs": rows}
    return report


def flight_timing(repeat: int) -> dict:
    """Wall and CPU time of the whole 6.2 s Par 1 flight (outputs every 0.1 s)."""
    scenario = pollination("par1")
    out = {}
    for name, options in (("paper", {"method": "paper"}), ("fv default", {"method": "fv"})):
        masses, wall, cpu = timed_run(scenario, options, max(repeat, 5))
        out[name] = {"wall_s": wall, "cpu_s": cpu, "t_end": scenario.time.t_end, "masses": masses}
    return out


def print_report(report: dict) -> None:
    for case, data in report["cases"].items():
        print(f"\n== {case} to t = {data['t_end']:g} s; converged masses (Richardson, family '{REFERENCE_FAMILY}'):")
        print("   " + "  ".join(f"{s}={data['reference'][s]:.5f}" for s in SPECIES))
        head = f"{'configuration':34s} {'wall s':>8s} {'cpu s':>8s} " + " ".join(f"{s + ' %':>8s}" for s in SPECIES)
        print(head)
        for row in data["runs"]:
            errs = " ".join(f"{100 * row['rel_error'][s]:8.3f}" for s in SPECIES)
            print(f"{row['label']:34s} {row['wall_s']:8.3f} {row['cpu_s']:8.3f} {errs}")
        print("observed order (finest three levels of each family; * = not monotone, nominal 2 used):")
        for family, per in data["orders"].items():
            cells = " ".join(f"{s}={v['order']:.2f}{'' if v['measured'] else '*'}" for s, v in per.items())
            print(f"  {family:8s} {cells}")
    if "flight" in report:
        print("\n== whole Par 1 flight (6.2 s, outputs every 0.1 s), best of up to 5, one thread:")
        for name, v in report["flight"].items():
            print(f"  {name:12s} wall {v['wall_s']:.3f} s  cpu {v['cpu_s']:.3f} s")


def plot(report: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {
        "sph": ("D", "C1"),
        "fv": ("o", "C0"),
        "fv-c2": ("^", "C2"),
        "fv-rk2": ("v", "C4"),
        "fv-flux": ("P", "C5"),
    }
    fig, axes = plt.subplots(1, len(report["cases"]), figsize=(11, 4.4), sharey=True)
    for ax, (case, data) in zip(np.atleast_1d(axes), report["cases"].items()):
        families: dict[str, list[dict]] = {}
        for row in data["runs"]:
            families.setdefault(row["family"], []).append(row)
        for family, rows in families.items():
            rows = sorted(rows, key=lambda r: r["cpu_s"])
            marker, colour = styles.get(family, ("x", "k"))
            err = [max(r["design_error"], 1e-6) for r in rows]
            ax.loglog([r["cpu_s"] for r in rows], err, marker=marker, color=colour, label=family)
            for r, e in zip(rows, err):
                if r["options"].get("method") == "paper":
                    ax.plot([r["cpu_s"]], [e], "s", ms=10, mfc="none", color="C3", label="paper")
                if is_default(r["options"]):
                    ax.plot([r["cpu_s"]], [e], "*", ms=14, mfc="none", color="k", label="default")
                ax.annotate(f"{r['level']:g}", (r["cpu_s"], e), textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.axhline(0.01, color="grey", lw=0.8, ls="--")
        ax.set_title(f"{case}, t = {data['t_end']:g} s")
        ax.set_xlabel("run time on one thread [s] (CPU time of the run)")
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("max relative error of P1, P2, W")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(
        "Macro pollination masses against the Richardson-extrapolated PDE solution (labels: SPH h [ft], FV refine)",
        fontsize=9,
    )
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse levels only (smoke test)")
    parser.add_argument("--sph-fine", action="store_true", help="also SPH h = 0.25 (slow: minutes per case)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per fast configuration (best time kept)")
    parser.add_argument("--json", default="benchmarks/results/macro_accuracy.json", help="results and cache")
    parser.add_argument("--fresh", action="store_true", help="ignore cached results")
    parser.add_argument("--plot", default=None, help="write the error-vs-wall-time figure (PNG) here")
    parser.add_argument("--no-flight", action="store_true", help="skip timing the whole 6.2 s Par 1 flight")
    parser.add_argument("--report-only", action="store_true", help="print and plot the report in --json, run nothing")
    args = parser.parse_args()
    if args.report_only:
        report = json.loads(Path(args.json).read_text())
        print_report(report)
        if args.plot:
            plot(report, args.plot)
        return
    set_threads(1)
    report = study(args)
    if not args.no_flight:
        report["flight"] = flight_timing(args.repeat)
    report["machine"] = {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "fv_default": DEFAULT_FV.model_dump(),
    }
    print_report(report)
    Path(args.json).write_text(json.dumps(report, indent=1))
    if args.plot:
        plot(report, args.plot)
        print(f"\nplot written to {args.plot}")


if __name__ == "__main__":
    main()
