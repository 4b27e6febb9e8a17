r"""Fig. 4: how close the micro and macro models are, and what limits the agreement.

1. ``eps_P1(t)``, ``eps_P2(t)`` (docs/model.md 5.7) for Par 1-4 with ``plan.n_robots`` robots until
   ``v t`` is just past 50 ft, with the paper's ``r_sim = 2 sigma`` and with the default 3 sigma.
2. eps at one time (Par 1, ``plan.eps_time``) against N: the micro model's sampling noise makes
   eps fall as ``N^(-1/2)`` until it meets a floor, the distance between the micro model's mean
   and the SPH solution. The floor is estimated by fitting ``eps^2 = a/N + f^2``.
3. That floor against the SPH smoothing length h (dr = h/2): eps of the largest micro run against
   macro runs at several h, and each SPH run against the finite-volume solution of the same PDE
   (``method = "fv"``, the accurate reference): the SPH discretisation error.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from adrswarm.compare import compare
from adrswarm.metrics import time_index
from adrswarm.reproduce.common import Check, Context, Section, Table, number, power_fit, sci
from adrswarm.reproduce.plan import SETS, population
from adrswarm.reproduce.runs import Run, run_spec

__all__ = ["runs", "analyse", "eps_runs", "sweep_runs", "floor_runs", "fv_run", "R_SIMS"]

#: r_sim [sigma] of the comparison: the paper's 2 and the default 3 (options {} = default).
R_SIMS = {2.0: {"r_sim": 2.0}, 3.0: {}}


def eps_runs(plan, params: str, layout: dict | None = None, tag: str = "fields") -> dict[str, Run]:
    """Macro and micro (one per r_sim) runs of one set; the default r_sim one is Fig. 2/3's."""
    layout = layout or {}
    out = {"macro": run_spec("macro", params=params, **layout)}
    for r_sim, opts in R_SIMS.items():
        out[r_sim] = run_spec("micro", seed=0, options=opts, params=params, **population(plan.n_robots), **layout)
    return out


def sweep_runs(plan) -> dict[int, list[Run]]:
    """Micro runs of Par 1 over N to ``plan.eps_time`` (one seed for the largest N)."""
    out = {}
    for n in plan.n_sweep:
        seeds = 1 if n == max(plan.n_sweep) else plan.n_sweep_seeds
        out[n] = [run_spec("micro", seed=s, params="par1", t_end=plan.eps_time, **population(n)) for s in range(seeds)]
    return out


def floor_runs(plan) -> dict[float, Run]:
    """Macro runs of Par 1 at each smoothing length h [ft] (SPH method, dr = h / h0, h0 = 2)."""
    return {h: run_spec("macro", params="par1", options={"method": "sph", "h": h}) for h in plan.h_values}


def runs(plan) -> list[Run]:
    out = [r for p in SETS for r in eps_runs(plan, p).values()]
    out += [r for rs in sweep_runs(plan).values() for r in rs]
    out += list(floor_runs(plan).values())
    out.append(fv_run())
    return out


def _captured(ds) -> str:
    keys = [k for k in ds.attrs if "captur" in k.lower()]
    return "; ".join(f"{k} = {ds.attrs[k]}" for k in keys) or "not recorded"


