r"""Sensitivity to the layout Fig. 1 fixes but the text does not: canopy size and hive position.

For each layout of ``plan.sensitivity_layouts`` (:data:`adrswarm.reproduce.plan.LAYOUTS`): the
Fig. 6 curve (macro, Par 1 motion, t = 6.2 s, over ``plan.sensitivity_k``) with its peak and
crossing of 1, and the Fig. 4 eps curves of the four sets (seed 0, default r_sim).
"""

from __future__ import annotations

from matplotlib.figure import Figure

from adrswarm.compare import compare
from adrswarm.reproduce import accuracy, efficiency
from adrswarm.reproduce.common import Check, Context, Section, Table, sci
from adrswarm.reproduce.plan import LAYOUTS

__all__ = ["runs", "analyse"]


def _layout(name: str) -> dict:
    if name not in LAYOUTS:
        raise ValueError(f"unknown layout {name!r}; known: {', '.join(LAYOUTS)}")
    return LAYOUTS[name]


def runs(plan) -> list:
    out = []
    for name in plan.sensitivity_layouts:
        lay = _layout(name)
        out += [efficiency.k_run("macro", k, layout=lay) for k in plan.sensitivity_k]
        for p in plan.sensitivity_sets:
            rs = accuracy.eps_runs(plan, p, layout=lay)
            out += [rs["macro"], rs[3.0]]
    return out


def _describe(name: str) -> str:
    lay = LAYOUTS[name]
    canopy = lay.get("canopy", (4.0, 4.0))
    hive = lay.get("hive", ((1.0, 7.0), (3.0, 10.0)))
    (x0, y0), (x1, y1) = hive
    return f"canopy {canopy[0]:g} x {canopy[1]:g} ft, hive [{x0:g},{x1:g}] x [{y0:g},{y1:g}] ft"


def analyse(ctx: Context) -> Section:
    plan = ctx.plan
    sec = Section(
        "sensitivity",
        "Sensitivity to the unrecoverable layout (canopy size, hive position)",
        intro="Layouts: " + "; ".join(f"'{n}' = {_describe(n)}" for n in plan.sensitivity_layouts) + ".",
    )
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax_k, ax_e = fig.subplots(1, 2)
    krows, erows, peaks = [], [], []
    for i, name in enumerate(plan.sensitivity_layouts):
        lay = _layout(name)
        c = efficiency.curve(ctx, plan.sensitivity_k, layout=lay)
        kp, rp, k1 = efficiency.summary(c)
        peaks.append(kp)
        ax_k.plot(c["k"], c["ratio"], "o-", color=f"C{i}", label=name)
        krows.append([name, kp, rp, sci(k1) if k1 is not None else "not below 1", float(c["eta_poll"].max())])
        for p in plan.sensitivity_sets:
            rs = accuracy.eps_runs(plan, p, layout=lay)
            cmp = compare(ctx.get(rs[3.0]), ctx.get(rs["macro"]))
            e1, e2 = (cmp["eps"].sel(species=s).values for s in ("P1", "P2"))
            erows.append([name, p, float(e1.max()), float(e2.max())])
            if p == "par1":
                ax_e.plot(cmp["time"].values, e1, "-", color=f"C{i}", label=f"{name}: eps_P1")
                ax_e.plot(cmp["time"].values, e2, "--", color=f"C{i}", label=f"{name}: eps_P2")
    ax_k.axhline(1.0, color="k", lw=0.8)
    ax_k.set_xlabel("k [ft^2/(mass s)]")
    ax_k.set_ylabel("eta_poll / eta_waste at t = 6.2 s (macro)")
    ax_k.legend(fontsize=7)
    ax_e.set_xlabel("time [s]")
    ax_e.set_ylabel("eps (Par 1) [mass/ft^2]")
    ax_e.legend(fontsize=6)
    sec.figures.append(
        (
            ctx.save(fig, "sensitivity_layout.png"),
            "Left: the Fig. 6 ratio for each layout. Right: eps_P1 (solid), eps_P2 (dashed), Par 1.",
        )
    )
    sec.tables.append(
        Table(
            caption="Fig. 6 ratio by layout (macro, t = 6.2 s): peak location and value, first k below 1 after "
            "the peak, best eta_poll",
            columns=["layout", "k of peak", "peak ratio", "k where ratio < 1", "max eta_poll"],
            rows=krows,
        )
    )
    sec.tables.append(
        Table(
            caption=f"Largest eps over the flight by layout and set ({plan.n_robots} robots, seed 0, r_sim = 3 sigma)",
            columns=["layout", "set", "max eps_P1", "max eps_P2"],
            rows=erows,
        )
    )
    sec.checks.append(
        Check(
            claim="the location of the Fig. 6 peak depends on the layout",
            paper="one layout (Fig. 1), peak at k = 3",
            measured="peak k by layout: " + ", ".join(f"{n}: {k:.2f}" for n, k in zip(plan.sensitivity_layouts, peaks)),
            matched=None,
            why="The orchard coordinates are documented defaults (docs/model.md 5.1), not the paper's.",
        )
    )
    return sec
