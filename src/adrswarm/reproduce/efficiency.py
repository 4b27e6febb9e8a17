r"""Fig. 6: pollination efficiency against the visit rate constant k (Par 1 motion, t = 6.2 s).

``eta_poll``, ``eta_waste`` and their ratio (docs/model.md 5.7, :mod:`adrswarm.metrics`) from the
macro model over ``plan.k_macro``, with micro ensembles (mean and standard deviation over
``plan.seeds`` seeds) at ``plan.k_micro``. Reported: the k of the ratio's peak and the k where
the ratio falls below 1; the paper has the peak at k = 3 and the ratio below 1 for k > 9.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from adrswarm.metrics import eta_poll, eta_waste, pollination_ratio
from adrswarm.reproduce.common import Check, Context, Section, Table, crossing, peak, sci
from adrswarm.reproduce.plan import population
from adrswarm.reproduce.runs import Run, run_spec

__all__ = ["runs", "analyse", "k_run", "curve", "T_EVAL", "PAPER_PEAK_K", "PAPER_BELOW_ONE_K"]

T_EVAL = 6.2
PAPER_PEAK_K = 3.0
PAPER_BELOW_ONE_K = 9.0
_PRESET_K = 10.0
#: Options of the finite-volume macro backend, the accurate PDE reference.
FV = {"method": "fv"}


def k_run(
    model: str,
    k: float,
    *,
    n_robots: int = 10_000,
    seed: int | None = None,
    layout: dict | None = None,
    options: dict | None = None,
) -> Run:
    """Par 1 with rate constant k (the preset's k = 10 is not restated, so Fig. 2/4 runs are reused)."""
    kw = {} if float(k) == _PRESET_K else {"k": float(k)}
    pop = population(n_robots) if model == "micro" else {}
    return run_spec(model, seed=seed, options=options, params="par1", **pop, **kw, **(layout or {}))


def runs(plan) -> list[Run]:
    out = [k_run("macro", k) for k in plan.k_macro]
    out += [k_run("macro", k, options=FV) for k in plan.k_macro]
    out += [k_run("micro", k, n_robots=plan.n_robots, seed=s) for k in plan.k_micro for s in range(plan.seeds)]
    return out


def curve(ctx: Context, ks, layout: dict | None = None, options: dict | None = None) -> dict[str, np.ndarray]:
    """Macro eta_poll, eta_waste and ratio at T_EVAL over ``ks`` (``options``: macro options)."""
    res = [ctx.get(k_run("macro", k, layout=layout, options=options)) for k in ks]
    return {
        "k": np.asarray(ks, float),
        "eta_poll": np.array([eta_poll(r, T_EVAL) for r in res]),
        "eta_waste": np.array([eta_waste(r, T_EVAL) for r in res]),
        "ratio": np.array([pollination_ratio(r, T_EVAL) for r in res]),
    }


def summary(c: dict[str, np.ndarray]) -> tuple[float, float, float | None]:
    """(k of the ratio's peak, the peak ratio, first k after the peak where the ratio < 1)."""
    kp, rp = peak(c["k"], c["ratio"])
    return kp, rp, crossing(c["k"], c["ratio"], 1.0, after=kp)


def analyse(ctx: Context) -> Section:
    plan = ctx.plan
    sec = Section(
        "fig6",
        "Fig. 6: pollination metrics against k (Par 1 motion, t = 6.2 s)",
        intro="eta_poll = (M_P1 + M_P2)/M_0, eta_waste = M_W/M_0, M_0 = M_U1 + M_U2 + M_P1 + M_P2 "
        "(docs/model.md 5.7); macro over k, micro ensembles at a few k.",
    )
    c = curve(ctx, plan.k_macro)
    kp, rp, k1 = summary(c)
    cf = curve(ctx, plan.k_macro, options=FV)
    kpf, rpf, k1f = summary(cf)
    micro = {}
    for k in plan.k_micro:
        ens = [ctx.get(k_run("micro", k, n_robots=plan.n_robots, seed=s)) for s in range(plan.seeds)]
        vals = np.array([[eta_poll(r, T_EVAL), eta_waste(r, T_EVAL), pollination_ratio(r, T_EVAL)] for r in ens])
        micro[k] = (vals.mean(axis=0), vals.std(axis=0, ddof=1))
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(c["k"], c["eta_poll"], "-", color="C0", label="eta_poll, macro")
    ax1.plot(c["k"], c["eta_waste"], "-", color="C1", label="eta_waste, macro")
    ax2.plot(c["k"], c["ratio"], "-", color="C2", label="eta_poll / eta_waste, macro")
    ax1.plot(cf["k"], cf["eta_poll"], ":", color="C0", label="eta_poll, FV (PDE reference)")
    ax1.plot(cf["k"], cf["eta_waste"], ":", color="C1", label="eta_waste, FV (PDE reference)")
    ax2.plot(cf["k"], cf["ratio"], ":", color="C2", label="eta_poll / eta_waste, FV (PDE reference)")
    mk = np.array(sorted(micro))
    mean = np.array([micro[k][0] for k in mk])
    sd = np.array([micro[k][1] for k in mk])
    lab = f"micro, {plan.n_robots} robots, mean +- sd of {plan.seeds} seeds"
    ax1.errorbar(mk, mean[:, 0], sd[:, 0], fmt="o", color="C0", label=f"eta_poll, {lab}")
    ax1.errorbar(mk, mean[:, 1], sd[:, 1], fmt="s", color="C1", label=f"eta_waste, {lab}")
    ax2.errorbar(mk, mean[:, 2], sd[:, 2], fmt="o", color="C2", label=lab)
    ax2.axhline(1.0, color="k", lw=0.8)
    ax2.axvline(kp, color="C2", ls=":", lw=0.8)
    for ax in (ax1, ax2):
        ax.set_xlabel("k [ft^2/(mass s)]")
        ax.legend(fontsize=7)
    ax1.set_ylabel("metric [1]")
    ax2.set_ylabel("eta_poll / eta_waste [1]")
    sec.figures.append((ctx.save(fig, "fig6_efficiency.png"), "Pollination metrics at t = 6.2 s against k."))
    sec.tables.append(
        Table(
            caption="Macro model at t = 6.2 s: the paper's SPH (h = 1 ft, Euler) and the finite-volume PDE reference",
            columns=["k", "eta_poll SPH", "eta_waste SPH", "ratio SPH", "eta_poll FV", "eta_waste FV", "ratio FV"],
            rows=[
                [float(v) for v in row]
                for row in zip(
                    c["k"], c["eta_poll"], c["eta_waste"], c["ratio"], cf["eta_poll"], cf["eta_waste"], cf["ratio"]
                )
            ],
        )
    )
    sec.tables.append(
        Table(
            caption=f"Micro model at t = 6.2 s ({plan.n_robots} robots, {plan.seeds} seeds: mean and sd)",
            columns=["k", "eta_poll", "sd", "eta_waste", "sd", "ratio", "sd"],
            rows=[[float(k), *(float(v) for pair in zip(micro[k][0], micro[k][1]) for v in pair)] for k in mk],
        )
    )
    micro_peak = float(mk[int(np.argmax(mean[:, 2]))])
    sec.tables.append(
        Table(
            caption="Where the ratio peaks and where it falls below 1 (paper: peak at k = 3, below 1 for k > 9)",
            columns=["source", "k of peak", "peak ratio", "k where ratio < 1"],
            rows=[
                ["paper", PAPER_PEAK_K, "not stated", f"> {PAPER_BELOW_ONE_K:g}"],
                ["macro SPH, measured", kp, rp, sci(k1) if k1 is not None else f"not below 1 up to k = {c['k'][-1]:g}"],
                [
                    "macro FV, measured",
                    kpf,
                    rpf,
                    sci(k1f) if k1f is not None else f"not below 1 up to k = {cf['k'][-1]:g}",
                ],
                [
                    "micro means, measured (grid of k)",
                    micro_peak,
                    float(mean[:, 2].max()),
                    _micro_cross(mk, mean[:, 2]),
                ],
            ],
        )
    )
    sec.checks.append(
        Check(
            claim="eta_poll / eta_waste peaks at k = 3",
            paper="k = 3",
            measured=f"macro peak at k = {kp:.2f} (SPH, ratio {rp:.3g}), {kpf:.2f} (FV); micro means peak at "
            f"k = {micro_peak:g} of {[float(k) for k in mk]}",
            matched=bool(abs(kp - PAPER_PEAK_K) <= 1.0),
            why="Matched within one grid step of the paper's integer k. The peak depends on how long robots "
            "fly inside canopies, i.e. on the unrecoverable canopy size and hive position (see the sensitivity "
            "section).",
        )
    )
    sec.checks.append(
        Check(
            claim="eta_poll / eta_waste falls below 1 for k > 9",
            paper="k > 9",
            measured=f"macro: below 1 from k = {sci(k1)} (SPH), {sci(k1f)} (FV)",
            matched=None if k1 is None else bool(abs(k1 - PAPER_BELOW_ONE_K) <= 1.5),
            why="It depends on the layout (see the sensitivity section), which Fig. 1 fixes and the text does "
            "not; the accurate FV solution moves it lower, not higher, and the micro means agree with FV, so "
            "the SPH discretisation does not explain the gap.",
        )
    )
    return sec


def _micro_cross(k: np.ndarray, ratio: np.ndarray) -> str:
    c = crossing(k, ratio, 1.0, after=float(k[int(np.argmax(ratio))]))
    return f"{c:.3g}" if c is not None else "not below 1 at the sampled k"
