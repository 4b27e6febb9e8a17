r"""Fig. 2 and Fig. 3: micro (1e4 robots) beside macro fields of B3, P1, P2 and W (docs/model.md 5.7).

Fig. 2 is Par 1 (B3 at 3 s; P1, P2, W at 6 s), Fig. 3 Par 2 (B3 at 7.5 s; the rest at 15 s).
Besides the fields, the paper states two things these runs can check: raising sigma/(v dt)
(Par 1 -> Par 2) gives a broader pollinated region and higher maxima of P1, P2 and W, and the
first row of cultivar 1 is not pollinated.
"""

from __future__ import annotations

from adrswarm.compare import compare
from adrswarm.metrics import time_index
from adrswarm.plot import plot_fields
from adrswarm.reproduce.common import Check, Context, Section, Table, number
from adrswarm.reproduce.plan import population
from adrswarm.reproduce.runs import Run, run_spec
from adrswarm.scenarios import PARAMETER_SETS

__all__ = ["PANELS", "runs", "pair", "analyse_fig2", "analyse_fig3"]

#: The paper's panels: (species, time [s]).
PANELS = {
    "par1": [("B3", 3.0), ("P1", 6.0), ("P2", 6.0), ("W", 6.0)],
    "par2": [("B3", 7.5), ("P1", 15.0), ("P2", 15.0), ("W", 15.0)],
}


def pair(plan, params: str) -> tuple[Run, Run]:
    """The micro run (``plan.n_robots``, seed 0, default r_sim) and the macro run of a set."""
    micro = run_spec("micro", seed=0, params=params, **population(plan.n_robots))
    macro = run_spec("macro", params=params)
    return micro, macro


def runs(plan) -> list[Run]:
    return [*pair(plan, "par1"), *pair(plan, "par2")]


def _panel_table(ctx: Context, params: str) -> Table:
    micro, macro = (ctx.get(r) for r in pair(ctx.plan, params))
    cmp = compare(micro, macro)
    rows = []
    for s, t in PANELS[params]:
        i = time_index(cmp, t)
        c = cmp.isel(time=i).sel(species=s)
        fm = micro["concentration"].isel(time=time_index(micro, t)).sel(species=s)
        fM = macro["concentration"].isel(time=time_index(macro, t)).sel(species=s)
        rows.append(
            [
                s,
                t,
                number(fm.max()),
                number(fM.max()),
                number(c["eps"]),
                number(c["rel_l1"]),
                number(c["mass_a"]),
                number(c["mass_b"]),
            ]
        )
    return Table(
        caption=f"{params}: micro ({ctx.plan.n_robots} robots, seed 0) against macro at the paper's panels",
        columns=["species", "t [s]", "max micro", "max macro", "eps [mass/ft^2]", "rel L1", "mass micro", "mass macro"],
        rows=rows,
    )


def _figure(ctx: Context, params: str, name: str) -> tuple[str, str]:
    micro, macro = (ctx.get(r) for r in pair(ctx.plan, params))
    fig = plot_fields(
        [micro, macro],
        PANELS[params],
        labels=[f"micro ({ctx.plan.n_robots} robots)", "macro (SPH)"],
        title=f"{params}: micro (left) and macro (right); each row shares its colour scale",
    )
    return ctx.save(fig, name), f"{params}: fields of the paper's panels, micro left, macro right."


def _section(ctx: Context, fig: str, params: str) -> Section:
    """The section of one set: its panels drawn and tabulated, and the first-row check."""
    (b3, t_b3), (_, t_p) = PANELS[params][:2]
    preset = PARAMETER_SETS[params]
    sec = Section(
        fig,
        f"Fig. {fig[-1]}: {params} fields, micro beside macro",
        intro=f"{b3} at t = {t_b3:g} s and P1, P2, W at t = {t_p:g} s ({params}: v = {preset['v']:.2f} ft/s, "
        f"D = {preset['D']} ft^2/s, k = {preset['k']:g}).",
    )
    sec.figures.append(_figure(ctx, params, f"{fig}_{params}_fields.png"))
    sec.tables.append(_panel_table(ctx, params))
    sec.checks.append(_first_row_check(ctx, params, t_p))
    return sec


def analyse_fig2(ctx: Context) -> Section:
    return _section(ctx, "fig2", "par1")


def analyse_fig3(ctx: Context) -> Section:
    sec = _section(ctx, "fig3", "par2")
    table, checks = _broader(ctx)
    sec.tables.append(table)
    sec.checks.extend(checks)
    return sec


def _first_row_check(ctx: Context, params: str, t: float) -> Check:
    """Share of P1 that lies in the first cultivar-1 row (its canopy cells, x in [5, 9) ft)."""
    shares = []
    for r in pair(ctx.plan, params):
        ds = ctx.get(r)
        p1 = ds["concentration"].isel(time=time_index(ds, t)).sel(species="P1")
        total = float(p1.sum())
        first = float(p1.where((p1["x"] >= 5) & (p1["x"] < 9), 0.0).sum())
        shares.append(first / total if total > 0 else 0.0)
    return Check(
        claim=f"{params}: the first row of cultivar 1 is not pollinated (t = {t:g} s)",
        paper="no P1 in the first row (robots reach it before carrying cultivar-2 pollen)",
        measured=f"share of P1 in the first row: micro {shares[0]:.2e}, macro {shares[1]:.2e}",
        matched=bool(max(shares) < 0.01),
        why="A robot gets cultivar-2 pollen only at the second row, so P1 needs a robot that flew "
        "back against the drift; the macro value is the SPH kernel's 2 ft reach plus diffusion.",
    )


def _broader(ctx: Context) -> tuple[Table, list[Check]]:
    """Par 2 against Par 1 at the end of the pollination panels: maxima and pollinated area."""
    rows, data = [], {}
    for params in ("par1", "par2"):
        t = PANELS[params][1][1]
        for r in pair(ctx.plan, params):
            ds = ctx.get(r)
            f = ds["concentration"].isel(time=time_index(ds, t))
            p = f.sel(species="P1") + f.sel(species="P2")
            # pollinated area: cells with at least 1 % of the set's largest P1 + P2 value
            area = float((p > 0.01 * float(p.max())).sum()) * float(ds.attrs["cell_volume"])
            vals = [number(f.sel(species=s).max()) for s in ("P1", "P2", "W")]
            data[(params, r.model)] = (vals, area)
            rows.append([params, r.model, t, *vals, area])
    checks = []
    for model in ("micro", "macro"):
        (v1, a1), (v2, a2) = data[("par1", model)], data[("par2", model)]
        higher = all(b > a for a, b in zip(v1, v2))
        checks.append(
            Check(
                claim=f"raising sigma/(v dt) (Par 1 -> Par 2) broadens the pollinated region and raises "
                f"the maxima of P1, P2, W ({model})",
                paper="broader region, higher maxima",
                measured=f"area {a1:.0f} -> {a2:.0f} ft^2; max P1 {v1[0]:.3g} -> {v2[0]:.3g}, "
                f"P2 {v1[1]:.3g} -> {v2[1]:.3g}, W {v1[2]:.3g} -> {v2[2]:.3g}",
                matched=bool(higher and a2 > a1),
            )
        )
    table = Table(
        caption="Par 1 (t = 6 s) against Par 2 (t = 15 s): maxima and pollinated area (cells with "
        "P1 + P2 above 1 % of its maximum)",
        columns=["set", "model", "t [s]", "max P1", "max P2", "max W", "area [ft^2]"],
        rows=rows,
    )
    return table, checks
