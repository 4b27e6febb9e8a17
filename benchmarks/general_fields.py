r"""The macro model on general motion: accuracy and cost on four cases (issue 12).

Cases: pollination with a spatially varying crosswind (``examples/pollination-wind.toml``), with a
time-varying gust (``pollination-gust.toml``), with a return flight (``pollination-return.toml``),
and the foraging example (``foraging.toml``); the paper's uniform flight (the built-in
pollination) is timed alongside as the baseline.

For each case the converged PDE is established twice:

* by refinement: the co-moving scheme at ``refine`` 2, 4, 8, 16 (foraging: 1, 2, 4), the
  finest level taken as the reference (its distance to the next coarser level is printed: at
  second order the reference's own error is about a third of it);
* by the micro model: the mean of several seeds with ``--robots`` robots (3e4 by default, the
  counts of the stationary species scaled with them so the PDE is unchanged), the shortcut with
  ``r_sim = 4 sigma``; the printed standard error is that of the seed mean.

Then the default macro configuration is timed (median of ``--repeat`` runs, one numba thread)
and its errors printed: P1, P2, W (foraging: every species) at the final time, robot species,
and the fields' relative L1 error at each output time (the worst). Timings are printed also as
ratios to the uniform flight and to one micro run of 1e4 robots measured in the same process.

    python benchmarks/general_fields.py                     # everything (micro references cached)
    python benchmarks/general_fields.py --cases wind gust   # some cases
    python benchmarks/general_fields.py --micro-only        # only build the micro references
    python benchmarks/general_fields.py --study --plot docs/figures/general_motion.png
                                                            # error against cost, both schemes

Micro references and refined macro runs are cached in ``benchmarks/results/general_fields/``
(one NetCDF per run, written atomically), so an interrupted study resumes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import adrswarm
from adrswarm._jit import set_threads
from adrswarm.result import load_result, save_result

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "benchmarks" / "results" / "general_fields"
CASES = {
    "wind": ROOT / "examples" / "pollination-wind.toml",
    "gust": ROOT / "examples" / "pollination-gust.toml",
    "return": ROOT / "examples" / "pollination-return.toml",
    "foraging": ROOT / "examples" / "foraging.toml",
}
POLLINATION_SPECIES = ("P1", "P2", "W")


def load(case: str):
    """The case's scenario (``uniform``: the built-in pollination, Par 1)."""
    if case == "uniform":
        return adrswarm.scenarios.pollination()
    return adrswarm.load_scenario(CASES[case])


def key_species(scenario) -> tuple[str, ...]:
    names = scenario.species_names
    return POLLINATION_SPECIES if set(POLLINATION_SPECIES) <= set(names) else tuple(names)


def scaled(scenario, robots: int):
    """``scenario`` with ``robots`` robots and every counted initial condition scaled with them."""
    data = scenario.to_dict()
    factor = robots / data["population"]["n_robots"]
    data["population"]["n_robots"] = int(robots)
    for ic in data["initial"]:
        if ic.get("count") is not None:
            ic["count"] = int(round(ic["count"] * factor))
    return type(scenario).from_dict(data)


def cached_run(name: str, make):
    """Load ``CACHE/name.nc`` or compute it with ``make()`` and store it atomically."""
    path = CACHE / f"{name}.nc"
    if path.exists():
        try:
            return load_result(path)
        except Exception:  # unreadable: recompute
            path.unlink()
    CACHE.mkdir(parents=True, exist_ok=True)
    ds = make()
    save_result(ds, path, overwrite=True)
    return ds


def micro_reference(case: str, robots: int, seeds: int, r_sim: float):
    """Per-seed Results of the micro model (shortcut, ``r_sim`` sigma), cached."""
    scenario = scaled(load(case), robots)
    runs = []
    for seed in range(seeds):
        name = f"{case}-micro-{robots}-rsim{r_sim:g}-seed{seed}"
        runs.append(
            cached_run(
                name,
                lambda seed=seed: adrswarm.simulate(
                    scenario, model="micro", seed=seed, encounter="shortcut", r_sim=r_sim
                ),
            )
        )
    return runs