def analyse(ctx: Context) -> Section:
    plan = ctx.plan
    sec = Section(
        "fig4",
        "Fig. 4: micro-macro error eps(t), its decay with N, and its floor against h",
        intro=(
            "eps_s(t) = (1/G) ||x_s^micro - x_s^macro||_1 over the G = 900 cells (docs/model.md 5.7); the "
            "macro field is taken on the cell centres, where the paper's F particles sit."
        ),
    )
    # ---- 1. eps(t) for the four sets and both r_sim
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    rows, worst = [], {}
    for i, params in enumerate(SETS):
        rs = eps_runs(plan, params)
        macro = ctx.get(rs["macro"])
        for r_sim in R_SIMS:
            micro = ctx.get(rs[r_sim])
            cmp = compare(micro, macro)
            t = cmp["time"].values
            row = [params, r_sim]
            for ax, s in zip(axes, ("P1", "P2")):
                e = cmp["eps"].sel(species=s).values
                ax.plot(t, e, "-" if r_sim == 3.0 else "--", color=f"C{i}", label=f"{params}, r_sim = {r_sim:g} sigma")
                row += [number(e.max()), number(e[-1])]
                worst[(params, r_sim, s)] = float(e.max())
            row.append(float(t[-1]))
            rows.append(row)
            if r_sim == 2.0:
                sec.notes.append(f"{params}, r_sim = 2 sigma: micro Result records {_captured(micro)}.")
    for ax, s in zip(axes, ("P1", "P2")):
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"eps_{s} [mass/ft^2]")
        ax.set_title(f"eps_{s}(t), {plan.n_robots} robots")
        ax.legend(fontsize=7)
    sec.figures.append(
        (
            ctx.save(fig, "fig4_eps_time.png"),
            "eps_P1(t), eps_P2(t): solid r_sim = 3 sigma (default), dashed 2 sigma (paper).",
        )
    )
    sec.tables.append(
        Table(
            caption=f"eps over the flight ({plan.n_robots} robots, seed 0). Paper (Fig. 4, read off its axes): "
            "eps_P1 below 4e-4 and eps_P2 below 8e-4 for all sets, 'of order 1e-4'.",
            columns=["set", "r_sim [sigma]", "max eps_P1", "final eps_P1", "max eps_P2", "final eps_P2", "t_end [s]"],
            rows=rows,
        )
    )
    worst_all = max(worst.values())
    sec.checks.append(
        Check(
            claim=f"eps_P1, eps_P2 stay of order 1e-4 for all four sets ({plan.n_robots} robots)",
            paper="eps_P1 <= 4e-4, eps_P2 <= 8e-4 (axis ranges of Fig. 4)",
            measured=f"largest eps over sets, r_sim and time: {worst_all:.3g}",
            matched=bool(all(v <= (4e-4 if s == "P1" else 8e-4) * 1.5 for (_, _, s), v in worst.items())),
            why="Within 1.5x of the paper's axis range counts as matched: the orchard layout of Fig. 1 "
            "and the micro seed are unknown. At 1e4 robots eps against the SPH is mostly the SPH "
            "discretisation error, sampling noise second (see eps against N below).",
        )
    )
    pairs = [(worst[(p, 2.0, s)], worst[(p, 3.0, s)]) for p in SETS for s in ("P1", "P2")]
    ratio = float(np.mean([a / b for a, b in pairs if b > 0])) if any(b > 0 for _, b in pairs) else 0.0
    sec.notes.append(
        f"Mean ratio of max eps with r_sim = 2 sigma to that with 3 sigma: {ratio:.3g}. The 2 sigma "
        "truncation keeps 86.5 % of the encounter Gaussian in 2-D (3 sigma: 98.9 %), so with it the micro "
        "model under-reacts by about 13 % against the PDE; a ratio below 1 means that bias partly "
        "cancels the SPH model's own error (see the variability section for the signs)."
    )

    # ---- 2. eps at one time against N
    t_eps = plan.eps_time
    refs = {"SPH h = 1 ft (paper)": ctx.get(eps_runs(plan, "par1")["macro"]), "FV (PDE reference)": ctx.get(fv_run())}
    sweep = sweep_runs(plan)
    ns = np.array(sorted(sweep), dtype=float)
    species = ("P1", "P2")
    means = {(ref, s): [] for ref in refs for s in species}
    noise = {s: [] for s in species}
    nrows = []
    for n in sorted(sweep):
        results = [ctx.get(r) for r in sweep[n]]
        row = [int(n), len(results)]
        for ref, mac in refs.items():
            for s in species:
                v = np.array([_eps_at(r, mac, s, t_eps) for r in results])
                means[(ref, s)].append(float(v.mean()))
                row.append(float(v.mean()))
        for s in species:
            # two seeds differ by sqrt(2) times one run's sampling noise
            nz = _eps_at(results[0], results[1], s, t_eps) / np.sqrt(2) if len(results) > 1 else np.nan
            noise[s].append(nz)
            row.append(float(nz) if np.isfinite(nz) else "one seed")
        nrows.append(row)
    fits = []
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    grid = np.geomspace(ns[0], ns[-1] * 3, 50)
    for ax, s in zip(axes, species):
        for c, ref in enumerate(refs):
            m = np.array(means[(ref, s)])
            a, f = _noise_floor(ns, m)
            fits.append([s, f"micro vs {ref}", power_fit(ns, m)[0], a, f])
            ax.plot(ns, m, "o", color=f"C{c}", label=f"micro vs {ref}")
            ax.plot(
                grid,
                np.sqrt(a / grid + f**2),
                "-",
                color=f"C{c}",
                lw=0.8,
                label=f"fit sqrt(a/N + floor^2), floor {f:.2g}",
            )
        nz = np.array(noise[s])
        ok = np.isfinite(nz)
        if ok.sum() >= 2:
            p, c0 = power_fit(ns[ok], nz[ok])
            fits.append([s, "seed 0 vs seed 1, / sqrt(2)", p, c0**2 if abs(p + 0.5) < 0.25 else "not N^-1/2", 0.0])
            ax.plot(ns[ok], nz[ok], "s", color="C2", label="sampling noise: eps(seed 0, seed 1) / sqrt(2)")
            ax.plot(grid, c0 * grid**p, ":", color="C2", label=f"fit N^{p:.2f}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("robots N")
        ax.set_ylabel(f"eps_{s} at t = {t_eps:g} s [mass/ft^2]")
        ax.legend(fontsize=6)
    sec.figures.append(
        (ctx.save(fig, "fig4_eps_vs_N.png"), f"eps at t = {t_eps:g} s (Par 1) against the number of robots.")
    )
    sec.tables.append(
        Table(
            caption=f"Mean eps at t = {t_eps:g} s against N (Par 1, r_sim = 3 sigma, flowers per plant = N), "
            "against the paper's SPH and against the finite-volume solution of the same PDE, and the "
            "micro model's own sampling noise",
            columns=["N", "seeds"]
            + [f"eps_{s} vs {ref.split(' (')[0]}" for ref in refs for s in species]
            + [f"noise {s}" for s in species],
            rows=nrows,
        )
    )
    sec.tables.append(
        Table(
            caption="Fits over N: slope of log eps against log N, and eps^2 = a/N + floor^2",
            columns=["species", "what", "slope", "a", "floor [mass/ft^2]"],
            rows=fits,
        )
    )
    floors = {(r[0], r[1]): r[4] for r in fits}
    slopes = [r[2] for r in fits if r[1].startswith("seed")]
    sec.checks.append(
        Check(
            claim="eps decays like N^(-1/2) (sampling noise) down to a floor",
            paper="not shown in the paper (it ran 1e4 robots only)",
            measured="noise slopes "
            + ", ".join(f"{p:.2f}" for p in slopes)
            + "; floors against SPH h = 1: "
            + ", ".join(f"{s} {sci(floors[(s, 'micro vs ' + next(iter(refs)))])}" for s in species)
            + "; against FV: "
            + ", ".join(f"{s} {sci(floors[(s, 'micro vs ' + list(refs)[1])])}" for s in species),
            matched=None,
            why="The floor is the distance between the micro model's mean and the macro solution; it drops "
            "when the reference is an accurate solution of the PDE, so most of it is the SPH discretisation.",
        )
    )

    # ---- 3. floor against h
    floor = floor_runs(plan)
    hs = sorted(floor)
    fv = ctx.get(fv_run())
    largest = ctx.get(sweep[max(sweep)][0])
    hrows = []
    for h in hs:
        mac = ctx.get(floor[h])
        hrows.append(
            [f"SPH h = {h:g} ft, dr = {h / 2:g} ft"]
            + [_eps_at(largest, mac, s, t_eps) for s in species]
            + [_eps_at(mac, fv, s, t_eps) for s in species]
        )
    hrows.append(["FV (refine 8)"] + [_eps_at(largest, fv, s, t_eps) for s in species] + [0.0, 0.0])
    fig = Figure(figsize=(6, 4.2), layout="constrained")
    ax = fig.subplots()
    arr = np.array([r[1:] for r in hrows[:-1]], dtype=float)
    for j, (lab, sty) in enumerate(
        [
            (f"eps_P1: micro N = {max(sweep)} vs SPH(h)", "o-"),
            (f"eps_P2: micro N = {max(sweep)} vs SPH(h)", "s-"),
            ("eps_P1: SPH(h) vs FV", "o--"),
            ("eps_P2: SPH(h) vs FV", "s--"),
        ]
    ):
        ax.plot(hs, arr[:, j], sty, color=f"C{j}", label=lab)
    for j, s in enumerate(species):
        ax.axhline(hrows[-1][1 + j], color=f"C{j}", ls=":", lw=0.8, label=f"eps_{s}: micro N = {max(sweep)} vs FV")
    ax.set_xlabel("SPH smoothing length h [ft] (dr = h/2)")
    ax.set_ylabel(f"eps at t = {t_eps:g} s [mass/ft^2]")
    ax.set_yscale("log")
    ax.legend(fontsize=6)
    sec.figures.append(
        (
            ctx.save(fig, "fig4_floor_vs_h.png"),
            "The floor against h, with the finite-volume solution as the PDE reference.",
        )
    )
    sec.tables.append(
        Table(
            caption=f"eps at t = {t_eps:g} s against the macro discretisation (Par 1)",
            columns=[
                "macro",
                f"eps_P1 vs micro N={max(sweep)}",
                f"eps_P2 vs micro N={max(sweep)}",
                "eps_P1 vs FV",
                "eps_P2 vs FV",
            ],
            rows=hrows,
        )
    )
    return sec


def fv_run(params: str = "par1", layout: dict | None = None, **scenario) -> Run:
    """The finite-volume macro run (``method = "fv"``), an accurate solution of the same PDE
    that serves as the reference the SPH and micro results are measured against."""
    return run_spec("macro", params=params, options={"method": "fv"}, **(layout or {}), **scenario)


def _eps_at(a, b, species: str, t: float) -> float:
    cmp = compare(a, b)
    return float(cmp["eps"].isel(time=time_index(cmp, t)).sel(species=species))


def _noise_floor(n: np.ndarray, eps: np.ndarray) -> tuple[float, float]:
    """Least squares of ``eps^2 = a / N + f^2`` in relative terms (each point weighted by
    ``1/eps^2``, so the small-N points do not drown the floor), a, f^2 >= 0: returns (a, f)."""
    w = 1.0 / eps**2
    A = np.column_stack([1.0 / n, np.ones_like(n)]) * w[:, None]
    coef, *_ = np.linalg.lstsq(A, eps**2 * w, rcond=None)
    a, f2 = coef
    if f2 < 0:  # no floor visible in this range: pure noise
        a, f2 = float(np.sum(eps**2 / n) / np.sum(1.0 / n**2)), 0.0
    if a < 0:
        a, f2 = 0.0, float(np.mean(eps**2))
    return float(a), float(np.sqrt(f2))