def macro_run(case: str, **fv):
    """The macro model on ``case``, with FV options ``fv`` (the scenario's own by default)."""
    scenario = load(case)
    return adrswarm.simulate(scenario, model="macro", fv=fv) if fv else adrswarm.simulate(scenario, model="macro")


def final_masses(ds, species, with_left: bool = False) -> np.ndarray:
    """Masses of ``species`` at the last output time (plus what left through open sides)."""
    mass = ds["mass"] + ds["left"] if with_left else ds["mass"]
    return mass.sel(species=list(species)).isel(time=-1).values


def robot_species(scenario) -> tuple[str, ...]:
    return tuple(scenario.mobile_species)


def field_error(a, b, floor: float = 0.01) -> float:
    """The worst relative L1 distance of one species' field, ``sum |a - b| / sum |b|`` over the
    output cells, over species and output times after the first; a species is skipped at the
    times its mass is below ``floor`` of its largest (a vanishing field's relative error means
    nothing; newly made species are most sensitive just after they appear)."""
    ca, cb = a["concentration"].values, b["concentration"].values
    worst = 0.0
    for s in range(ca.shape[1]):
        totals = np.abs(cb[:, s]).reshape(cb.shape[0], -1).sum(axis=1)
        for t in range(1, ca.shape[0]):
            if totals[t] > floor * totals.max():
                worst = max(worst, float(np.abs(ca[t, s] - cb[t, s]).sum() / totals[t]))
    return worst


#: The error-against-cost study: (scheme, refine levels) per case.
STUDY = {
    "comoving": [2, 4, 8, 16],
    "flux": [2, 4, 8],
}
STUDY_FORAGING = {"comoving": [1, 2, 4], "flux": [1, 2, 4]}


def study(cases, plot: Path | None) -> None:
    """Each scheme at successive refinements: the worst key-species error against the finest
    co-moving level, and the wall time (cached runs keep theirs), as a table and a plot."""
    rows = []
    for case in cases:
        scenario = load(case)
        species = key_species(scenario)
        levels = STUDY_FORAGING if case == "foraging" else STUDY
        runs = {}
        for scheme, refines in levels.items():
            for r in refines:
                runs[scheme, r] = cached_run(
                    f"{case}-{scheme}-refine{r}",
                    lambda r=r, scheme=scheme, case=case: macro_run(case, refine=r, advection=scheme),
                )
        ref = final_masses(runs["comoving", levels["comoving"][-1]], species)
        for (scheme, r), ds in runs.items():
            err = np.abs(final_masses(ds, species) - ref) / np.abs(ref)
            rows.append((case, scheme, r, float(ds.attrs["wall_time_s"]), 100 * float(err.max())))
            print(
                f"{case:9s} {scheme:9s} refine {r:3d}  wall {rows[-1][3]:8.2f} s  worst error {rows[-1][4]:.3f} %",
                flush=True,
            )
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(cases), figsize=(3.6 * len(cases), 3.4), squeeze=False)
        for ax, case in zip(axes[0], cases):
            for scheme, marker in (("comoving", "o-"), ("flux", "s--")):
                pts = [(w, e, r) for c, s_, r, w, e in rows if c == case and s_ == scheme and e > 0]
                if pts:
                    ax.loglog([p[0] for p in pts], [p[1] for p in pts], marker, label=scheme)
                    for w, e, r in pts:
                        ax.annotate(str(r), (w, e), textcoords="offset points", xytext=(3, 3), fontsize=7)
            ax.axhline(1.0, color="grey", lw=0.8, ls=":")
            ax.set_title(case)
            ax.set_xlabel("wall time per flight [s]")
            ax.set_ylabel("worst key-species error [%]")
            ax.legend(fontsize=8)
        fig.tight_layout()
        plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot, dpi=120)
        print(f"wrote {plot}")


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--robots", type=int, default=30_000)
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--r-sim", type=float, default=4.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--micro-only", action="store_true")
    parser.add_argument("--study", action="store_true", help="error against cost of both schemes")
    parser.add_argument("--plot", type=Path, default=None, help="with --study: save the plot here")
    parser.add_argument("--json", type=Path, default=None, help="also write the table as JSON")
    args = parser.parse_args()
    set_threads(1)

    if args.study:
        study(args.cases, args.plot)
        return
    if args.micro_only:
        for case in args.cases:
            micro_reference(case, args.robots, args.seeds, args.r_sim)
            print(f"{case}: micro reference ready", flush=True)
        return

    # Baselines measured in this run: the uniform flight and one micro run of 1e4 robots.
    macro_run("uniform")  # compile
    t_uniform, _ = timed(lambda: macro_run("uniform"), args.repeat)
    micro_1e4 = adrswarm.scenarios.pollination(n_robots=10_000)
    adrswarm.simulate(micro_1e4, model="micro", seed=0)
    t_micro, _ = timed(lambda: adrswarm.simulate(micro_1e4, model="micro", seed=1), 1)
    print(f"baseline: uniform flight (macro default) {t_uniform:.3f} s; micro 1e4 robots {t_micro:.2f} s")

    rows = []
    for case in args.cases:
        scenario = load(case)
        species = key_species(scenario)
        robots = robot_species(scenario)
        refines = (STUDY_FORAGING if case == "foraging" else STUDY)["comoving"]
        levels = {
            r: cached_run(
                f"{case}-comoving-refine{r}",
                lambda r=r, case=case: macro_run(case, refine=r, advection="comoving"),
            )
            for r in refines
        }
        finest, next_finest = levels[refines[-1]], levels[refines[-2]]
        micro = micro_reference(case, args.robots, args.seeds, args.r_sim)
        macro_run(case)  # compile for this case
        t_case, result = timed(lambda case=case: macro_run(case), args.repeat)
        ref = final_masses(finest, species)
        micro_all = np.array([final_masses(m, species) for m in micro])
        micro_mean = micro_all.mean(axis=0)
        micro_se = micro_all.std(axis=0, ddof=1) / np.sqrt(len(micro)) if len(micro) > 1 else np.zeros(len(species))
        got = final_masses(result, species)
        # robots: inside plus what left (most have flown past the field by the end)
        rob_ref, rob_got = final_masses(finest, robots, with_left=True), final_masses(result, robots, with_left=True)
        row = {
            "case": case,
            "wall_s": round(t_case, 3),
            "vs_uniform": round(t_case / t_uniform, 2),
            "micro_speedup": round(t_micro / t_case, 1),
            "scheme": result.attrs.get("fv_scheme"),
            "errors_pct": {s: round(100 * (g - r) / r, 3) for s, g, r in zip(species, got, ref)},
            "robot_errors_pct": {
                s: round(100 * (g - r) / r, 3) if abs(r) > 1e-12 else None for s, g, r in zip(robots, rob_got, rob_ref)
            },
            "field_l1_pct": round(100 * field_error(result, finest), 3),
            "field_l1_pct_from_10pct_mass": round(100 * field_error(result, finest, floor=0.1), 3),
            "refinement_gap_pct": {
                s: round(100 * (a - b) / b, 3) for s, a, b in zip(species, final_masses(next_finest, species), ref)
            },
            "micro_vs_refined_pct": {
                s: f"{100 * (m - r) / r:+.3f} +- {100 * e / r:.3f}"
                for s, m, r, e in zip(species, micro_mean, ref, micro_se)
            },
        }
        rows.append(row)
        print(json.dumps(row), flush=True)

    print()
    print(
        "| case | scheme | wall [s] | x uniform | micro 1e4 / macro | key species error [%] | robots [%] "
        "| fields L1 [%] (from 10 % of peak mass) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        errs = ", ".join(f"{s} {v:+.2f}" for s, v in r["errors_pct"].items())
        rob = ", ".join(f"{s} {v:+.2f}" for s, v in r["robot_errors_pct"].items() if v is not None)
        print(
            f"| {r['case']} | {r['scheme']} | {r['wall_s']:.3f} | {r['vs_uniform']:.2f} | {r['micro_speedup']:.1f} "
            f"| {errs} | {rob} | {r['field_l1_pct']:.2f} ({r['field_l1_pct_from_10pct_mass']:.2f}) |"
        )
    if args.json:
        args.json.write_text(json.dumps({"uniform_s": t_uniform, "micro_1e4_s": t_micro, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
